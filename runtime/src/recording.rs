//! The format of a loop's recording, shared by the supervisor that writes it and the
//! simulated robot that replays it: an MCAP file (the format Foxglove opens) with one topic
//! per channel, small messages as JSON, maps as a JSON header on `/map` plus the raw
//! payload as an attachment. The encoders here are the only definition of each message's
//! recorded form; [`read_poses`] reads the `/pose` topic back.

use crate::ipc::messages::{
    ControllerStatusMsg, InstructionMsg, MapHeader, PlanMsg, PoseMsg, ReplanMsg, VelocityMsg,
};
use crate::tum::StampedPose;
use crate::Pose;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum RecordingError {
    #[error("recording {path}: {detail}")]
    Mcap { path: PathBuf, detail: String },
}

pub const POSE: &str = "/pose";
pub const PLAN: &str = "/plan";
pub const VELOCITY: &str = "/cmd_vel";
pub const CONTROLLER_STATUS: &str = "/controller_status";
pub const INSTRUCTION: &str = "/instruction";
pub const REPLAN: &str = "/replan";
pub const MAP: &str = "/map";

/// Every topic of a recording.
pub const TOPICS: [&str; 7] = [
    POSE,
    PLAN,
    VELOCITY,
    CONTROLLER_STATUS,
    INSTRUCTION,
    REPLAN,
    MAP,
];

/// The media type of a map payload attachment (`rgb8 | sem8 | occ8`, row-major).
pub const MAP_MEDIA_TYPE: &str = "application/x-navone-map-v1";

/// The name of the attachment that holds map `seq`'s payload.
pub fn map_attachment(seq: u64) -> String {
    format!("map_{seq}")
}

pub fn pose(m: &PoseMsg) -> Value {
    json!({"stamp_ns": m.stamp_ns, "seq": m.seq, "position": m.position,
        "orientation": m.orientation, "frame": m.frame.0})
}

pub fn plan(m: &PlanMsg) -> Value {
    json!({"stamp_ns": m.stamp_ns, "id": m.id, "instruction_id": m.instruction_id,
        "map_seq": m.map_seq, "request_id": m.request_id, "goal": m.goal,
        "plan_ms": m.plan_ms, "kind": m.kind.name(), "waypoints": m.waypoints()})
}

pub fn velocity(m: &VelocityMsg) -> Value {
    json!({"stamp_ns": m.stamp_ns, "seq": m.seq, "v": m.v, "w": m.w})
}

pub fn controller_status(m: &ControllerStatusMsg) -> Value {
    json!({"stamp_ns": m.stamp_ns, "seq": m.seq, "plan_id": m.plan_id,
        "state": m.state.name(), "reason": m.reason(),
        "cross_track_m": m.cross_track_m, "progress_m": m.progress_m,
        "plan_length_m": m.plan_length_m})
}

pub fn instruction(m: &InstructionMsg) -> Value {
    json!({"stamp_ns": m.stamp_ns, "id": m.id, "text": m.text().unwrap_or("")})
}

pub fn replan(m: &ReplanMsg) -> Value {
    json!({"stamp_ns": m.stamp_ns, "id": m.id, "instruction_id": m.instruction_id,
        "reason": m.reason.name(), "kind": m.kind.name()})
}

/// A map's header; its layers go into the attachment [`map_attachment`] names.
pub fn map_header(h: &MapHeader) -> Value {
    json!({"stamp_ns": h.stamp_ns, "seq": h.seq,
        "meters_per_pixel": h.meters_per_pixel, "origin_x": h.origin_x,
        "origin_z": h.origin_z, "floor_y": h.floor_y, "width": h.width,
        "height": h.height, "layout": "rgb8 | sem8 | occ8, row-major",
        "attachment": map_attachment(h.seq)})
}

/// Reads a recorded pose back (`None` when the fields are missing or the quaternion is
/// degenerate).
fn decode_pose(v: &Value) -> Option<Pose> {
    let arr = |key: &str, n: usize| -> Option<Vec<f64>> {
        let a: Vec<f64> = v
            .get(key)?
            .as_array()?
            .iter()
            .filter_map(|x| x.as_f64())
            .collect();
        (a.len() == n).then_some(a)
    };
    let (p, q) = (arr("position", 3)?, arr("orientation", 4)?);
    Pose::from_r2r([p[0], p[1], p[2]], [q[0], q[1], q[2], q[3]])
}

/// The `/pose` messages of a recording, stamped with their publish times (seconds).
pub fn read_poses(path: &Path) -> Result<Vec<StampedPose>, RecordingError> {
    let fail = |detail: String| RecordingError::Mcap {
        path: path.into(),
        detail,
    };
    let bytes = std::fs::read(path).map_err(|e| fail(e.to_string()))?;
    let mut out = Vec::new();
    for msg in mcap::MessageStream::new(&bytes).map_err(|e| fail(e.to_string()))? {
        let msg = msg.map_err(|e| fail(e.to_string()))?;
        if msg.channel.topic != POSE {
            continue;
        }
        let v: Value = serde_json::from_slice(&msg.data)
            .map_err(|e| fail(format!("pose message {}: {e}", msg.sequence)))?;
        let pose = decode_pose(&v).ok_or_else(|| {
            fail(format!(
                "pose message {}: expected position[3] and orientation[4] of a rotation",
                msg.sequence
            ))
        })?;
        out.push(StampedPose {
            t: msg.publish_time as f64 * 1e-9,
            pose,
        });
    }
    if out.is_empty() {
        return Err(fail("no /pose messages".into()));
    }
    Ok(out)
}
