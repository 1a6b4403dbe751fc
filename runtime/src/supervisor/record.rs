//! Recording every channel of a loop to an MCAP file (the format Foxglove opens): small
//! messages as JSON on topics named for their channels, maps as a JSON header on `/map` plus
//! the raw payload as an attachment. [`read_poses`] reads the `/pose` topic back for replay.

use crate::ipc::messages::{
    controller_state, plan_kind, replan_reason, ControllerStatusMsg, InstructionMsg, MapHeader,
    PlanMsg, PoseMsg, ReplanMsg, VelocityMsg,
};
use crate::tum::StampedPose;
use crate::Pose;
use mcap::records::MessageHeader;
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum RecordError {
    #[error("recording {path}: {detail}")]
    Mcap { path: PathBuf, detail: String },
}

pub const TOPICS: [&str; 7] = [
    "/pose",
    "/plan",
    "/cmd_vel",
    "/controller_status",
    "/instruction",
    "/replan",
    "/map",
];

pub struct Recorder {
    writer: mcap::Writer<BufWriter<File>>,
    channels: BTreeMap<&'static str, u16>,
    sequence: u32,
    path: PathBuf,
}

impl Recorder {
    pub fn create(path: &Path) -> Result<Self, RecordError> {
        let fail = |e: &dyn std::fmt::Display| RecordError::Mcap {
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
        for topic in TOPICS {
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
            log_time: crate::ipc::messages::now_ns(),
            publish_time: stamp_ns,
        };
        if let Err(e) = self.writer.write_to_known_channel(&header, data.as_bytes()) {
            tracing::warn!("recording {}: {e}", self.path.display());
        }
    }

    pub fn pose(&mut self, m: &PoseMsg) {
        let v = json!({"stamp_ns": m.stamp_ns, "seq": m.seq, "position": m.position,
            "orientation": m.orientation, "frame": m.frame});
        self.write("/pose", m.stamp_ns, &v);
    }

    pub fn plan(&mut self, m: &PlanMsg) {
        let v = json!({"stamp_ns": m.stamp_ns, "id": m.id, "instruction_id": m.instruction_id,
            "map_seq": m.map_seq, "request_id": m.request_id, "goal": m.goal,
            "plan_ms": m.plan_ms, "kind": plan_kind::name(m.kind), "waypoints": m.waypoints()});
        self.write("/plan", m.stamp_ns, &v);
    }

    pub fn velocity(&mut self, m: &VelocityMsg) {
        let v = json!({"stamp_ns": m.stamp_ns, "seq": m.seq, "v": m.v, "w": m.w});
        self.write("/cmd_vel", m.stamp_ns, &v);
    }

    pub fn controller_status(&mut self, m: &ControllerStatusMsg) {
        let v = json!({"stamp_ns": m.stamp_ns, "seq": m.seq, "plan_id": m.plan_id,
            "state": controller_state::name(m.state), "reason": m.reason(),
            "cross_track_m": m.cross_track_m, "progress_m": m.progress_m,
            "plan_length_m": m.plan_length_m});
        self.write("/controller_status", m.stamp_ns, &v);
    }

    pub fn instruction(&mut self, m: &InstructionMsg) {
        let v = json!({"stamp_ns": m.stamp_ns, "id": m.id, "text": m.text().unwrap_or("")});
        self.write("/instruction", m.stamp_ns, &v);
    }

    pub fn replan(&mut self, m: &ReplanMsg) {
        let v = json!({"stamp_ns": m.stamp_ns, "id": m.id, "instruction_id": m.instruction_id,
            "reason": replan_reason::name(m.reason), "kind": plan_kind::name(m.kind)});
        self.write("/replan", m.stamp_ns, &v);
    }

    /// The map's header as a message, its layers as an attachment `map_<seq>`.
    pub fn map(&mut self, header: &MapHeader, payload: &[u8]) {
        let v = json!({"stamp_ns": header.stamp_ns, "seq": header.seq,
            "meters_per_pixel": header.meters_per_pixel, "origin_x": header.origin_x,
            "origin_z": header.origin_z, "floor_y": header.floor_y, "width": header.width,
            "height": header.height, "layout": "rgb8 | sem8 | occ8, row-major",
            "attachment": format!("map_{}", header.seq)});
        self.write("/map", header.stamp_ns, &v);
        let attachment = mcap::Attachment {
            log_time: header.stamp_ns,
            create_time: header.stamp_ns,
            name: format!("map_{}", header.seq),
            media_type: "application/x-navone-map-v1".into(),
            data: std::borrow::Cow::Borrowed(payload),
        };
        if let Err(e) = self.writer.attach(&attachment) {
            tracing::warn!("recording {}: {e}", self.path.display());
        }
    }

    /// Writes the summary and closes the file.
    pub fn finish(mut self) -> Result<(), RecordError> {
        self.writer
            .finish()
            .map(|_| ())
            .map_err(|e| RecordError::Mcap {
                path: self.path.clone(),
                detail: e.to_string(),
            })
    }
}

/// The `/pose` messages of a recording, stamped with their publish times (seconds).
pub fn read_poses(path: &Path) -> Result<Vec<StampedPose>, RecordError> {
    let fail = |detail: String| RecordError::Mcap {
        path: path.into(),
        detail,
    };
    let bytes = std::fs::read(path).map_err(|e| fail(e.to_string()))?;
    let mut out = Vec::new();
    for msg in mcap::MessageStream::new(&bytes).map_err(|e| fail(e.to_string()))? {
        let msg = msg.map_err(|e| fail(e.to_string()))?;
        if msg.channel.topic != "/pose" {
            continue;
        }
        let v: Value = serde_json::from_slice(&msg.data)
            .map_err(|e| fail(format!("pose message {}: {e}", msg.sequence)))?;
        let arr = |key: &str, n: usize| -> Option<Vec<f64>> {
            let a: Vec<f64> = v
                .get(key)?
                .as_array()?
                .iter()
                .filter_map(|x| x.as_f64())
                .collect();
            (a.len() == n).then_some(a)
        };
        let (Some(p), Some(q)) = (arr("position", 3), arr("orientation", 4)) else {
            return Err(fail(format!(
                "pose message {}: expected position[3] and orientation[4]",
                msg.sequence
            )));
        };
        let Some(pose) = Pose::from_r2r([p[0], p[1], p[2]], [q[0], q[1], q[2], q[3]]) else {
            return Err(fail(format!(
                "pose message {}: degenerate quaternion",
                msg.sequence
            )));
        };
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

#[cfg(test)]
mod tests {
    use super::*;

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
