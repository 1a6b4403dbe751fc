//! The rosbag2 folder around a recording's MCAP file: where the file lies in the folder, and
//! `metadata.yaml` (rosbag2's bag information, version 5, which ROS 2 Humble and later
//! read), with each topic's message count and the QoS its publisher offered.

use super::RecordingError;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// A topic's line in the bag information.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicCount {
    pub name: String,
    pub ty: String,
    /// rosbag2's serialized QoS profiles ([`qos_profiles`]).
    pub qos: String,
    pub count: u64,
}

/// Log times of a bag's first and last message, ns since the Unix epoch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Span(Option<(u64, u64)>);

impl Span {
    /// Widens the span to take in a message logged at `t`.
    pub fn add(&mut self, t: u64) {
        self.0 = Some(self.0.map_or((t, t), |(a, b)| (a.min(t), b.max(t))));
    }
}

/// What `metadata.yaml` says about a bag of one MCAP file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BagInfo {
    /// The MCAP file's name inside the folder.
    pub file: String,
    /// Log time of the first and the last message, ns since the Unix epoch.
    pub start_ns: u64,
    pub end_ns: u64,
    pub topics: Vec<TopicCount>,
}

impl BagInfo {
    /// The information of the bag whose MCAP file is `file`.
    pub fn new(file: &Path, span: Span, topics: Vec<TopicCount>) -> Self {
        let (start_ns, end_ns) = span.0.unwrap_or((0, 0));
        let file = file
            .file_name()
            .unwrap_or_default()
            .to_string_lossy()
            .into_owned();
        Self {
            file,
            start_ns,
            end_ns,
            topics,
        }
    }
}

/// The MCAP file of a bag folder, named as rosbag2 names it: `<folder>_0.mcap`.
pub fn mcap_path(folder: &Path) -> PathBuf {
    let name = folder
        .file_name()
        .map_or("recording".into(), |n| n.to_string_lossy().into_owned());
    folder.join(format!("{name}_0.mcap"))
}

/// The MCAP file a path names: the path itself, or for a bag folder the one `.mcap` in it
/// (the first by name when a split bag holds several).
pub fn find_mcap(path: &Path) -> Result<PathBuf, RecordingError> {
    if !path.is_dir() {
        return Ok(path.into());
    }
    let fail = |detail: String| RecordingError::Mcap {
        path: path.into(),
        detail,
    };
    let mut files: Vec<PathBuf> = std::fs::read_dir(path)
        .map_err(|e| fail(e.to_string()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    files.sort();
    files
        .into_iter()
        .next()
        .ok_or_else(|| fail("a folder without an .mcap file; expected a rosbag2 folder".into()))
}

/// The MCAP file a path names ([`find_mcap`]) and its bytes.
pub fn read_mcap(path: &Path) -> Result<(PathBuf, Vec<u8>), RecordingError> {
    let file = find_mcap(path)?;
    match std::fs::read(&file) {
        Ok(bytes) => Ok((file, bytes)),
        Err(e) => Err(RecordingError::Mcap {
            path: file,
            detail: e.to_string(),
        }),
    }
}

/// rosbag2's QoS profile list for one publisher (integer policies, as version 5 writes
/// them): reliable, keep last, volatile; latched topics are transient local with depth 1.
pub fn qos_profiles(latched: bool) -> String {
    let (depth, durability) = if latched { (1, 1) } else { (10, 2) };
    let zero = "\n    sec: 0\n    nsec: 0";
    format!(
        "- history: 1\n  depth: {depth}\n  reliability: 1\n  durability: {durability}\n  \
         deadline:{zero}\n  lifespan:{zero}\n  liveliness: 1\n  \
         liveliness_lease_duration:{zero}\n  avoid_ros_namespace_conventions: false"
    )
}

/// A YAML scalar for a string (a JSON string is a YAML double-quoted scalar).
fn quoted(s: &str) -> String {
    serde_json::Value::from(s).to_string()
}

/// The text of `metadata.yaml`.
pub fn metadata_yaml(info: &BagInfo) -> String {
    let total: u64 = info.topics.iter().map(|t| t.count).sum();
    let duration = info.end_ns.saturating_sub(info.start_ns);
    let mut y = String::from("rosbag2_bagfile_information:\n  version: 5\n");
    let _ = write!(
        y,
        "  storage_identifier: mcap\n  duration:\n    nanoseconds: {duration}\n  \
         starting_time:\n    nanoseconds_since_epoch: {}\n  message_count: {total}\n  \
         topics_with_message_count:\n",
        info.start_ns
    );
    for t in &info.topics {
        let _ = write!(
            y,
            "    - topic_metadata:\n        name: {}\n        type: {}\n        \
             serialization_format: cdr\n        offered_qos_profiles: {}\n      \
             message_count: {}\n",
            quoted(&t.name),
            quoted(&t.ty),
            quoted(&t.qos),
            t.count
        );
    }
    let _ = write!(
        y,
        "  compression_format: \"\"\n  compression_mode: \"\"\n  relative_file_paths:\n    \
         - {file}\n  files:\n    - path: {file}\n      starting_time:\n        \
         nanoseconds_since_epoch: {}\n      duration:\n        nanoseconds: {duration}\n      \
         message_count: {total}\n",
        info.start_ns,
        file = quoted(&info.file)
    );
    y
}

/// Writes `folder/metadata.yaml` atomically.
pub fn write_metadata(folder: &Path, info: &BagInfo) -> std::io::Result<()> {
    navone_runtime::atomic_file::write_atomic(
        &folder.join("metadata.yaml"),
        metadata_yaml(info).as_bytes(),
    )
}
