"""`Loop`: a client of one running NavOne loop (one namespace) over iceoryx2.

It subscribes to the robot's pose, the map, the planner's plans and the controller's status
with the services' own settings (so it can join a running loop or start before it), keeps
the newest of each, and can send an instruction and wait for the robot to reach its goal.
A client that connects late still gets the current plan and map: the runtime's senders hand
their last sample to new subscribers within a heartbeat (0.1 s).

Everything read comes from other processes: a message that does not validate is dropped and
counted in `Loop.rejected`, never returned.
"""

import ctypes
import math
import time
from typing import Dict, NamedTuple, Optional

import iceoryx2 as iox2
import numpy as np

from .messages import (
    MAX_INSTRUCTION_BYTES,
    MAX_WAYPOINTS,
    ControllerStatusMsg,
    InstructionMsg,
    MapHeader,
    PlanMsg,
    PoseMsg,
    code_name,
    text_of,
)

# What the Rust side (ipc/src/bus.rs) gives every service: a client must ask for
# the same, or iceoryx2 refuses to open a service the runtime created.
_MAX_NODES, _MAX_PUBLISHERS, _MAX_SUBSCRIBERS = 32, 4, 16
# The runtime's senders hand their last sample to late subscribers on each heartbeat.
_HISTORY_POLL_S = 0.1
# (history, buffer) per channel, as `Names` in bus.rs.
_CHANNELS = {
    "pose": (1, 1),
    "plan": (1, 2),
    "controller_status": (1, 4),
    "instruction": (1, 4),
    "map": (1, 1),
}


class Pose(NamedTuple):
    stamp_ns: int
    position: tuple  # world (x, y, z), Y up
    orientation: tuple  # quaternion (x, y, z, w)
    yaw: float  # about +Y, 0 facing -Z


class Plan(NamedTuple):
    id: int
    instruction_id: int
    kind: str  # "network", "reextract", "explore" or "explored"
    goal: tuple  # world (x, y, z)
    plan_ms: float
    waypoints: np.ndarray  # (N, 2) world (x, z)


class Status(NamedTuple):
    stamp_ns: int
    plan_id: int
    state: str  # "following", "reached", "blocked", "stopped"
    reason: str
    cross_track_m: float
    progress_m: float
    plan_length_m: float


class Map(NamedTuple):
    seq: int
    meters_per_pixel: float
    origin: tuple  # world (x, z) of pixel (0, 0)'s corner
    floor_y: float
    rgb: np.ndarray  # (H, W, 3) uint8
    semantic: np.ndarray  # (H, W) uint8, MP3D-41 ids
    occupancy: np.ndarray  # (H, W) uint8, 255 free, 0 obstacle, 205 unknown


def _finite(*values) -> bool:
    return all(math.isfinite(v) for v in values)


