//! Reading back what a controller saw and did in a recording, in the order it was logged:
//! the maps (occupancy with its RGB and semantic layers), the plans with their kind and
//! goal, the poses, the velocity commands and the controller's status. A replay of the
//! controller (`navone-controller replay`) steps a fresh one along these.

use super::encode::from_cdr;
use super::read::pose_of;
use super::ros_msgs::{
    ControllerStatus, Image, OccupancyGrid, Path as RosPath, PlanInfo, PoseStamped, Time,
    TwistStamped,
};
use super::{bag, zup, RecordingError, CONTROLLER_STATUS, MAP, MAP_RGB, MAP_SEMANTIC, PLAN};
use super::{PLAN_INFO, POSE, VELOCITY};
use image::{GrayImage, RgbImage};
use navone_runtime::categories::NUM_CATEGORIES;
use navone_runtime::map::{MapMeta, TopDownMap, OCC_FREE, OCC_OBSTACLE, OCC_UNKNOWN};
use navone_runtime::Pose;
use std::collections::HashMap;
use std::path::Path;

/// One thing the controller saw or did, at `log_ns` (when the recorder logged it) with the
/// message's own stamp `stamp_ns` (both wall-clock nanoseconds).
#[derive(Debug, Clone)]
pub struct Logged {
    pub log_ns: u64,
    pub stamp_ns: u64,
    pub what: Seen,
}

impl Logged {
    /// The message's stamp in seconds.
    pub fn stamp_s(&self) -> f64 {
        self.stamp_ns as f64 * 1e-9
    }
}

#[derive(Debug, Clone)]
pub enum Seen {
    Map(TopDownMap),
    Plan(RecordedPlan),
    Pose(Pose),
    /// Forward speed, m/s, and turn rate, rad/s (positive left).
    Command {
        v: f64,
        w: f64,
    },
    Status {
        state: String,
        reason: String,
    },
}

/// A plan as its `/plan` path and `/plan_info` give it, in the Y-up world.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedPlan {
    pub id: u64,
    /// The plan kind's name (`network`, `explore`, …).
    pub kind: String,
    pub goal: [f64; 3],
    pub waypoints: Vec<[f64; 3]>,
}

/// The topics read.
const READ: [&str; 8] = [
    POSE.name,
    PLAN.name,
    PLAN_INFO.name,
    VELOCITY.name,
    CONTROLLER_STATUS.name,
    MAP.name,
    MAP_RGB.name,
    MAP_SEMANTIC.name,
];

/// Everything of a recording (a bag folder or an `.mcap` file) a controller replay needs, in
/// logged order. A plan's path is paired with its `/plan_info` (logged together); a map's
/// RGB and semantic layers with its grid by stamp, blank where the recording lacks them.
pub fn read_control(path: &Path) -> Result<Vec<Logged>, RecordingError> {
    let fail = |detail: String| RecordingError::Mcap {
        path: path.into(),
        detail,
    };
    let (_, bytes) = bag::read_mcap(path)?;
    let mut reader = Reader::default();
    for msg in mcap::MessageStream::new(&bytes).map_err(|e| fail(e.to_string()))? {
        let msg = msg.map_err(|e| fail(e.to_string()))?;
        let topic = msg.channel.topic.as_str();
        if !READ.contains(&topic) {
            continue;
        }
        let bad = |why: String| fail(format!("{topic} message {}: {why}", msg.sequence));
        if msg.channel.message_encoding != "cdr" {
            let encoding = &msg.channel.message_encoding;
            return Err(bad(format!("encoding {encoding:?}; expected cdr")));
        }
        reader.take(topic, msg.log_time, &msg.data).map_err(bad)?;
    }
    Ok(reader.finish())
}

/// What has been read so far: the events, and what waits for its partner.
#[derive(Default)]
struct Reader {
    out: Vec<Logged>,
    /// Paths by stamp, until their `/plan_info`.
    paths: HashMap<u64, RosPath>,
    rgb: HashMap<u64, Image>,
    sem: HashMap<u64, Image>,
}

