//! Reading a recording back: the poses the replay publishes again. It reads our bags and
//! MCAP files written by other tools (`ros2 bag record`, Foxglove), compressed or not.

use super::encode::from_cdr;
use super::ros_msgs::PoseStamped;
use super::{bag, zup, RecordingError, POSE};
use crate::tum::StampedPose;
use crate::Pose;
use std::path::Path;

/// The poses of a recording (a bag folder or an `.mcap` file), stamped with their publish
/// times (seconds), in NavOne's Y-up world. They come from the `/pose` topic, or where a file
/// has none, from its one `geometry_msgs/msg/PoseStamped` topic.
pub fn read_poses(path: &Path) -> Result<Vec<StampedPose>, RecordingError> {
    let fail = |detail: String| RecordingError::Mcap {
        path: path.into(),
        detail,
    };
    let file = bag::find_mcap(path)?;
    let bytes = std::fs::read(&file).map_err(|e| fail(format!("{}: {e}", file.display())))?;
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
        let (p, q) = (m.pose.position, m.pose.orientation);
        let pose = Pose::from_r2r(
            zup::point_back([p.x, p.y, p.z]),
            zup::orientation_back([q.x, q.y, q.z, q.w]),
        )
        .ok_or_else(|| bad("position not finite or orientation not a rotation".into()))?;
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
