//! NavOne's messages as the ROS 2 messages of a recording, and CDR itself: [`cdr`] writes a
//! message with the 4-byte encapsulation header (`CDR_LE`) that ROS 2 and MCAP readers
//! expect, [`from_cdr`] reads one back in either byte order. Stamps are wall-clock
//! nanoseconds (ROS time), positions Z-up ([`super::zup`]). Map and camera payloads come
//! from another process: each is checked against its header before any byte is read.

use super::ros_msgs::*;
use super::{zup, BASE_FRAME, CAMERA_FRAME, MAP_FRAME};
use navone_ipc::messages::{
    frame_layers, map_layers, ControllerStatusMsg, FrameHeader, InstructionMsg, MapHeader,
    MessageError, NodeStatusMsg, PlanMsg, PoseMsg, ReplanMsg, VelocityMsg,
};
use navone_runtime::map::{OCC_FREE, OCC_OBSTACLE};
use serde::{de::DeserializeOwned, Serialize};

/// The encapsulation header of little-endian plain CDR.
const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// A message as CDR with its encapsulation header.
pub fn cdr<T: Serialize>(msg: &T) -> Vec<u8> {
    let mut out = CDR_LE.to_vec();
    // Alignment counts from the end of the encapsulation header, where the writer starts.
    // Writing into a Vec fails only for an unknown-length sequence, which no type here has.
    cdr_encoding::to_writer::<T, byteorder::LittleEndian, _>(&mut out, msg)
        .expect("every recorded type has a CDR form");
    out
}

/// Reads a CDR message (either byte order) after its encapsulation header.
pub fn from_cdr<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, String> {
    let (head, body) = bytes
        .split_at_checked(4)
        .ok_or_else(|| format!("{} bytes; expected a 4-byte CDR header first", bytes.len()))?;
    let read = match head[..2] {
        [0x00, 0x01] => cdr_encoding::from_bytes::<T, byteorder::LittleEndian>(body),
        [0x00, 0x00] => cdr_encoding::from_bytes::<T, byteorder::BigEndian>(body),
        _ => {
            return Err(format!(
                "encapsulation {head:02x?}; expected plain CDR (00 00 or 00 01)"
            ))
        }
    };
    read.map(|(m, _)| m).map_err(|e| e.to_string())
}

fn header(stamp_ns: u64, frame: &str) -> Header {
    Header {
        stamp: Time::from_ns(stamp_ns),
        frame_id: frame.into(),
    }
}

fn ros_pose(position: [f64; 3], orientation: [f64; 4]) -> Pose {
    Pose {
        position: zup::point(position).into(),
        orientation: zup::orientation(orientation).into(),
    }
}

pub fn pose(m: &PoseMsg, stamp_ns: u64) -> PoseStamped {
    PoseStamped {
        header: header(stamp_ns, MAP_FRAME),
        pose: ros_pose(m.position, m.orientation),
    }
}

/// `map → child` at `pose`; `header` is the parent's (`map`).
fn transform(header: Header, child: &str, pose: Pose) -> TfMessage {
    TfMessage {
        transforms: vec![TransformStamped {
            header,
            child_frame_id: child.into(),
            transform: Transform {
                translation: pose.position,
                rotation: pose.orientation,
            },
        }],
    }
}

/// `map → base_link` at a recorded pose.
pub fn pose_transform(p: &PoseStamped) -> TfMessage {
    transform(p.header.clone(), BASE_FRAME, p.pose)
}

/// The path (waypoints at the goal's height) and what the plan answers.
pub fn plan(m: &PlanMsg, stamp_ns: u64) -> (Path, PlanInfo) {
    let level = [0.0, 0.0, 0.0, 1.0];
    let poses = m
        .waypoints()
        .iter()
        .map(|w| PoseStamped {
            header: header(stamp_ns, MAP_FRAME),
            pose: ros_pose([w[0], m.goal[1], w[1]], level),
        })
        .collect();
    let path = Path {
        header: header(stamp_ns, MAP_FRAME),
        poses,
    };
    let info = PlanInfo {
        header: header(stamp_ns, MAP_FRAME),
        id: m.id,
        instruction_id: m.instruction_id,
        map_seq: m.map_seq,
        request_id: m.request_id,
        kind: m.kind.name().into(),
        plan_ms: m.plan_ms,
        goal: zup::point(m.goal).into(),
    };
    (path, info)
}

