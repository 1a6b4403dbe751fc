//! Recording every channel of a loop as a rosbag2 folder, in the format of
//! [`navone_recording`] (which the replay reads back). The mission closes a chunk
//! every second ([`Recorder::flush`]) and rewrites `metadata.yaml` with it, so a reader gets
//! a file cut off by a crash up to its last second, and [`recover`] rewrites such a file with
//! its index. A write that fails (a full disk) stops the recording with one error; the
//! mission goes on.

use mcap::records::MessageHeader;
use navone_ipc::messages::{
    now_ns, ControllerStatusMsg, FrameHeader, InstructionMsg, MapHeader, MessageError,
    NodeStatusMsg, PlanMsg, PoseMsg, ReplanMsg, VelocityMsg,
};
use navone_recording::bag::{self, BagInfo, Span, TopicCount};
use navone_recording::encode::{self, cdr};
use navone_recording::{self as format, schemas, RecordingError, Topic};
use navone_runtime::clock::wall_ns;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// A recorded topic's channel and what was written on it.
struct Channel {
    id: u16,
    topic: Topic,
    count: u64,
}

pub struct Recorder {
    writer: mcap::Writer<BufWriter<File>>,
    channels: BTreeMap<&'static str, Channel>,
    sequence: u32,
    folder: PathBuf,
    span: Span,
    /// Why the recording stopped early, once it has.
    failed: Option<String>,
    /// Publish stamps are `CLOCK_MONOTONIC`; this turns them into wall-clock time.
    wall_offset_ns: i128,
}

fn mcap_options() -> mcap::WriteOptions {
    mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile("ros2")
        .library(concat!("navone ", env!("CARGO_PKG_VERSION")))
}

impl Recorder {
    /// Starts a bag in `folder` (made if missing; an earlier bag's MCAP file there is
    /// replaced), with the camera's topics when `camera` is set.
    pub fn create(folder: &Path, camera: bool) -> Result<Self, RecordingError> {
        let fail = |e: &dyn std::fmt::Display| RecordingError::Mcap {
            path: folder.into(),
            detail: e.to_string(),
        };
        std::fs::create_dir_all(folder).map_err(|e| fail(&e))?;
        let file = File::create(bag::mcap_path(folder)).map_err(|e| fail(&e))?;
        let mut writer = mcap_options()
            .create(BufWriter::new(file))
            .map_err(|e| fail(&e))?;
        let mut channels = BTreeMap::new();
        let mut schema_ids = BTreeMap::new();
        let topics = format::TOPICS.iter();
        for &topic in topics.chain(
            camera
                .then_some(&format::CAMERA_TOPICS)
                .into_iter()
                .flatten(),
        ) {
            let schema = match schema_ids.get(topic.ty) {
                Some(&id) => id,
                None => {
                    let text = schemas::schema(topic.ty).expect("every recorded type is defined");
                    let id = writer
                        .add_schema(topic.ty, "ros2msg", text.as_bytes())
                        .map_err(|e| fail(&e))?;
                    schema_ids.insert(topic.ty, id);
                    id
                }
            };
            let meta = BTreeMap::from([(
                "offered_qos_profiles".to_string(),
                bag::qos_profiles(topic.latched),
            )]);
            let id = writer
                .add_channel(schema, topic.name, "cdr", &meta)
                .map_err(|e| fail(&e))?;
            channels.insert(
                topic.name,
                Channel {
                    id,
                    topic,
                    count: 0,
                },
            );
        }
        let mut rec = Self {
            writer,
            channels,
            sequence: 0,
            folder: folder.into(),
            span: Span::default(),
            failed: None,
            wall_offset_ns: wall_ns() as i128 - now_ns() as i128,
        };
        rec.write_metadata();
        Ok(rec)
    }

    /// Wall-clock time of a monotonic stamp.
    fn wall(&self, stamp_ns: u64) -> u64 {
        (stamp_ns as i128 + self.wall_offset_ns).max(0) as u64
    }

    /// Stops the recording after a failed write (said once), naming the cause (the full
    /// disk is the I/O error inside the writer's).
    fn fail(&mut self, e: &dyn std::error::Error) {
        if self.failed.is_some() {
            return;
        }
        let mut why = e.to_string();
        let mut cause = e.source();
        while let Some(c) = cause {
            why = format!("{why}: {c}");
            cause = c.source();
        }
        tracing::error!(
            "recording {}: {why}; recording stopped, the mission goes on",
            self.folder.display()
        );
        self.failed = Some(why);
    }