class Loop:
    """A client of the loop in `namespace` (the supervisor's `namespace:`)."""

    def __init__(self, namespace: str = "default", name: str = "python_client"):
        self.namespace = namespace
        # Running on iceoryx2's defaults is the normal case: its notice that no config file
        # was found is not a warning here (the runtime's nodes hold it back too).
        iox2.set_log_level(iox2.LogLevel.Error)
        try:
            self._node = (
                iox2.NodeBuilder.new()
                .name(iox2.NodeName.new(name))
                .create(iox2.ServiceType.Ipc)
            )
        finally:
            iox2.set_log_level_from_env_or_default()
        self._subscribers = {
            topic: self._service(topic, cls).subscriber_builder().create()
            for topic, cls in (
                ("pose", PoseMsg),
                ("plan", PlanMsg),
                ("controller_status", ControllerStatusMsg),
            )
        }
        self._subscribers["map"] = (
            self._service("map", iox2.Slice[ctypes.c_uint8], header=MapHeader)
            .subscriber_builder()
            .create()
        )
        self._listeners = {
            topic: self._event(topic).listener_builder().create()
            for topic in self._subscribers
        }
        self._instructions = self._service("instruction", InstructionMsg).publisher_builder().create()
        self._instruction_notifier = self._event("instruction").notifier_builder().create()
        self._latest: Dict[str, object] = {}
        self._plan_instruction: Dict[int, int] = {}
        self._last_sent: Optional[int] = None
        #: Messages dropped because they did not validate, per channel.
        self.rejected: Dict[str, int] = {topic: 0 for topic in self._subscribers}

    def _name(self, topic: str):
        return iox2.ServiceName.new(f"navone/{self.namespace}/{topic}")

    def _service(self, topic: str, payload, header=None):
        history, buffer = _CHANNELS[topic]
        builder = self._node.service_builder(self._name(topic)).publish_subscribe(payload)
        if header is not None:
            builder = builder.user_header(header)
        return (
            builder.history_size(history)
            .subscriber_max_buffer_size(buffer)
            .max_publishers(_MAX_PUBLISHERS)
            .max_subscribers(_MAX_SUBSCRIBERS)
            .max_nodes(_MAX_NODES)
            .open_or_create()
        )

    def _event(self, topic: str):
        return (
            self._node.service_builder(self._name(topic))
            .event()
            .max_nodes(_MAX_NODES)
            .max_notifiers(_MAX_SUBSCRIBERS)
            .max_listeners(_MAX_SUBSCRIBERS)
            .open_or_create()
        )

    # -- receiving ---------------------------------------------------------------------

    def _drain(self, topic: str) -> None:
        """Takes every sample of `topic` received since the last call, keeping the newest
        valid one (and, for plans, which instruction each plan was made for)."""
        self._listeners[topic].try_wait()
        subscriber = self._subscribers[topic]
        while True:
            sample = subscriber.receive()
            if sample is None:
                return
            try:
                value = self._decode(topic, sample)
            finally:
                sample.delete()
            if value is None:
                self.rejected[topic] += 1
                continue
            self._latest[topic] = value
            if topic == "plan":
                self._plan_instruction[value.id] = value.instruction_id

    def _decode(self, topic: str, sample):
        if topic == "map":
            return self._decode_map(sample)
        cls = {"pose": PoseMsg, "plan": PlanMsg, "controller_status": ControllerStatusMsg}[topic]
        msg = cls.from_buffer_copy(sample.payload().contents)
        return {"pose": _pose, "plan": _plan, "controller_status": _status}[topic](msg)

    def _decode_map(self, sample) -> Optional[Map]:
        h = MapHeader.from_buffer_copy(sample.user_header().contents)
        payload = sample.payload()
        n = h.width * h.height
        if n == 0 or payload.len() != 5 * n or not _finite(h.meters_per_pixel, h.origin_x, h.origin_z):
            return None
        data = np.frombuffer(payload.as_memory_view(), dtype=np.uint8).copy()
        return Map(
            seq=h.seq,
            meters_per_pixel=h.meters_per_pixel,
            origin=(h.origin_x, h.origin_z),
            floor_y=h.floor_y,
            rgb=data[: 3 * n].reshape(h.height, h.width, 3),
            semantic=data[3 * n : 4 * n].reshape(h.height, h.width),
            occupancy=data[4 * n :].reshape(h.height, h.width),
        )

    def _newest(self, topic: str, timeout: float, accept=lambda value: True):
        """The newest value of `topic`, waiting up to `timeout` s for one that `accept`s."""
        deadline = time.monotonic() + timeout
        while True:
            self._drain(topic)
            value = self._latest.get(topic)
            if value is not None and accept(value):
                return value
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            self._wait(topic, remaining)

    def _wait(self, topic: str, remaining: float) -> None:
        """Waits for `topic`'s next wake-up, at most `remaining` s and at most one heartbeat:
        a sample handed over as history (to a client that joined late) comes without one."""
        self._listeners[topic].timed_wait(
            iox2.Duration.from_secs_f64(min(remaining, _HISTORY_POLL_S))
        )

    def pose(self, timeout: float = 0.0) -> Optional[Pose]:
        """The robot's newest pose (None if none came within `timeout` s)."""
        return self._newest("pose", timeout)

    def plan(self, timeout: float = 0.0, instruction_id: Optional[int] = None) -> Optional[Plan]:
        """The newest plan; with `instruction_id`, the newest one made for that instruction
        (waiting up to `timeout` s for it)."""
        return self._newest(
            "plan", timeout, lambda p: instruction_id is None or p.instruction_id == instruction_id
        )

    def status(self, timeout: float = 0.0) -> Optional[Status]:
        """The controller's newest status."""
        return self._newest("controller_status", timeout)

    def map(self, timeout: float = 0.0) -> Optional[Map]:
        """The newest map, its three layers as NumPy arrays."""
        return self._newest("map", timeout)

    # -- instructing -------------------------------------------------------------------

    def send_instruction(self, text: str) -> int:
        """Sends `text` to the planner; returns the instruction's id."""
        data = text.encode("utf-8")
        if len(data) > MAX_INSTRUCTION_BYTES:
            raise ValueError(
                f"instruction of {len(data)} bytes: at most {MAX_INSTRUCTION_BYTES} fit a message"
            )
        msg = InstructionMsg()
        msg.stamp_ns = time.monotonic_ns()  # CLOCK_MONOTONIC, as every stamp of the loop
        msg.id = msg.stamp_ns
        msg.len = len(data)
        ctypes.memmove(msg.text, data, len(data))
        self._instructions.send_copy(msg)
        self._instruction_notifier.notify()
        self._last_sent = msg.id
        return msg.id

    def wait_result(self, timeout: float, instruction_id: Optional[int] = None) -> str:
        """Waits until the controller reports `reached` on a plan made for `instruction_id`
        (default: the last one sent, else the one the loop follows); returns "reached".
        Raises TimeoutError, naming the last status, when that does not happen in `timeout`
        seconds."""
        deadline = time.monotonic() + timeout
        while True:
            self._drain("plan")
            self._drain("controller_status")
            want = instruction_id if instruction_id is not None else self._last_sent
            if want is None and "plan" in self._latest:
                want = self._latest["plan"].instruction_id
            status = self._latest.get("controller_status")
            if (
                status is not None
                and status.state == "reached"
                and want is not None
                and self._plan_instruction.get(status.plan_id) == want
            ):
                return "reached"
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise TimeoutError(f"no result within {timeout} s; last status: {status}")
            self._wait("controller_status", remaining)


