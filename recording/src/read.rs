//! Reading a recording back: the poses the replay publishes again. It reads our bags and
//! MCAP files written by other tools (`ros2 bag record`, Foxglove), compressed or not.

use super::encode::from_cdr;
use super::ros_msgs::PoseStamped;
use super::{bag, zup, RecordingError, POSE};
use navone_rgbd::tum::StampedPose;
use navone_runtime::Pose;
use std::path::Path;

/// The poses of a recording (a bag folder or an `.mcap` file), stamped with their publish
/// times (seconds), in NavOne's Y-up world. They come from the `/pose` topic, or where a file
/// has none, from its one `geometry_msgs/msg/PoseStamped` topic.
pub fn read_poses(path: &Path) -> Result<Vec<StampedPose>, RecordingError> {
    let fail = |detail: String| RecordingError::Mcap {
        path: path.into(),
        detail,
    };
    let (_, bytes) = bag::read_mcap(path)?;
    let topic = pose_topic(&bytes).map_err(fail)?;
    let mut out = Vec::new();
    for msg in mcap::MessageStream::new(&bytes).map_err(|e| fail(e.to_string()))? {
        let msg = msg.map_err(|e| fail(e.to_string()))?;
        if msg.channel.topic != topic {
            continue;
        }
        let bad = |why: String| fail(format!("{topic} message {}: {why}", msg.sequence));
        if msg.channel.message_encoding != "cdr" {
            return Err(bad(format!(
                "encoding {:?}; expected cdr",
                msg.channel.message_encoding
            )));
        }
        let m: PoseStamped = from_cdr(&msg.data).map_err(bad)?;
        let pose = pose_of(&m).map_err(bad)?;
        let stamp = match msg.publish_time {
            0 => msg.log_time,
            t => t,
        };
        out.push(StampedPose {
            t: stamp as f64 * 1e-9,
            pose,
        });
    }
    if out.is_empty() {
        return Err(fail(format!("no messages on {topic}")));
    }
    Ok(out)
}

/// A recorded pose in NavOne's Y-up world, refused when not finite or not a rotation.
pub(super) fn pose_of(m: &PoseStamped) -> Result<Pose, String> {
    let (p, q) = (m.pose.position, m.pose.orientation);
    Pose::from_r2r(
        zup::point_back([p.x, p.y, p.z]),
        zup::orientation_back([q.x, q.y, q.z, q.w]),
    )
    .ok_or_else(|| "position not finite or orientation not a rotation".into())
}

/// The topic to read poses from: `/pose`, else the only `PoseStamped` topic.
fn pose_topic(bytes: &[u8]) -> Result<String, String> {
    let summary = mcap::Summary::read(bytes).map_err(|e| e.to_string())?;
    let Some(summary) = summary else {
        // No index (a file cut off by a crash): read it as a stream, by the usual name.
        return Ok(POSE.name.into());
    };
    let poses: Vec<&str> = summary
        .channels
        .values()
        .filter(|c| c.schema.as_ref().is_some_and(|s| s.name == POSE.ty))
        .map(|c| c.topic.as_str())
        .collect();
    match poses[..] {
        _ if poses.contains(&POSE.name) => Ok(POSE.name.into()),
        [one] => Ok(one.into()),
        [] => Err(format!("no {} topic", POSE.ty)),
        _ => Err(format!(
            "several {} topics and none named {}: {poses:?}",
            POSE.ty, POSE.name
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::encode::cdr;
    use crate::ros_msgs::{Header, Pose as RosPose, Time};
    use std::collections::BTreeMap;

    /// An MCAP file as another tool writes one: lz4 chunks, poses on a topic of its own
    /// naming beside another topic, no bag folder.
    fn foreign_file(path: &Path) {
        let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
        let mut w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Lz4))
            .profile("ros2")
            .create(file)
            .unwrap();
        let schema = w.add_schema(POSE.ty, "ros2msg", b"").unwrap();
        let poses = w
            .add_channel(schema, "/robot/pose", "cdr", &BTreeMap::new())
            .unwrap();
        let other = w
            .add_channel(0, "/chatter", "cdr", &BTreeMap::new())
            .unwrap();
        for i in 0..4u64 {
            let msg = PoseStamped {
                header: Header {
                    stamp: Time::from_ns(i),
                    frame_id: "map".into(),
                },
                pose: RosPose {
                    // 2 m ahead, i m to the left, yaw 90° left.
                    position: [2.0, i as f64, 0.0].into(),
                    orientation: [0.0, 0.0, 0.5f64.sqrt(), 0.5f64.sqrt()].into(),
                },
            };
            let header = |channel_id| mcap::records::MessageHeader {
                channel_id,
                sequence: i as u32,
                log_time: 5_000_000_000 + i * 250_000_000,
                publish_time: 0,
            };
            w.write_to_known_channel(&header(poses), &cdr(&msg))
                .unwrap();
            w.write_to_known_channel(&header(other), &[0, 1, 0, 0])
                .unwrap();
        }
        w.finish().unwrap();
    }

    #[test]
    fn poses_of_another_tools_compressed_file_are_found_and_turned_y_up() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("foreign.mcap");
        foreign_file(&path);
        let poses = read_poses(&path).unwrap();
        assert_eq!(poses.len(), 4);
        assert!(
            (poses[3].t - poses[0].t - 0.75).abs() < 1e-9,
            "log times stand in"
        );
        let p = poses[2].pose.position;
        // Habitat: 2 m ahead is −Z, 2 m left is −X.
        assert!((p.x + 2.0).abs() < 1e-9 && p.y.abs() < 1e-9 && (p.z + 2.0).abs() < 1e-9);
        assert!((poses[2].pose.yaw() - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
    }

    #[test]
    fn a_file_without_poses_is_refused_with_what_was_expected() {
        let dir = tempfile::tempdir().unwrap();
        let e = read_poses(dir.path()).unwrap_err().to_string();
        assert!(e.contains("without an .mcap file"), "{e}");
        let path = dir.path().join("empty.mcap");
        let mut w = mcap::Writer::new(std::io::BufWriter::new(
            std::fs::File::create(&path).unwrap(),
        ))
        .unwrap();
        w.finish().unwrap();
        drop(w);
        let e = read_poses(&path).unwrap_err().to_string();
        assert!(e.contains("no geometry_msgs/msg/PoseStamped topic"), "{e}");
    }
}