    fn write<T: Serialize>(&mut self, topic: Topic, stamp_ns: u64, msg: &T) {
        if self.failed.is_some() {
            return;
        }
        let Some(channel) = self.channels.get_mut(topic.name) else {
            return;
        };
        channel.count += 1;
        self.sequence += 1;
        let log_time = wall_ns();
        let header = MessageHeader {
            channel_id: channel.id,
            sequence: self.sequence,
            log_time,
            publish_time: self.wall(stamp_ns),
        };
        self.span.add(log_time);
        if let Err(e) = self.writer.write_to_known_channel(&header, &cdr(msg)) {
            self.fail(&e);
        }
    }

    fn info(&self) -> BagInfo {
        let topics = self
            .channels
            .values()
            .map(|c| TopicCount {
                name: c.topic.name.into(),
                ty: c.topic.ty.into(),
                qos: bag::qos_profiles(c.topic.latched),
                count: c.count,
            })
            .collect();
        BagInfo::new(&bag::mcap_path(&self.folder), self.span, topics)
    }

    fn write_metadata(&mut self) {
        if self.failed.is_none() {
            if let Err(e) = bag::write_metadata(&self.folder, &self.info()) {
                self.fail(&e);
            }
        }
    }

    /// Closes the current chunk and flushes it to the file, and brings `metadata.yaml` up to
    /// date: a reader gets everything so far.
    pub fn flush(&mut self) {
        if self.failed.is_none() {
            if let Err(e) = self.writer.flush() {
                self.fail(&e);
            }
        }
        self.write_metadata();
    }

    /// Why the recording stopped early, if it did.
    pub fn failure(&self) -> Option<&str> {
        self.failed.as_deref()
    }

    /// The pose, and `map → base_link` on `/tf`.
    pub fn pose(&mut self, m: &PoseMsg) {
        let pose = encode::pose(m, self.wall(m.stamp_ns));
        self.write(format::POSE, m.stamp_ns, &pose);
        self.write(format::TF, m.stamp_ns, &encode::pose_transform(&pose));
    }

    pub fn plan(&mut self, m: &PlanMsg) {
        let (path, info) = encode::plan(m, self.wall(m.stamp_ns));
        self.write(format::PLAN, m.stamp_ns, &path);
        self.write(format::PLAN_INFO, m.stamp_ns, &info);
    }

    pub fn velocity(&mut self, m: &VelocityMsg) {
        let msg = encode::velocity(m, self.wall(m.stamp_ns));
        self.write(format::VELOCITY, m.stamp_ns, &msg);
    }

    pub fn controller_status(&mut self, m: &ControllerStatusMsg) {
        let msg = encode::controller_status(m, self.wall(m.stamp_ns));
        self.write(format::CONTROLLER_STATUS, m.stamp_ns, &msg);
    }

    pub fn instruction(&mut self, m: &InstructionMsg) {
        let msg = encode::instruction(m, self.wall(m.stamp_ns));
        self.write(format::INSTRUCTION, m.stamp_ns, &msg);
    }

    pub fn replan(&mut self, m: &ReplanMsg) {
        let msg = encode::replan(m, self.wall(m.stamp_ns));
        self.write(format::REPLAN, m.stamp_ns, &msg);
    }

    pub fn heartbeat(&mut self, m: &NodeStatusMsg) {
        let msg = encode::heartbeat(m, self.wall(m.stamp_ns));
        self.write(format::HEARTBEAT, m.stamp_ns, &msg);
    }

    /// The map as an occupancy grid and its RGB and semantic layers as images; a payload
    /// that does not match its header is not recorded (the error says why).
    pub fn map(&mut self, header: &MapHeader, payload: &[u8]) -> Result<(), MessageError> {
        let m = encode::map(header, payload, self.wall(header.stamp_ns))?;
        self.write(format::MAP, header.stamp_ns, &m.occupancy);
        self.write(format::MAP_RGB, header.stamp_ns, &m.rgb);
        self.write(format::MAP_SEMANTIC, header.stamp_ns, &m.semantic);
        Ok(())
    }

    /// A camera frame: colour, depth, labels, intrinsics and `map → camera_optical`.
    pub fn frame(&mut self, header: &FrameHeader, payload: &[u8]) -> Result<(), MessageError> {
        let f = encode::frame(header, payload, self.wall(header.stamp_ns))?;
        let s = header.stamp_ns;
        self.write(format::CAMERA_IMAGE, s, &f.image);
        self.write(format::CAMERA_DEPTH, s, &f.depth);
        if let Some(labels) = &f.labels {
            self.write(format::CAMERA_LABELS, s, labels);
        }
        self.write(format::CAMERA_INFO, s, &f.info);
        self.write(format::TF, s, &f.tf);
        Ok(())
    }

