//! Recording every channel of a loop to an MCAP file, in the format of
//! [`navone_runtime::recording`] (which the replay reads back). The mission closes a chunk
//! every second ([`Recorder::flush`]), so a streaming reader reads a file cut off by a crash
//! up to its last second, and [`recover`] rewrites such a file with its index. A write that
//! fails (a full disk) stops the recording with one error; the mission goes on.

use mcap::records::MessageHeader;
use navone_runtime::clock::wall_ns;
use navone_runtime::ipc::messages::{
    now_ns, ControllerStatusMsg, InstructionMsg, MapHeader, PlanMsg, PoseMsg, ReplanMsg,
    VelocityMsg,
};
use navone_runtime::recording::{self as format, RecordingError};
use serde_json::Value;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

pub struct Recorder {
    writer: mcap::Writer<BufWriter<File>>,
    channels: BTreeMap<&'static str, u16>,
    sequence: u32,
    path: PathBuf,
    /// Why the recording stopped early, once it has.
    failed: Option<String>,
    /// Publish stamps are `CLOCK_MONOTONIC`; this turns them into wall-clock time.
    wall_offset_ns: i128,
}

impl Recorder {
    pub fn create(path: &Path) -> Result<Self, RecordingError> {
        let fail = |e: &dyn std::fmt::Display| RecordingError::Mcap {
            path: path.into(),
            detail: e.to_string(),
        };
        let file = File::create(path).map_err(|e| fail(&e))?;
        let mut writer = mcap::WriteOptions::new()
            .compression(None)
            .profile("")
            .create(BufWriter::new(file))
            .map_err(|e| fail(&e))?;
        let mut channels = BTreeMap::new();
        for topic in format::TOPICS {
            let id = writer
                .add_channel(0, topic, "json", &BTreeMap::new())
                .map_err(|e| fail(&e))?;
            channels.insert(topic, id);
        }
        Ok(Self {
            writer,
            channels,
            sequence: 0,
            path: path.into(),
            failed: None,
            wall_offset_ns: wall_ns() as i128 - now_ns() as i128,
        })
    }

    /// Wall-clock time of a monotonic stamp.
    fn wall(&self, stamp_ns: u64) -> u64 {
        (stamp_ns as i128 + self.wall_offset_ns).max(0) as u64
    }

    /// Stops the recording after a failed write (said once), naming the cause (the full
    /// disk is the I/O error inside the writer's).
    fn fail(&mut self, e: mcap::McapError) {
        if self.failed.is_some() {
            return;
        }
        let mut why = e.to_string();
        let mut cause = std::error::Error::source(&e);
        while let Some(c) = cause {
            why = format!("{why}: {c}");
            cause = c.source();
        }
        tracing::error!(
            "recording {}: {why}; recording stopped, the mission goes on",
            self.path.display()
        );
        self.failed = Some(why);
    }

    fn write(&mut self, topic: &'static str, stamp_ns: u64, value: &Value) {
        if self.failed.is_some() {
            return;
        }
        let data = value.to_string();
        self.sequence += 1;
        let header = MessageHeader {
            channel_id: self.channels[topic],
            sequence: self.sequence,
            log_time: wall_ns(),
            publish_time: self.wall(stamp_ns),
        };
        if let Err(e) = self.writer.write_to_known_channel(&header, data.as_bytes()) {
            self.fail(e);
        }
    }

    /// Closes the current chunk and flushes it to the file: a reader gets everything so far.
    pub fn flush(&mut self) {
        if self.failed.is_none() {
            if let Err(e) = self.writer.flush() {
                self.fail(e);
            }
        }
    }

    /// Why the recording stopped early, if it did.
    pub fn failure(&self) -> Option<&str> {
        self.failed.as_deref()
    }

    pub fn pose(&mut self, m: &PoseMsg) {
        self.write(format::POSE, m.stamp_ns, &format::pose(m));
    }

    pub fn plan(&mut self, m: &PlanMsg) {
        self.write(format::PLAN, m.stamp_ns, &format::plan(m));
    }

    pub fn velocity(&mut self, m: &VelocityMsg) {
        self.write(format::VELOCITY, m.stamp_ns, &format::velocity(m));
    }

    pub fn controller_status(&mut self, m: &ControllerStatusMsg) {
        self.write(
            format::CONTROLLER_STATUS,
            m.stamp_ns,
            &format::controller_status(m),
        );
    }

    pub fn instruction(&mut self, m: &InstructionMsg) {
        self.write(format::INSTRUCTION, m.stamp_ns, &format::instruction(m));
    }

    pub fn replan(&mut self, m: &ReplanMsg) {
        self.write(format::REPLAN, m.stamp_ns, &format::replan(m));
    }

    /// The map's header as a message, its layers as an attachment.
    pub fn map(&mut self, header: &MapHeader, payload: &[u8]) {
        self.write(format::MAP, header.stamp_ns, &format::map_header(header));
        if self.failed.is_some() {
            return;
        }
        let stamp = self.wall(header.stamp_ns);
        let attachment = mcap::Attachment {
            log_time: stamp,
            create_time: stamp,
            name: format::map_attachment(header.seq),
            media_type: format::MAP_MEDIA_TYPE.into(),
            data: std::borrow::Cow::Borrowed(payload),
        };
        if let Err(e) = self.writer.attach(&attachment) {
            self.fail(e);
        }
    }