/// A command in the body frame: forward speed on X, turn rate about Z (positive left).
pub fn velocity(m: &VelocityMsg, stamp_ns: u64) -> TwistStamped {
    TwistStamped {
        header: header(stamp_ns, BASE_FRAME),
        twist: Twist {
            linear: [m.v, 0.0, 0.0].into(),
            angular: [0.0, 0.0, m.w].into(),
        },
    }
}

pub fn controller_status(m: &ControllerStatusMsg, stamp_ns: u64) -> ControllerStatus {
    ControllerStatus {
        header: header(stamp_ns, ""),
        plan_id: m.plan_id,
        state: m.state.name().into(),
        reason: m.reason().into(),
        cross_track_m: m.cross_track_m,
        progress_m: m.progress_m,
        plan_length_m: m.plan_length_m,
    }
}

pub fn instruction(m: &InstructionMsg, stamp_ns: u64) -> Instruction {
    Instruction {
        header: header(stamp_ns, ""),
        id: m.id,
        text: m.text().unwrap_or("").into(),
    }
}

pub fn replan(m: &ReplanMsg, stamp_ns: u64) -> Replan {
    Replan {
        header: header(stamp_ns, ""),
        id: m.id,
        instruction_id: m.instruction_id,
        reason: m.reason.name().into(),
        kind: m.kind.name().into(),
    }
}

/// A heartbeat; `busy_s` from its `busy_since_ns` and the beat's own stamp.
pub fn heartbeat(m: &NodeStatusMsg, stamp_ns: u64) -> Heartbeat {
    let busy_ns = match m.busy_since_ns {
        0 => 0,
        t => m.stamp_ns.saturating_sub(t),
    };
    Heartbeat {
        header: header(stamp_ns, ""),
        node: m.name().into(),
        state: m.state.name().into(),
        pid: m.pid,
        seq: m.seq,
        busy_s: busy_ns as f64 * 1e-9,
        dropped: m.dropped,
        rejected: m.rejected,
        rejected_by: m
            .rejected_by
            .iter()
            .filter(|r| r.count > 0)
            .map(|r| RejectCount {
                channel: r.channel().into(),
                count: r.count,
            })
            .collect(),
    }
}

/// A recorded map: the occupancy grid and the RGB and semantic layers as images.
pub struct MapRecord {
    pub occupancy: OccupancyGrid,
    pub rgb: Image,
    pub semantic: Image,
}

fn image(
    stamp_ns: u64,
    frame: &str,
    (width, height): (u32, u32),
    encoding: &str,
    data: Vec<u8>,
) -> Image {
    let step = (data.len() / height.max(1) as usize) as u32;
    Image {
        header: header(stamp_ns, frame),
        height,
        width,
        encoding: encoding.into(),
        is_bigendian: 0,
        step,
        data,
    }
}

/// ROS occupancy of a NavOne cell: 0 free, 100 occupied, -1 (255) unknown (and any value
/// that is neither free nor an obstacle).
fn occupancy_of(cell: u8) -> u8 {
    match cell {
        OCC_FREE => 0,
        OCC_OBSTACLE => 100,
        _ => 255,
    }
}

/// A map sample as ROS messages. The grid's rows run the other way from the map's: NavOne's
/// row axis (+Z) is ROS's −X, so the grid is flipped to keep a right-handed cell frame, turned
/// −90° about Z, with its origin at the corner of NavOne's last row on the floor.
pub fn map(h: &MapHeader, payload: &[u8], stamp_ns: u64) -> Result<MapRecord, MessageError> {
    let [rgb, sem, occ] = map_layers(h, payload)?;
    let (w, rows) = (h.width as usize, h.height as usize);
    let data = (0..rows)
        .rev()
        .flat_map(|r| occ[r * w..(r + 1) * w].iter().map(|&c| occupancy_of(c)))
        .collect();
    let far_z = h.origin_z + rows as f64 * h.meters_per_pixel;
    let yaw = -std::f64::consts::FRAC_PI_2;
    let origin = Pose {
        position: zup::point([h.origin_x, h.floor_y, far_z]).into(),
        orientation: [0.0, 0.0, (yaw / 2.0).sin(), (yaw / 2.0).cos()].into(),
    };
    let occupancy = OccupancyGrid {
        header: header(stamp_ns, MAP_FRAME),
        info: MapMetaData {
            map_load_time: Time::from_ns(stamp_ns),
            resolution: h.meters_per_pixel as f32,
            width: h.width,
            height: h.height,
            origin,
        },
        data,
    };
    let size = (h.width, h.height);
    Ok(MapRecord {
        occupancy,
        rgb: image(stamp_ns, MAP_FRAME, size, "rgb8", rgb.to_vec()),
        semantic: image(stamp_ns, MAP_FRAME, size, "mono8", sem.to_vec()),
    })
}