    /// Writes the summary and the bag information and closes the file; the error says why
    /// the recording is not complete.
    pub fn finish(mut self) -> Result<(), RecordingError> {
        let folder = self.folder.clone();
        let fail = |detail: String| RecordingError::Mcap {
            path: folder,
            detail,
        };
        if let Some(e) = &self.failed {
            return Err(fail(format!("stopped early: {e}")));
        }
        if let Err(e) = self.writer.finish() {
            return Err(fail(e.to_string()));
        }
        self.write_metadata();
        match self.failed.take() {
            Some(e) => Err(fail(e)),
            None => Ok(()),
        }
    }
}

/// What [`recover`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Recovered {
    pub messages: usize,
}

/// Rewrites a recording that a crash cut off (no summary, maybe half a chunk) as a whole
/// MCAP file with its index, and its folder's `metadata.yaml` to match: every record up to
/// the cut is kept, the rest dropped. `path` is the bag folder or the `.mcap` file; the new
/// file replaces the old one atomically.
pub fn recover(path: &Path) -> Result<Recovered, RecordingError> {
    let (file, bytes) = bag::read_mcap(path)?;
    let fail = |detail: String| RecordingError::Mcap {
        path: file.clone(),
        detail,
    };
    let records = mcap::read::ChunkFlattener::new(&bytes).map_err(|e| fail(e.to_string()))?;
    let mut copy = Copy::default();
    navone_runtime::atomic_file::write_atomic_with(&file, |w| {
        let mut writer = mcap_options()
            .create(&mut *w)
            .map_err(std::io::Error::other)?;
        // A cut-off file ends in an error: keep what came before it.
        for record in records.map_while(Result::ok) {
            copy.record(&mut writer, record)
                .map_err(std::io::Error::other)?;
        }
        writer.finish().map_err(std::io::Error::other)?;
        Ok(())
    })
    .map_err(|e| fail(e.to_string()))?;
    if let Some(folder) = file.parent().filter(|_| path.is_dir()) {
        bag::write_metadata(folder, &copy.info(&file)).map_err(|e| fail(e.to_string()))?;
    }
    Ok(Recovered {
        messages: copy.messages,
    })
}

/// What [`recover`] carries from the old file to the new: schema and channel ids, and per
/// channel what the bag information needs.
#[derive(Default)]
struct Copy {
    schemas: BTreeMap<u16, (u16, String)>,
    channels: BTreeMap<u16, (u16, TopicCount)>,
    span: Span,
    messages: usize,
}

impl Copy {
    fn record<W: std::io::Write + std::io::Seek>(
        &mut self,
        writer: &mut mcap::Writer<W>,
        record: mcap::records::Record,
    ) -> mcap::McapResult<()> {
        use mcap::records::Record;
        match record {
            Record::Schema { header, data } => {
                let id = writer.add_schema(&header.name, &header.encoding, &data)?;
                self.schemas.insert(header.id, (id, header.name));
            }
            Record::Channel(c) => {
                let (schema, ty) = self.schemas.get(&c.schema_id).cloned().unwrap_or_default();
                let id = writer.add_channel(schema, &c.topic, &c.message_encoding, &c.metadata)?;
                let count = TopicCount {
                    name: c.topic.clone(),
                    ty,
                    qos: c
                        .metadata
                        .get("offered_qos_profiles")
                        .cloned()
                        .unwrap_or_default(),
                    count: 0,
                };
                self.channels.insert(c.id, (id, count));
            }
            Record::Message { header, data } => {
                if let Some((id, count)) = self.channels.get_mut(&header.channel_id) {
                    let header = MessageHeader {
                        channel_id: *id,
                        ..header
                    };
                    writer.write_to_known_channel(&header, &data)?;
                    count.count += 1;
                    self.messages += 1;
                    self.span.add(header.log_time);
                }
            }
            _ => {}
        }
        Ok(())
    }

