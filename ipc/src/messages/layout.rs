//! Every message's memory layout as data (iceoryx2 type name, size, alignment, each field's
//! offset and size) and every wire code's values: what another language's definitions of the
//! messages must match. `python/navone/layouts.json` is this, written out; a test here keeps
//! the file equal to the Rust definitions, and the Python package's tests keep its ctypes
//! structures equal to the file, so the two languages cannot drift apart.

use super::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::mem::{align_of, offset_of, size_of};

#[derive(Debug, Serialize, PartialEq)]
pub struct Layout {
    /// The struct's name in Rust.
    pub name: &'static str,
    /// iceoryx2's type name of the payload or header (`navone::PoseMsg/v2`).
    pub type_name: &'static str,
    pub size: usize,
    pub align: usize,
    /// In declaration order.
    pub fields: Vec<FieldLayout>,
}

#[derive(Debug, Serialize, PartialEq)]
pub struct FieldLayout {
    pub name: &'static str,
    pub offset: usize,
    pub size: usize,
    pub align: usize,
}

/// The size and alignment of the field `f` picks out.
fn field_shape<T, F>(_: fn(&T) -> &F) -> (usize, usize) {
    (size_of::<F>(), align_of::<F>())
}

macro_rules! layout {
    ($t:ident { $($f:ident),+ $(,)? }) => {
        Layout {
            name: stringify!($t),
            // SAFETY: `type_name` only returns the name the derive was given.
            type_name: unsafe { <$t as ZeroCopySend>::type_name() },
            size: size_of::<$t>(),
            align: align_of::<$t>(),
            fields: vec![$({
                let (size, align) = field_shape(|m: &$t| &m.$f);
                FieldLayout { name: stringify!($f), offset: offset_of!($t, $f), size, align }
            }),+],
        }
    };
}

/// Every message that crosses a process boundary, and the struct nested in one.
pub fn layouts() -> Vec<Layout> {
    vec![
        layout!(PoseMsg {
            stamp_ns,
            seq,
            position,
            orientation,
            frame,
            _pad
        }),
        layout!(PlanMsg {
            stamp_ns,
            id,
            instruction_id,
            map_seq,
            request_id,
            goal,
            plan_ms,
            kind,
            len,
            waypoints
        }),
        layout!(VelocityMsg {
            stamp_ns,
            seq,
            v,
            w,
            deadline_ns
        }),
        layout!(ControllerStatusMsg {
            stamp_ns,
            seq,
            plan_id,
            cross_track_m,
            progress_m,
            plan_length_m,
            state,
            reason,
            _pad
        }),
        layout!(InstructionMsg {
            stamp_ns,
            id,
            goal,
            has_goal,
            len,
            text
        }),
        layout!(ReplanMsg {
            stamp_ns,
            id,
            instruction_id,
            reason,
            kind
        }),
        layout!(MissionStatusMsg {
            stamp_ns,
            seq,
            instruction_id,
            finished,
            goal_distance_m,
            state,
            reason_len,
            reason
        }),
        layout!(RejectCount { count, channel }),
        layout!(NodeStatusMsg {
            stamp_ns,
            seq,
            pid,
            state,
            name,
            busy_since_ns,
            dropped,
            rejected,
            rejected_by
        }),
        layout!(MapHeader {
            stamp_ns,
            seq,
            meters_per_pixel,
            origin_x,
            origin_z,
            floor_y,
            width,
            height
        }),
        layout!(FrameHeader {
            stamp_ns,
            seq,
            fx,
            fy,
            cx,
            cy,
            depth_scale,
            position,
            rotation,
            width,
            height,
            has_labels,
            _pad
        }),
    ]
}

/// Every wire code by type: name to value.
pub fn wire_codes() -> BTreeMap<&'static str, BTreeMap<&'static str, u32>> {
    let table = |names: &'static [(&'static str, u32)]| names.iter().copied().collect();
    BTreeMap::from([
        ("PoseFrame", table(PoseFrame::NAMES)),
        ("PlanKind", table(PlanKind::NAMES)),
        ("ControllerState", table(ControllerState::NAMES)),
        ("ReplanReason", table(ReplanReason::NAMES)),
        ("NodeState", table(NodeState::NAMES)),
        ("MissionState", table(MissionState::NAMES)),
    ])
}

/// The file's content: layouts, wire codes and the limits other code must respect.
pub fn description() -> serde_json::Value {
    serde_json::json!({
        "layouts": layouts(),
        "wire_codes": wire_codes(),
        "limits": {
            "MAX_WAYPOINTS": MAX_WAYPOINTS,
            "MAX_INSTRUCTION_BYTES": MAX_INSTRUCTION_BYTES,
            "MAX_NODE_NAME": MAX_NODE_NAME,
            "REJECT_SLOTS": REJECT_SLOTS,
            "MAX_CHANNEL_NAME": MAX_CHANNEL_NAME,
            "MAX_REASON": MAX_REASON,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The gateway sends a message as its bytes: every byte of it must be a field's.
    #[test]
    fn no_message_has_padding() {
        for l in layouts() {
            let mut end = 0;
            for f in &l.fields {
                assert_eq!(f.offset, end, "{}: a gap before {}", l.name, f.name);
                end += f.size;
            }
            assert_eq!(end, l.size, "{}: padding at the end", l.name);
        }
    }

    /// Fields listed in order, each where the previous one ends (after the padding its
    /// alignment needs), and the struct ending with the last: no field can be left out.
    #[test]
    fn every_field_of_every_message_is_listed() {
        for l in layouts() {
            let mut end = 0usize;
            for f in &l.fields {
                assert_eq!(
                    f.offset,
                    end.next_multiple_of(f.align),
                    "{}: a field is missing before {}",
                    l.name,
                    f.name
                );
                end = f.offset + f.size;
            }
            assert_eq!(
                end.next_multiple_of(l.align),
                l.size,
                "{}: a field is missing at the end",
                l.name
            );
        }
    }

    /// `NAVONE_BLESS=1 cargo test -p navone-ipc layout` rewrites the file.
    #[test]
    fn the_python_package_file_matches_the_rust_messages() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../python/navone/layouts.json");
        let want = serde_json::to_string_pretty(&description()).unwrap() + "\n";
        if std::env::var_os("NAVONE_BLESS").is_some() {
            std::fs::write(path, &want).unwrap();
        }
        let have = std::fs::read_to_string(path).unwrap_or_default();
        assert!(
            have == want,
            "{path} differs from the Rust messages: a layout changed; rerun with NAVONE_BLESS=1, \
             then update python/navone/messages.py to match"
        );
    }
}