/// A recorded camera frame: colour, depth (metres), labels when sent, the intrinsics, and
/// where the camera was.
pub struct FrameRecord {
    pub image: Image,
    pub depth: Image,
    pub labels: Option<Image>,
    pub info: CameraInfo,
    pub tf: TfMessage,
}

pub fn frame(h: &FrameHeader, payload: &[u8], stamp_ns: u64) -> Result<FrameRecord, MessageError> {
    // The same checks the mapper makes (size, intrinsics, pose) before any byte is used.
    let layers = frame_layers(h, payload)?;
    let size = (h.width, h.height);
    let scale = h.depth_scale as f32;
    let depth = layers
        .depth
        .chunks_exact(2)
        .flat_map(|d| (u16::from_le_bytes([d[0], d[1]]) as f32 / scale).to_le_bytes())
        .collect();
    let labels = layers
        .labels
        .map(|l| image(stamp_ns, CAMERA_FRAME, size, "mono8", l.to_vec()));
    let (fx, fy, cx, cy) = (h.fx, h.fy, h.cx, h.cy);
    let info = CameraInfo {
        header: header(stamp_ns, CAMERA_FRAME),
        height: h.height,
        width: h.width,
        distortion_model: "plumb_bob".into(),
        d: vec![0.0; 5],
        k: [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
        binning_x: 0,
        binning_y: 0,
        roi: RegionOfInterest::default(),
    };
    let camera = Pose {
        position: zup::point(h.position).into(),
        orientation: zup::optical_orientation(h.rotation).into(),
    };
    Ok(FrameRecord {
        image: image(stamp_ns, CAMERA_FRAME, size, "rgb8", layers.rgb.to_vec()),
        depth: image(stamp_ns, CAMERA_FRAME, size, "32FC1", depth),
        labels,
        info,
        tf: transform(header(stamp_ns, MAP_FRAME), CAMERA_FRAME, camera),
    })
}

/// A 4 × 3 map of 0.5 m cells with its corner at (1, 2) on a floor at 0.1 m, for tests.
#[cfg(test)]
pub(crate) fn small_map_header() -> MapHeader {
    MapHeader {
        meters_per_pixel: 0.5,
        origin_x: 1.0,
        origin_z: 2.0,
        floor_y: 0.1,
        width: 4,
        height: 3,
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use navone_runtime::map::OCC_UNKNOWN;
    use navone_runtime::Pose as NavPose;

    #[test]
    fn a_pose_is_plain_little_endian_cdr_with_doubles_aligned_after_the_header() {
        let m = PoseMsg::new(&NavPose::from_yaw(1.0, 0.2, -3.0, 0.5), 7, 1);
        let msg = pose(&m, 1_700_000_000_123_456_789);
        let bytes = cdr(&msg);
        // header 4 | stamp 8 | frame_id 4 + "map\0" | 7 doubles, already 8-aligned at 16.
        assert_eq!(bytes.len(), 4 + 8 + 8 + 7 * 8);
        assert_eq!(&bytes[..4], &[0, 1, 0, 0]);
        assert_eq!(&bytes[16..20], b"map\0");
        assert_eq!(from_cdr::<PoseStamped>(&bytes).unwrap(), msg);
        assert_eq!(
            msg.header.stamp,
            Time {
                sec: 1_700_000_000,
                nanosec: 123_456_789
            }
        );
        // Habitat (1, 0.2, −3) is 3 m ahead, 1 m right, 0.2 m up.
        assert_eq!(
            msg.pose.position,
            Vector3 {
                x: 3.0,
                y: -1.0,
                z: 0.2
            }
        );
    }

    #[test]
    fn big_endian_cdr_reads_and_a_foreign_encapsulation_is_refused() {
        let msg = velocity(
            &VelocityMsg {
                v: 0.5,
                w: -0.25,
                ..Default::default()
            },
            3,
        );
        let mut be = vec![0, 0, 0, 0];
        be.extend(cdr_encoding::to_vec::<_, byteorder::BigEndian>(&msg).unwrap());
        assert_eq!(from_cdr::<TwistStamped>(&be).unwrap(), msg);
        let mut xcdr2 = cdr(&msg);
        xcdr2[1] = 0x07;
        let e = from_cdr::<TwistStamped>(&xcdr2).unwrap_err();
        assert!(e.contains("expected plain CDR"), "{e}");
        assert!(from_cdr::<TwistStamped>(&[0, 1])
            .unwrap_err()
            .contains("4-byte"));
    }

    /// The occupancy a ROS consumer finds under a Z-up point: inverse of the grid's origin.
    fn lookup(g: &OccupancyGrid, x: f64, y: f64) -> Option<u8> {
        let o = g.info.origin;
        let q = o.orientation;
        let yaw = 2.0 * q.z.atan2(q.w);
        let (dx, dy) = (x - o.position.x, y - o.position.y);
        let (c, s) = ((-yaw).cos(), (-yaw).sin());
        let (gx, gy) = (dx * c - dy * s, dx * s + dy * c);
        let res = g.info.resolution as f64;
        let (col, row) = ((gx / res).floor() as i64, (gy / res).floor() as i64);
        let w = g.info.width as i64;
        ((0..w).contains(&col) && (0..g.info.height as i64).contains(&row))
            .then(|| g.data[(row * w + col) as usize])
    }

    #[test]
    fn a_map_cell_is_found_where_ros_looks_for_it() {
        let h = small_map_header();
        let n = 12;
        let mut payload = vec![0u8; 5 * n];
        payload[4 * n..].fill(OCC_FREE);
        payload[4 * n + 3] = OCC_OBSTACLE; // row 0, column 3
        payload[4 * n + 4] = OCC_UNKNOWN; // row 1, column 0
        let g = map(&h, &payload, 5).unwrap().occupancy;
        assert_eq!(g.info.origin.position.z, 0.1, "the grid lies on the floor");
        let centre = |row: f64, col: f64| {
            let [x, y, _] = zup::point([1.0 + (col + 0.5) * 0.5, 0.1, 2.0 + (row + 0.5) * 0.5]);
            (x, y)
        };
        let at = |row, col| {
            let (x, y) = centre(row, col);
            lookup(&g, x, y)
        };
        assert_eq!(at(0.0, 3.0), Some(100));
        assert_eq!(at(1.0, 0.0), Some(255), "unknown is -1");
        assert_eq!(at(2.0, 3.0), Some(0));
        assert_eq!(at(0.0, 2.0), Some(0));
        assert_eq!(at(3.0, 0.0), None, "outside the map");
        let short = map(&h, &payload[1..], 5).err().unwrap();
        assert!(short.to_string().contains("59"), "{short}");
    }

    #[test]
    fn a_frame_records_depth_in_metres_and_the_camera_looking_ahead() {
        let h = FrameHeader {
            stamp_ns: 1,
            fx: 100.0,
            fy: 100.0,
            cx: 1.0,
            cy: 0.5,
            depth_scale: 1000.0,
            rotation: [0.0, 0.0, 0.0, 1.0],
            position: [0.0, 1.2, 0.0],
            width: 2,
            height: 1,
            ..Default::default()
        };
        let mut payload = vec![9u8; 6];
        payload.extend(1500u16.to_le_bytes());
        payload.extend(0u16.to_le_bytes());
        let f = frame(&h, &payload, 2).unwrap();
        let depth: Vec<f32> = f
            .depth
            .data
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        assert_eq!(depth, [1.5, 0.0]);
        assert_eq!((f.depth.encoding.as_str(), f.depth.step), ("32FC1", 8));
        assert_eq!((f.image.step, f.info.k[2]), (6, 1.0));
        assert!(f.labels.is_none());
        let t = &f.tf.transforms[0];
        assert_eq!(t.child_frame_id, CAMERA_FRAME);
        assert_eq!(
            t.transform.translation,
            Vector3 {
                x: 0.0,
                y: 0.0,
                z: 1.2
            }
        );
        assert!(frame(&h, &payload[..9], 2).is_err());
    }
}