    /// Writes the summary and closes the file; the error says why the recording is not
    /// complete.
    pub fn finish(mut self) -> Result<(), RecordingError> {
        let fail = |detail: String| RecordingError::Mcap {
            path: self.path.clone(),
            detail,
        };
        if let Some(e) = &self.failed {
            return Err(fail(format!("stopped early: {e}")));
        }
        self.writer
            .finish()
            .map(|_| ())
            .map_err(|e| fail(e.to_string()))
    }
}

/// What [`recover`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Recovered {
    pub messages: usize,
    pub attachments: usize,
}

/// Rewrites a recording that a crash cut off (no summary, maybe half a chunk) as a whole
/// MCAP file with its index: every record up to the cut is kept, the rest dropped. The new
/// file replaces the old one atomically.
pub fn recover(path: &Path) -> Result<Recovered, RecordingError> {
    let fail = |detail: String| RecordingError::Mcap {
        path: path.into(),
        detail,
    };
    let bytes = std::fs::read(path).map_err(|e| fail(e.to_string()))?;
    let records = mcap::read::ChunkFlattener::new(&bytes).map_err(|e| fail(e.to_string()))?;
    let mut found = Recovered {
        messages: 0,
        attachments: 0,
    };
    navone_runtime::atomic_file::write_atomic_with(path, |w| {
        let mut writer = mcap::WriteOptions::new()
            .profile("")
            .create(&mut *w)
            .map_err(std::io::Error::other)?;
        let mut ids = BTreeMap::new();
        // A cut-off file ends in an error: keep what came before it.
        for record in records.map_while(Result::ok) {
            copy_record(&mut writer, &mut ids, record, &mut found)
                .map_err(std::io::Error::other)?;
        }
        writer.finish().map_err(std::io::Error::other)?;
        Ok(())
    })
    .map_err(|e| fail(e.to_string()))?;
    Ok(found)
}

fn copy_record<W: std::io::Write + std::io::Seek>(
    writer: &mut mcap::Writer<W>,
    ids: &mut BTreeMap<u16, u16>,
    record: mcap::records::Record,
    found: &mut Recovered,
) -> mcap::McapResult<()> {
    use mcap::records::Record;
    match record {
        Record::Channel(c) => {
            let id = writer.add_channel(0, &c.topic, &c.message_encoding, &c.metadata)?;
            ids.insert(c.id, id);
        }
        Record::Message { header, data } => {
            if let Some(&id) = ids.get(&header.channel_id) {
                let header = MessageHeader {
                    channel_id: id,
                    ..header
                };
                writer.write_to_known_channel(&header, &data)?;
                found.messages += 1;
            }
        }
        Record::Attachment { header, data, .. } => {
            writer.attach(&mcap::Attachment {
                log_time: header.log_time,
                create_time: header.create_time,
                name: header.name,
                media_type: header.media_type,
                data,
            })?;
            found.attachments += 1;
        }
        _ => {}
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use navone_runtime::recording::read_poses;
    use navone_runtime::Pose;

    #[test]
    fn poses_written_are_read_back_for_replay() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.mcap");
        let mut rec = Recorder::create(&path).unwrap();
        for i in 0..5u64 {
            let p = Pose::from_yaw(i as f64 * 0.1, 0.0, 1.0, 0.2);
            rec.pose(&PoseMsg::new(&p, i, 1_000_000_000 + i * 100_000_000));
        }
        rec.velocity(&VelocityMsg::default());
        rec.finish().unwrap();
        let poses = read_poses(&path).unwrap();
        assert_eq!(poses.len(), 5);
        assert!((poses[4].t - poses[0].t - 0.4).abs() < 1e-6);
        assert!((poses[3].pose.position.x - 0.3).abs() < 1e-9);
    }

    #[test]
    fn a_recording_cut_off_by_a_crash_is_read_up_to_its_last_flush_and_recovered() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.mcap");
        let mut rec = Recorder::create(&path).unwrap();
        let header = MapHeader {
            stamp_ns: 1,
            seq: 1,
            meters_per_pixel: 0.05,
            width: 280,
            height: 271,
            ..Default::default()
        };
        for i in 0..10u64 {
            let p = Pose::from_yaw(i as f64 * 0.1, 0.0, 1.0, 0.2);
            rec.pose(&PoseMsg::new(&p, i, 1_000_000_000 + i * 100_000_000));
            if i == 2 {
                // A map (an attachment of its own) in the middle.
                rec.map(&header, &vec![7u8; 280 * 271 * 5]);
            }
            if i == 5 {
                rec.flush();
            }
        }
        // The process dies here: no summary, the last chunk never closed.
        std::mem::forget(rec);
        let cut = std::fs::read(&path).unwrap();
        let streamed = mcap::MessageStream::new(&cut)
            .unwrap()
            .map_while(Result::ok)
            .count();
        assert_eq!(streamed, 7, "a streaming reader reads up to the last flush");
        let found = recover(&path).unwrap();
        assert_eq!(found.messages, 7);
        assert_eq!(found.attachments, 1);
        let poses = read_poses(&path).unwrap();
        assert_eq!(poses.len(), 6);
        // Whole again: the summary is there.
        let bytes = std::fs::read(&path).unwrap();
        assert!(mcap::Summary::read(&bytes).unwrap().is_some());
    }
}
