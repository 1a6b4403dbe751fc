"""The runtime's messages as ctypes structures, field for field as the Rust `#[repr(C)]`
types in `ipc/src/messages/`. Each structure's `type_name()` is the iceoryx2 type
name the Rust side registers (it carries a layout version), so a mismatched definition is
refused by iceoryx2 instead of read as garbage. `layouts.json` (written from the Rust
definitions) is what the package's tests compare these with; the wire codes (state and
kind names) are read from it."""

import ctypes
import json
import pathlib

_DESCRIPTION = json.loads((pathlib.Path(__file__).with_name("layouts.json")).read_text())

LIMITS = _DESCRIPTION["limits"]
MAX_WAYPOINTS = LIMITS["MAX_WAYPOINTS"]
MAX_INSTRUCTION_BYTES = LIMITS["MAX_INSTRUCTION_BYTES"]
MAX_NODE_NAME = LIMITS["MAX_NODE_NAME"]
REJECT_SLOTS = LIMITS["REJECT_SLOTS"]
MAX_CHANNEL_NAME = LIMITS["MAX_CHANNEL_NAME"]
MAX_REASON = LIMITS["MAX_REASON"]

#: Wire codes by type, name to value (`WIRE_CODES["ControllerState"]["reached"]`).
WIRE_CODES = _DESCRIPTION["wire_codes"]


def code_name(kind: str, value: int) -> str:
    """The name of wire code `value` of `kind` ("unknown" when none names it)."""
    for name, v in WIRE_CODES[kind].items():
        if v == value:
            return name
    return "unknown"


u8, u32, u64, f64 = ctypes.c_uint8, ctypes.c_uint32, ctypes.c_uint64, ctypes.c_double


def _named(type_name: str):
    """Gives a structure iceoryx2's type name (what `iceoryx2.get_type_name` reads)."""

    def wrap(cls):
        cls.type_name = staticmethod(lambda: type_name)
        return cls

    return wrap


@_named("navone::PoseMsg/v2")
class PoseMsg(ctypes.Structure):
    _fields_ = [
        ("stamp_ns", u64),
        ("seq", u64),
        ("position", f64 * 3),
        ("orientation", f64 * 4),  # [x, y, z, w]
        ("frame", u32),  # PoseFrame
        ("_pad", u32),
    ]


@_named("navone::PlanMsg/v2")
class PlanMsg(ctypes.Structure):
    _fields_ = [
        ("stamp_ns", u64),
        ("id", u64),
        ("instruction_id", u64),
        ("map_seq", u64),
        ("request_id", u64),
        ("goal", f64 * 3),
        ("plan_ms", f64),
        ("kind", u32),  # PlanKind
        ("len", u32),
        ("waypoints", (f64 * 2) * MAX_WAYPOINTS),  # world (x, z)
    ]


@_named("navone::VelocityMsg/v2")
class VelocityMsg(ctypes.Structure):
    _fields_ = [
        ("stamp_ns", u64),
        ("seq", u64),
        ("v", f64),
        ("w", f64),
        ("deadline_ns", u64),
    ]


@_named("navone::ControllerStatusMsg/v2")
class ControllerStatusMsg(ctypes.Structure):
    _fields_ = [
        ("stamp_ns", u64),
        ("seq", u64),
        ("plan_id", u64),
        ("cross_track_m", f64),
        ("progress_m", f64),
        ("plan_length_m", f64),
        ("state", u32),  # ControllerState
        ("reason", u8 * 24),
        ("_pad", u32),
    ]


@_named("navone::InstructionMsg/v4")
class InstructionMsg(ctypes.Structure):
    _fields_ = [
        ("stamp_ns", u64),
        ("id", u64),
        ("goal", f64 * 3),  # [x, y, z] when has_goal is 1: a goal without words
        ("has_goal", u32),
        ("len", u32),
        ("text", u8 * MAX_INSTRUCTION_BYTES),
    ]


@_named("navone::ReplanMsg/v2")
class ReplanMsg(ctypes.Structure):
    _fields_ = [
        ("stamp_ns", u64),
        ("id", u64),
        ("instruction_id", u64),
        ("reason", u32),  # ReplanReason
        ("kind", u32),  # PlanKind
    ]


@_named("navone::MissionStatusMsg/v1")
class MissionStatusMsg(ctypes.Structure):
    _fields_ = [
        ("stamp_ns", u64),
        ("seq", u64),
        ("instruction_id", u64),
        ("finished", u64),
        ("goal_distance_m", f64),  # NaN: no goal known
        ("state", u32),  # MissionState
        ("reason_len", u32),
        ("reason", u8 * MAX_REASON),
    ]


@_named("navone::RejectCount/v1")
class RejectCount(ctypes.Structure):
    _fields_ = [("count", u64), ("channel", u8 * MAX_CHANNEL_NAME)]


@_named("navone::NodeStatusMsg/v3")
class NodeStatusMsg(ctypes.Structure):
    _fields_ = [
        ("stamp_ns", u64),
        ("seq", u64),
        ("pid", u32),
        ("state", u32),  # NodeState
        ("name", u8 * MAX_NODE_NAME),
        ("busy_since_ns", u64),
        ("dropped", u64),
        ("rejected", u64),
        ("rejected_by", RejectCount * REJECT_SLOTS),
    ]


# Occupancy values of a map cell (the payload's last layer, `occ.png`).
OCC_FREE, OCC_OBSTACLE, OCC_UNKNOWN = 255, 0, 205


@_named("navone::MapHeader/v2")
class MapHeader(ctypes.Structure):
    """The user header of the map channel, whose `[u8]` payload is RGB, then semantic
    (MP3D-41 ids), then occupancy (255 free, 0 obstacle, 205 unknown), each row-major."""

    _fields_ = [
        ("stamp_ns", u64),
        ("seq", u64),
        ("meters_per_pixel", f64),
        ("origin_x", f64),
        ("origin_z", f64),
        ("floor_y", f64),
        ("width", u32),
        ("height", u32),
    ]


@_named("navone::FrameHeader/v2")
class FrameHeader(ctypes.Structure):
    _fields_ = [
        ("stamp_ns", u64),
        ("seq", u64),
        ("fx", f64),
        ("fy", f64),
        ("cx", f64),
        ("cy", f64),
        ("depth_scale", f64),
        ("position", f64 * 3),
        ("rotation", f64 * 4),
        ("width", u32),
        ("height", u32),
        ("has_labels", u32),
        ("_pad", u32),
    ]


#: Every structure, by its Rust name.
ALL = {
    cls.__name__: cls
    for cls in (
        PoseMsg,
        PlanMsg,
        VelocityMsg,
        ControllerStatusMsg,
        InstructionMsg,
        ReplanMsg,
        MissionStatusMsg,
        RejectCount,
        NodeStatusMsg,
        MapHeader,
        FrameHeader,
    )
}


def text_of(raw, length=None) -> str:
    """A fixed byte field as text: up to `length` bytes or the first NUL."""
    data = bytes(raw)
    if length is not None:
        data = data[: min(length, len(data))]
    return data.split(b"\0", 1)[0].decode("utf-8", errors="replace")