impl Reader {
    /// One message of `topic` logged at `log_ns`.
    fn take(&mut self, topic: &str, log_ns: u64, data: &[u8]) -> Result<(), String> {
        let (stamp, what) = match topic {
            t if t == POSE.name => {
                let m: PoseStamped = from_cdr(data)?;
                (m.header.stamp, Seen::Pose(pose_of(&m)?))
            }
            t if t == PLAN.name => {
                let m: RosPath = from_cdr(data)?;
                self.paths.insert(ns(m.header.stamp), m);
                return Ok(());
            }
            t if t == PLAN_INFO.name => {
                let info: PlanInfo = from_cdr(data)?;
                let path = self.paths.remove(&ns(info.header.stamp)).ok_or_else(|| {
                    format!("plan {} has no path of its stamp on {}", info.id, PLAN.name)
                })?;
                (info.header.stamp, Seen::Plan(plan_of(&info, &path)))
            }
            t if t == VELOCITY.name => {
                let m: TwistStamped = from_cdr(data)?;
                let (v, w) = (m.twist.linear.x, m.twist.angular.z);
                (m.header.stamp, Seen::Command { v, w })
            }
            t if t == CONTROLLER_STATUS.name => {
                let m: ControllerStatus = from_cdr(data)?;
                let (state, reason) = (m.state, m.reason);
                (m.header.stamp, Seen::Status { state, reason })
            }
            t if t == MAP.name => {
                let m: OccupancyGrid = from_cdr(data)?;
                (m.header.stamp, Seen::Map(map_of(&m)?))
            }
            t => {
                let m: Image = from_cdr(data)?;
                let layers = if t == MAP_RGB.name {
                    &mut self.rgb
                } else {
                    &mut self.sem
                };
                layers.insert(ns(m.header.stamp), m);
                return Ok(());
            }
        };
        self.out.push(Logged {
            log_ns,
            stamp_ns: ns(stamp),
            what,
        });
        Ok(())
    }

    /// The events, each map with its layers (logged right after its grid).
    fn finish(mut self) -> Vec<Logged> {
        for m in &mut self.out {
            if let Seen::Map(map) = &mut m.what {
                let (rgb, sem) = (self.rgb.remove(&m.stamp_ns), self.sem.remove(&m.stamp_ns));
                add_layers(map, rgb, sem);
            }
        }
        self.out
    }
}

fn ns(t: Time) -> u64 {
    t.sec.max(0) as u64 * 1_000_000_000 + t.nanosec as u64
}

fn plan_of(info: &PlanInfo, path: &RosPath) -> RecordedPlan {
    let g = info.goal;
    let waypoints = path
        .poses
        .iter()
        .map(|p| {
            let q = p.pose.position;
            zup::point_back([q.x, q.y, q.z])
        })
        .collect();
    RecordedPlan {
        id: info.id,
        kind: info.kind.clone(),
        goal: zup::point_back([g.x, g.y, g.z]),
        waypoints,
    }
}

/// A NavOne cell of a ROS occupancy value: 0 free, 100 occupied, anything else unknown.
fn cell_of(ros: u8) -> u8 {
    match ros {
        0 => OCC_FREE,
        100 => OCC_OBSTACLE,
        _ => OCC_UNKNOWN,
    }
}

