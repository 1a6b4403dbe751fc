//! Recording every channel of a loop to an MCAP file, in the format of
//! [`navone_runtime::recording`] (which the replay reads back).

use mcap::records::MessageHeader;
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
        })
    }

    fn write(&mut self, topic: &'static str, stamp_ns: u64, value: &Value) {
        let data = value.to_string();
        self.sequence += 1;
        let header = MessageHeader {
            channel_id: self.channels[topic],
            sequence: self.sequence,
            log_time: now_ns(),
            publish_time: stamp_ns,
        };
        if let Err(e) = self.writer.write_to_known_channel(&header, data.as_bytes()) {
            tracing::warn!("recording {}: {e}", self.path.display());
        }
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
        let attachment = mcap::Attachment {
            log_time: header.stamp_ns,
            create_time: header.stamp_ns,
            name: format::map_attachment(header.seq),
            media_type: format::MAP_MEDIA_TYPE.into(),
            data: std::borrow::Cow::Borrowed(payload),
        };
        if let Err(e) = self.writer.attach(&attachment) {
            tracing::warn!("recording {}: {e}", self.path.display());
        }
    }

    /// Writes the summary and closes the file.
    pub fn finish(mut self) -> Result<(), RecordingError> {
        self.writer
            .finish()
            .map(|_| ())
            .map_err(|e| RecordingError::Mcap {
                path: self.path.clone(),
                detail: e.to_string(),
            })
    }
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
}