def _pose(m: PoseMsg) -> Optional[Pose]:
    p, q = tuple(m.position), tuple(m.orientation)
    norm = math.sqrt(sum(v * v for v in q))
    if not _finite(*p, *q) or abs(norm - 1.0) > 1e-3:
        return None
    x, y, z, w = q
    # The forward vector R(q)·(0, 0, -1) on the ground plane; yaw = atan2(-fx, -fz).
    fx, fz = -2.0 * (x * z + w * y), -(1.0 - 2.0 * (x * x + y * y))
    return Pose(m.stamp_ns, p, q, math.atan2(-fx, -fz))


def _plan(m: PlanMsg) -> Optional[Plan]:
    if not 0 < m.len <= MAX_WAYPOINTS:
        return None
    waypoints = np.ctypeslib.as_array(m.waypoints)[: m.len].copy()
    if not np.isfinite(waypoints).all() or not _finite(*m.goal, m.plan_ms):
        return None
    return Plan(m.id, m.instruction_id, code_name("PlanKind", m.kind), tuple(m.goal), m.plan_ms, waypoints)


def _status(m: ControllerStatusMsg) -> Optional[Status]:
    state = code_name("ControllerState", m.state)
    if state == "unknown" or not _finite(m.cross_track_m, m.progress_m, m.plan_length_m):
        return None
    return Status(
        m.stamp_ns,
        m.plan_id,
        state,
        text_of(m.reason),
        m.cross_track_m,
        m.progress_m,
        m.plan_length_m,
    )