/// The occupancy layer and metadata of a recorded grid (the inverse of
/// [`super::encode::map`]: rows flipped back, the origin at the corner of row 0), with blank
/// RGB and semantic layers.
fn map_of(g: &OccupancyGrid) -> Result<TopDownMap, String> {
    let (w, h) = (g.info.width, g.info.height);
    if g.data.len() != w as usize * h as usize {
        return Err(format!("{} cells; expected {w}×{h}", g.data.len()));
    }
    let o = g.info.origin.position;
    let [origin_x, floor_y, far_z] = zup::point_back([o.x, o.y, o.z]);
    // The cell size travels as an `f32`: to the micrometre it is the map's own.
    let s = (g.info.resolution as f64 * 1e6).round() / 1e6;
    let meta = MapMeta {
        meters_per_pixel: s,
        origin_x,
        origin_z: far_z - h as f64 * s,
        width: w,
        height: h,
        floor_y,
    };
    let occ = GrayImage::from_fn(w, h, |x, y| {
        let row = (h - 1 - y) as usize;
        image::Luma([cell_of(g.data[row * w as usize + x as usize])])
    });
    TopDownMap::new(meta, RgbImage::new(w, h), GrayImage::new(w, h), occ).map_err(|e| e.to_string())
}

/// A map's RGB and semantic layers from their recorded images, where those fit it.
fn add_layers(map: &mut TopDownMap, rgb: Option<Image>, sem: Option<Image>) {
    let (w, h) = (map.width(), map.height());
    let fits = |m: &Image, channels: usize| {
        m.width == w && m.height == h && m.data.len() == w as usize * h as usize * channels
    };
    if let Some(img) = rgb.filter(|m| m.encoding == "rgb8" && fits(m, 3)) {
        if let Some(layer) = RgbImage::from_raw(w, h, img.data) {
            map.rgb = layer;
        }
    }
    let known = |m: &Image| m.data.iter().all(|&c| (c as usize) < NUM_CATEGORIES);
    if let Some(img) = sem.filter(|m| m.encoding == "mono8" && fits(m, 1) && known(m)) {
        if let Some(layer) = GrayImage::from_raw(w, h, img.data) {
            map.sem = layer;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::encode::{self, cdr};
    use crate::Topic;
    use navone_ipc::messages::{
        ControllerState, ControllerStatusMsg, MapHeader, PlanKind, PlanMsg, PoseMsg, VelocityMsg,
    };
    use serde::Serialize;
    use std::collections::BTreeMap;

    /// An MCAP file as the supervisor's recorder lays one out, message by message.
    struct File {
        w: mcap::Writer<std::io::BufWriter<std::fs::File>>,
        channels: BTreeMap<&'static str, u16>,
        seq: u32,
    }

    impl File {
        fn new(path: &Path) -> Self {
            let out = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
            let w = mcap::WriteOptions::new()
                .profile("ros2")
                .create(out)
                .unwrap();
            Self {
                w,
                channels: BTreeMap::new(),
                seq: 0,
            }
        }

        fn write<T: Serialize>(&mut self, topic: Topic, log_ns: u64, msg: &T) {
            let w = &mut self.w;
            let id = *self.channels.entry(topic.name).or_insert_with(|| {
                let schema = w.add_schema(topic.ty, "ros2msg", b"").unwrap();
                w.add_channel(schema, topic.name, "cdr", &BTreeMap::new())
                    .unwrap()
            });
            self.seq += 1;
            let header = mcap::records::MessageHeader {
                channel_id: id,
                sequence: self.seq,
                log_time: log_ns,
                publish_time: log_ns,
            };
            self.w.write_to_known_channel(&header, &cdr(msg)).unwrap();
        }
    }

    /// A 4 × 3 map: free but for an obstacle at row 0, column 3 and an
    /// unknown cell at row 1, column 0; RGB and semantic values that tell cells apart.
    fn map_message() -> (MapHeader, Vec<u8>) {
        let h = encode::small_map_header();
        let n = 12;
        let mut payload: Vec<u8> = (0..3 * n as u8).collect();
        payload.extend((0..n as u8).map(|i| i % 41));
        payload.extend([OCC_FREE; 12]);
        payload[4 * n + 3] = OCC_OBSTACLE;
        payload[4 * n + 4] = OCC_UNKNOWN;
        (h, payload)
    }

    #[test]
    fn a_recorded_loop_reads_back_as_the_controller_saw_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("loop.mcap");
        let mut f = File::new(&path);
        let (h, payload) = map_message();
        let m = encode::map(&h, &payload, 1_000).unwrap();
        f.write(MAP, 10, &m.occupancy);
        f.write(MAP_RGB, 10, &m.rgb);
        f.write(MAP_SEMANTIC, 10, &m.semantic);
        let mut plan = PlanMsg::new(&[[1.5, 0.1, 2.5], [2.5, 0.1, 3.0]]).unwrap();
        (plan.id, plan.kind, plan.goal) = (7, PlanKind::EXPLORE, [2.5, 0.1, 3.0]);
        let (path_msg, info) = encode::plan(&plan, 2_000);
        f.write(PLAN, 20, &path_msg);
        f.write(PLAN_INFO, 20, &info);
        let pose = Pose::from_yaw(1.5, 0.0, 2.5, 0.3);
        f.write(
            POSE,
            30,
            &encode::pose(&PoseMsg::new(&pose, 3_000, 1), 3_000),
        );
        let status = ControllerStatusMsg {
            plan_id: 7,
            state: ControllerState::BLOCKED,
            ..Default::default()
        };
        f.write(
            CONTROLLER_STATUS,
            40,
            &encode::controller_status(&status, 4_000),
        );
        let cmd = VelocityMsg {
            v: 0.25,
            w: -0.5,
            ..Default::default()
        };
        f.write(VELOCITY, 41, &encode::velocity(&cmd, 4_001));
        f.w.finish().unwrap();
        drop(f);

        let seen = read_control(&path).unwrap();
        assert_eq!(
            seen.len(),
            5,
            "the map's layers and the plan's info are no events"
        );
        let Seen::Map(map) = &seen[0].what else {
            panic!("{:?} first; expected the map", seen[0].what)
        };
        assert_eq!((seen[0].log_ns, seen[0].stamp_ns), (10, 1_000));
        assert_eq!(map.meta.origin_x, 1.0);
        assert!((map.meta.origin_z - 2.0).abs() < 1e-12 && map.meta.floor_y == 0.1);
        assert_eq!(
            map.occ.as_raw()[..],
            payload[48..],
            "rows back in NavOne's order"
        );
        assert_eq!(map.rgb.as_raw()[..], payload[..36]);
        assert_eq!(map.sem.as_raw()[..], payload[36..48]);
        let Seen::Plan(p) = &seen[1].what else {
            panic!("{:?}; expected the plan", seen[1].what)
        };
        assert_eq!((p.id, p.kind.as_str()), (7, "explore"));
        let near = |a: [f64; 3], b: [f64; 3]| (0..3).all(|i| (a[i] - b[i]).abs() < 1e-9);
        assert!(near(p.goal, [2.5, 0.1, 3.0]), "{:?}", p.goal);
        assert!(near(p.waypoints[0], [1.5, 0.1, 2.5]), "{:?}", p.waypoints);
        let Seen::Pose(q) = &seen[2].what else {
            panic!("{:?}; expected the pose", seen[2].what)
        };
        assert!((q.yaw() - 0.3).abs() < 1e-9 && (q.position.z - 2.5).abs() < 1e-9);
        assert!(matches!(&seen[3].what, Seen::Status { state, .. } if state == "blocked"));
        assert!(matches!(seen[4].what, Seen::Command { v: 0.25, w: -0.5 }));
        assert_eq!(seen[4].stamp_ns, 4_001);
    }

    #[test]
    fn a_broken_message_is_named_by_topic_and_sequence() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.mcap");
        let mut f = File::new(&path);
        let (h, payload) = map_message();
        let mut grid = encode::map(&h, &payload, 1).unwrap().occupancy;
        grid.data.pop();
        f.write(MAP, 10, &grid);
        f.w.finish().unwrap();
        drop(f);
        let e = read_control(&path).unwrap_err().to_string();
        assert!(e.contains("/map message 1: 11 cells; expected 4×3"), "{e}");
    }
}