    fn info(&self, file: &Path) -> BagInfo {
        let topics = self.channels.values().map(|(_, c)| c.clone()).collect();
        BagInfo::new(file, self.span, topics)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use navone_recording::read_poses;
    use navone_runtime::Pose;

    fn metadata(folder: &Path) -> String {
        std::fs::read_to_string(folder.join("metadata.yaml")).unwrap()
    }

    /// The count `metadata.yaml` gives a topic.
    fn count_of(yaml: &str, topic: &str) -> u64 {
        let at = yaml.find(&format!("name: \"{topic}\"")).expect(topic);
        let rest = &yaml[at..];
        let line = rest
            .lines()
            .find(|l| l.trim().starts_with("message_count:"))
            .unwrap();
        line.trim()["message_count:".len()..]
            .trim()
            .parse()
            .unwrap()
    }

    #[test]
    fn poses_written_are_read_back_for_replay() {
        let dir = tempfile::tempdir().unwrap();
        let folder = dir.path().join("bag");
        let mut rec = Recorder::create(&folder, false).unwrap();
        for i in 0..5u64 {
            let p = Pose::from_yaw(i as f64 * 0.1, 0.0, 1.0, 0.2);
            rec.pose(&PoseMsg::new(&p, i, 1_000_000_000 + i * 100_000_000));
        }
        rec.velocity(&VelocityMsg::default());
        rec.finish().unwrap();
        let poses = read_poses(&folder).unwrap();
        assert_eq!(poses.len(), 5);
        assert!((poses[4].t - poses[0].t - 0.4).abs() < 1e-6);
        assert!((poses[3].pose.position.x - 0.3).abs() < 1e-9);
        assert!((poses[3].pose.yaw() - 0.2).abs() < 1e-9);
        let yaml = metadata(&folder);
        assert_eq!((count_of(&yaml, "/pose"), count_of(&yaml, "/tf")), (5, 5));
        assert_eq!(count_of(&yaml, "/cmd_vel"), 1);
        assert!(!yaml.contains("/camera/image"), "the camera was left out");
        assert!(yaml.contains("- \"bag_0.mcap\""), "{yaml}");
    }

    #[test]
    fn a_camera_frame_is_recorded_as_images_intrinsics_and_a_transform() {
        let dir = tempfile::tempdir().unwrap();
        let folder = dir.path().join("bag");
        let mut rec = Recorder::create(&folder, true).unwrap();
        let h = FrameHeader {
            stamp_ns: 1,
            fx: 100.0,
            fy: 100.0,
            cx: 1.0,
            cy: 0.5,
            depth_scale: 1000.0,
            rotation: [0.0, 0.0, 0.0, 1.0],
            width: 2,
            height: 1,
            ..Default::default()
        };
        rec.frame(&h, &[7u8; 10]).unwrap();
        assert!(
            rec.frame(&h, &[7u8; 9]).is_err(),
            "a short payload is refused"
        );
        rec.finish().unwrap();
        let yaml = metadata(&folder);
        for (topic, n) in [
            ("/camera/image", 1),
            ("/camera/depth", 1),
            ("/camera/camera_info", 1),
            ("/camera/labels", 0),
            ("/tf", 1),
        ] {
            assert_eq!(count_of(&yaml, topic), n, "{topic}");
        }
    }

    #[test]
    fn a_recording_cut_off_by_a_crash_is_read_up_to_its_last_flush_and_recovered() {
        let dir = tempfile::tempdir().unwrap();
        let folder = dir.path().join("bag");
        let mut rec = Recorder::create(&folder, true).unwrap();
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
                // A map (three messages: grid, RGB, semantic) in the middle.
                rec.map(&header, &vec![255u8; 280 * 271 * 5]).unwrap();
            }
            if i == 5 {
                rec.flush();
            }
        }
        // A map that does not match its header is not recorded.
        assert!(rec.map(&header, &[0u8; 10]).is_err());
        // The process dies here: no summary, the last chunk never closed.
        std::mem::forget(rec);
        assert_eq!(
            count_of(&metadata(&folder), "/pose"),
            6,
            "as of the last flush"
        );
        let cut = std::fs::read(bag::mcap_path(&folder)).unwrap();
        let streamed = mcap::MessageStream::new(&cut)
            .unwrap()
            .map_while(Result::ok)
            .count();
        assert_eq!(
            streamed,
            6 * 2 + 3,
            "a streaming reader reads up to the last flush"
        );
        let found = recover(&folder).unwrap();
        assert_eq!(found.messages, 15);
        assert_eq!(read_poses(&folder).unwrap().len(), 6);
        // Whole again: the summary is there, with the schemas, and the counts agree.
        let bytes = std::fs::read(bag::mcap_path(&folder)).unwrap();
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        let map = summary
            .channels
            .values()
            .find(|c| c.topic == "/map")
            .unwrap();
        assert_eq!(
            map.schema.as_ref().unwrap().name,
            "nav_msgs/msg/OccupancyGrid"
        );
        let yaml = metadata(&folder);
        assert_eq!(
            (count_of(&yaml, "/pose"), count_of(&yaml, "/map/rgb")),
            (6, 1)
        );
    }
}
