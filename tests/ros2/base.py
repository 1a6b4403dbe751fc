"""An independent ROS 2 peer for the bridge's end-to-end test: a unicycle robot base over
Eclipse Cyclone DDS, as a ROS 2 driver stack is seen on the wire. It publishes `/odom` and
`/tf` at 50 Hz (odometry that drifts 5 % in speed, and a localiser's `map → odom` that
corrects it every 2 s, so `map → odom` is never identity and jumps), integrates `/cmd_vel`
(a command holds 0.5 s, the base timeout the docs ask for), reads `/map`, `/navone/plan` and
`/navone/status`, and runs a scenario against a supervisor it starts itself:

  drive: a serving launch's missions: the first with faults on the way (odometry silent
         for 1.5 s, a burst of NaN, future-stamped and wrongly framed odometry, the
         instruction sent again on `/navone/instruction`, which replaces the mission), then
         the next instruction once it reached its goal, then a goal pose without words
         (`/goal_pose`), then SIGINT;
  kill:  the supervisor paused for 3 s (SIGSTOP, then SIGCONT) while driving, then killed
         with SIGKILL;
  episodes: a list of episodes of one house in one serving launch, the base carried to
         each start in turn (a jump of `map → odom`), for the reached-goal rate over DDS;
  camera: an RGB-D camera on the base, as a RealSense driver and robot_state_publisher
         publish it: the camera's mount on `/tf_static` (two links), `camera_info`, colour
         (`bgr8`) and registered depth (`16UC1`), stamped when the base was where the
         frame was taken and sent 40 ms later, as a camera's frames come behind its
         odometry; the base moves along the frames' poses between them. It reads back the
         map the live mapper built from them.

Prints one JSON object of what it measured; the Rust test judges it."""

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time

from cyclonedds.core import Listener, Policy, Qos
from cyclonedds.internal import InvalidSample
from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

import ros_types as m

RATE_HZ = 50.0
CMD_TIMEOUT_S = 0.5
RELOCALISE_EVERY_S = 2.0

RELIABLE = Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.History.KeepLast(10))
LATCHED = Qos(
    Policy.Reliability.Reliable(duration(seconds=1)),
    Policy.Durability.TransientLocal,
    Policy.History.KeepLast(1),
)
# Every status and plan, not only the newest: the test follows each change.
LATCHED_ALL = Qos(
    Policy.Reliability.Reliable(duration(seconds=1)),
    Policy.Durability.TransientLocal,
    Policy.History.KeepLast(64),
)


def stamp(t=None):
    t = time.time() if t is None else t
    return m.Time(sec=int(t), nanosec=int((t - int(t)) * 1e9))


def yaw_q(yaw):
    return m.Quaternion(z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def compose(a, b):
    """(x, y, yaw) a ∘ b."""
    ax, ay, at = a
    bx, by, bt = b
    return (ax + math.cos(at) * bx - math.sin(at) * by, ay + math.sin(at) * bx + math.cos(at) * by, at + bt)


def inverse(a):
    x, y, t = a
    return (-math.cos(t) * x - math.sin(t) * y, math.sin(t) * x - math.cos(t) * y, -t)


class Base:
    def __init__(self, start, drift):
        self.odom_scale = 1.0 + drift
        self.true = start
        self.map_odom = (1.5, -0.7, 0.6)
        self.odom = compose(inverse(self.map_odom), start)
        self.cmd = (0.0, 0.0, -1.0)
        self.relocalised_at = time.monotonic()

    def step(self, dt, now):
        v, w, at = self.cmd
        if now - at > CMD_TIMEOUT_S:
            v, w = 0.0, 0.0
        x, y, t = self.true
        self.true = (x + v * dt * math.cos(t), y + v * dt * math.sin(t), t + w * dt)
        ox, oy, ot = self.odom
        vo = v * self.odom_scale
        self.odom = (ox + vo * dt * math.cos(ot), oy + vo * dt * math.sin(ot), ot + w * dt)
        if now - self.relocalised_at >= RELOCALISE_EVERY_S:
            self.map_odom = compose(self.true, inverse(self.odom))
            self.relocalised_at = now
        return v != 0.0 or w != 0.0

    def teleport(self, pose):
        """The robot carried to `pose`: odometry goes on where it was, and the localiser
        finds it at once (a jump of `map → odom`)."""
        self.true = pose
        self.map_odom = compose(self.true, inverse(self.odom))
        self.cmd = (0.0, 0.0, -1.0)


def odometry(pose, frame="odom", child="base_link", t=None):
    x, y, yaw = pose
    o = m.Odometry(header=m.Header(stamp=stamp(t), frame_id=frame), child_frame_id=child)
    o.pose.pose = m.Pose(position=m.Point(x=x, y=y), orientation=yaw_q(yaw))
    return o


def transform(parent, child, pose, t=None):
    x, y, yaw = pose
    return m.TransformStamped(
        header=m.Header(stamp=stamp(t), frame_id=parent),
        child_frame_id=child,
        transform=m.Transform(translation=m.Vector3(x=x, y=y), rotation=yaw_q(yaw)),
    )


def lerp_pose(a, b, f):
    """(x, y, yaw) a fraction `f` of the way from a to b, turning the short way."""
    turn = math.atan2(math.sin(b[2] - a[2]), math.cos(b[2] - a[2]))
    return (a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), a[2] + f * turn)


def valid(samples):
    """The samples that carry data (not a writer's dispose or unregister)."""
    return [s for s in samples if not isinstance(s, InvalidSample)]


class Commands(Listener):
    """Every /cmd_vel sample with its arrival time, taken as it arrives."""

    def __init__(self):
        super().__init__()
        self.lock = threading.Lock()
        self.got = []

    def on_data_available(self, reader):
        now = time.monotonic()
        for s in valid(reader.take(64)):
            with self.lock:
                self.got.append((now, s.linear.x, s.angular.z))

    def since(self, i):
        with self.lock:
            return self.got[i:]


class Peer:
    def __init__(self, args):
        self.args = args
        dp = DomainParticipant(int(os.environ.get("ROS_DOMAIN_ID", "0")))
        self.dp = dp
        self.odom_w = DataWriter(dp, Topic(dp, "rt/odom", m.Odometry), qos=RELIABLE)
        self.tf_w = DataWriter(dp, Topic(dp, "rt/tf", m.TFMessage), qos=RELIABLE)
        self.instr_w = DataWriter(dp, Topic(dp, "rt/navone/instruction", m.String), qos=RELIABLE)
        self.goal_w = DataWriter(dp, Topic(dp, "rt/goal_pose", m.PoseStamped), qos=RELIABLE)
        self.cmds = Commands()
        self.cmd_r = DataReader(dp, Topic(dp, "rt/cmd_vel", m.Twist), qos=RELIABLE, listener=self.cmds)
        self.map_r = DataReader(dp, Topic(dp, "rt/map", m.OccupancyGrid), qos=LATCHED)
        self.plan_r = DataReader(dp, Topic(dp, "rt/navone/plan", m.Path), qos=LATCHED_ALL)
        self.status_r = DataReader(dp, Topic(dp, "rt/navone/status", m.String), qos=LATCHED_ALL)
        x, y, yaw = args.start
        self.base = Base((x, y, yaw), args.drift)
        self.map = None
        self.plans = 0
        self.statuses = []
        self.silent = False
        self.odom_sent_at = []
        self.bad_sent = 0
        self.t_next = time.monotonic()
        self.last_status = {}

    def tick(self):
        """One base period: commands in, integrate, odometry and TF out, readers drained."""
        now = time.monotonic()
        for t, v, w in self.cmds.since(len(self.cmds_seen)):
            self.cmds_seen.append((t, v, w))
            self.base.cmd = (v, w, t)
        self.base.step(1.0 / RATE_HZ, now)
        if not self.silent:
            self.odom_w.write(odometry(self.base.odom))
            self.odom_sent_at.append(time.monotonic())
            self.tf_w.write(m.TFMessage(transforms=[
                transform("map", "odom", self.base.map_odom),
                transform("odom", "base_link", self.base.odom),
            ]))
        self.read(now)
        self.t_next += 1.0 / RATE_HZ
        time.sleep(max(0.0, self.t_next - time.monotonic()))

    def read(self, now):
        """The map, plans and statuses that came."""
        for g in valid(self.map_r.take(4)):
            self.map = g
        self.plans += len(valid(self.plan_r.take(64)))
        for s in valid(self.status_r.take(64)):
            st = json.loads(s.data)
            self.last_status = st
            last = self.status()
            if (last.get("state"), last.get("instruction")) != (st["state"], st["instruction"]):
                self.statuses.append({"t": now, **st})

    def run_for(self, seconds, until=None):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.tick()
            if until is not None and until():
                return True
            self.check_supervisor()
        return False

    def check_supervisor(self):
        """A supervisor that exits before the scenario stops it ends the scenario at once,
        rather than after every wait for what it no longer sends has timed out."""
        sup = getattr(self, "sup", None)
        if sup is not None and not getattr(self, "stopping", False) and sup.poll() is not None:
            log = os.path.join(self.args.out, f"supervisor-{self.args.mode}.log")
            raise SystemExit(f"the supervisor exited with {sup.returncode} before the scenario stopped it; see {log}")

    def status(self):
        return self.statuses[-1] if self.statuses else {}

    def state(self):
        return self.status().get("state")

    def moving_cmd_after(self, t):
        return any(ts > t and (v != 0.0 or w != 0.0) for ts, v, w in self.cmds_seen)

    def first_zero_after(self, t):
        return next((ts - t for ts, v, w in self.cmds_seen if ts > t and v == 0.0 and w == 0.0), None)

    def start_supervisor(self):
        self.cmds_seen = []
        log = open(os.path.join(self.args.out, f"supervisor-{self.args.mode}.log"), "w")
        self.sup = subprocess.Popen(self.args.supervisor, stdout=log, stderr=subprocess.STDOUT)

    def latencies_ms(self):
        """For every command, the time since the newest odometry sent before it."""
        out, j = [], 0
        sent = self.odom_sent_at
        for ts, _, _ in self.cmds_seen:
            while j + 1 < len(sent) and sent[j + 1] <= ts:
                j += 1
            if sent and sent[j] <= ts:
                out.append(1000.0 * (ts - sent[j]))
        return out

    def save_map(self):
        if self.map is None:
            return None
        g = self.map
        with open(os.path.join(self.args.out, "map.bin"), "wb") as f:
            f.write(bytes((v + 256) % 256 for v in g.data))
        o = g.info.origin
        return {
            "frame": g.header.frame_id,
            "width": g.info.width,
            "height": g.info.height,
            "resolution": g.info.resolution,
            "origin": [o.position.x, o.position.y, o.position.z],
            "origin_q": [o.orientation.x, o.orientation.y, o.orientation.z, o.orientation.w],
        }

    def bad_odometry(self, seconds):
        """NaN, 10-s-future and wrongly framed odometry between the good ones."""
        kinds = [
            lambda: odometry((math.nan, 0.0, 0.0)),
            lambda: odometry(self.base.odom, t=time.time() + 10.0),
            lambda: odometry(self.base.odom, frame="map"),
            lambda: odometry(self.base.odom, child="camera_link"),
        ]
        end, i = time.monotonic() + seconds, 0
        while time.monotonic() < end:
            self.odom_w.write(kinds[i % len(kinds)]())
            self.bad_sent += 1
            i += 1
            self.tick()

    def drive(self):
        r = {}
        self.start_supervisor()
        r["map_s"] = self.run_for(90, lambda: self.map is not None) and time.monotonic()
        r["driving"] = self.run_for(90, lambda: self.moving_cmd_after(0))
        self.run_for(2.0)
        # Odometry silent for 1.5 s.
        t = time.monotonic()
        self.silent = True
        self.run_for(1.5)
        self.silent = False
        r["silence_zero_s"] = self.first_zero_after(t)
        resumed = time.monotonic()
        r["resumed"] = self.run_for(10, lambda: self.moving_cmd_after(resumed))
        r["resumed_after_s"] = time.monotonic() - resumed
        # Bad odometry: the launch keeps running and so does the robot.
        t = time.monotonic()
        self.bad_odometry(1.0)
        r["bad_sent"] = self.bad_sent
        r["alive_after_bad"] = self.sup.poll() is None
        r["moving_during_bad"] = self.moving_cmd_after(t)
        # A second instruction over ROS 2: the same words, a new instruction of the loop.
        plans = self.plans
        t = time.monotonic()
        self.instr_w.write(m.String(data=self.args.instruction))
        self.run_for(20, lambda: self.plans > plans and self.statuses[-1]["state"] == "driving")
        r["plans_after_instruction"] = self.plans - plans
        r["states_after_instruction"] = [s["state"] for s in self.statuses if s["t"] > t]
        # To the end of that mission: the launch serves on and waits.
        self.run_for(200, lambda: self.state() == "reached")
        r["first_reached"] = self.status()
        r["alive_after_reached"] = self.sup.poll() is None
        r["pose_at_first_reached"] = list(self.base.true)
        # The next instruction in the same launch.
        t = time.monotonic()
        self.instr_w.write(m.String(data=self.args.next_instruction))
        self.run_for(200, lambda: self.status().get("instruction") == self.args.next_instruction
                     and self.state() in ("reached", "failed"))
        r["states_after_next"] = [s["state"] for s in self.statuses if s["t"] > t]
        r["next_status"] = self.status()
        # A goal pose, as RViz's "2D Goal Pose" sends it: no words.
        gx, gy = self.args.goal_pose
        t = time.monotonic()
        goal = m.PoseStamped(header=m.Header(stamp=stamp(), frame_id="map"),
                             pose=m.Pose(position=m.Point(x=gx, y=gy), orientation=yaw_q(0.0)))
        self.goal_w.write(goal)
        done = lambda: any(s["t"] > t and s["state"] in ("reached", "failed")
                           and s["instruction"].startswith("go to (") for s in self.statuses)
        self.run_for(200, done)
        r["goal_status"] = self.status()
        x, y, _ = self.base.true
        r["goal_pose_distance_m"] = math.hypot(x - gx, y - gy)
        self.run_for(1.0)
        r["moving_while_waiting"] = self.moving_cmd_after(time.monotonic() - 0.5)
        self.stopping = True
        self.sup.send_signal(signal.SIGINT)
        self.run_for(15, lambda: self.sup.poll() is not None)
        r["supervisor_exit"] = self.sup.poll()
        self.run_for(1.0)
        r["last_cmd"] = list(self.cmds_seen[-1][1:]) if self.cmds_seen else None
        r["states"] = [s["state"] for s in self.statuses]
        r["final_status"] = self.statuses[-1] if self.statuses else None
        lat = sorted(self.latencies_ms())
        r["latency_ms"] = {
            "n": len(lat),
            "p50": lat[len(lat) // 2] if lat else None,
            "p99": lat[min(len(lat) - 1, int(0.99 * len(lat)))] if lat else None,
        }
        r["map"] = self.save_map()
        return r

    def episodes(self):
        """Each episode in turn in one serving launch: the base carried to its start (and
        relocalised), its instruction sent, the mission's end awaited; where the base
        stopped against the episode's goal."""
        with open(self.args.episodes) as f:
            episodes = json.load(f)
        self.start_supervisor()
        self.run_for(90, lambda: self.state() == "waiting" and "instruction" in self.status().get("reason", ""))
        out = []
        for e in episodes:
            self.base.teleport(tuple(e["start"]))
            self.run_for(1.0)
            t = time.monotonic()
            self.instr_w.write(m.String(data=e["instruction"]))
            ended = lambda: any(s["t"] > t and s["state"] in ("reached", "failed") for s in self.statuses)
            self.run_for(200, ended)
            end = next((s for s in self.statuses if s["t"] > t and s["state"] in ("reached", "failed")), {})
            x, y, _ = self.base.true
            gx, gy = e["goal"]
            out.append({"id": e["id"], "state": end.get("state"), "reason": end.get("reason"),
                        "distance_m": math.hypot(x - gx, y - gy), "duration_s": time.monotonic() - t})
        self.stopping = True
        self.sup.send_signal(signal.SIGINT)
        self.run_for(15, lambda: self.sup.poll() is not None)
        return {"episodes": out, "supervisor_exit": self.sup.poll()}

    def kill(self):
        r = {}
        self.start_supervisor()
        r["driving"] = self.run_for(120, lambda: self.moving_cmd_after(0))
        self.run_for(1.0)
        # Paused for 3 s (SIGSTOP, as Ctrl-Z does), then continued: the robot holds, the
        # nodes wait, and the mission goes on.
        t = time.monotonic()
        os.kill(self.sup.pid, signal.SIGSTOP)
        self.run_for(3.0)
        r["nodes_while_paused"] = len(nodes_of(self.args.namespace))
        r["moving_while_paused"] = any(
            t + 1.0 < ts and (v != 0.0 or w != 0.0) for ts, v, w in self.cmds_seen
        )
        os.kill(self.sup.pid, signal.SIGCONT)
        r["zero_after_pause_s"] = self.first_zero_after(t)
        resumed = time.monotonic()
        r["resumed_after_pause"] = self.run_for(10, lambda: self.moving_cmd_after(resumed))
        r["alive_after_pause"] = self.sup.poll() is None
        self.run_for(1.0)
        t = time.monotonic()
        self.stopping = True
        os.kill(self.sup.pid, signal.SIGKILL)
        self.sup.wait()
        self.run_for(2.0)
        r["zero_after_kill_s"] = self.first_zero_after(t)
        r["last_cmd"] = list(self.cmds_seen[-1][1:]) if self.cmds_seen else None
        r["nodes_left"] = nodes_of(self.args.namespace)
        return r


    def camera(self):
        """The camera's frames (`--frames`: camera.json and the raw images the test wrote)
        to a launch of the live mapper and the bridge; what reached the mapper and the map
        it built."""
        folder = self.args.frames
        with open(os.path.join(folder, "camera.json")) as f:
            cam = json.load(f)
        dp = self.dp
        static_w = DataWriter(dp, Topic(dp, "rt/tf_static", m.TFMessage), qos=LATCHED)
        info_w = DataWriter(dp, Topic(dp, "rt/camera/color/camera_info", m.CameraInfo), qos=RELIABLE)
        image_w = DataWriter(dp, Topic(dp, "rt/camera/color/image_raw", m.Image), qos=RELIABLE)
        depth_w = DataWriter(dp, Topic(dp, "rt/camera/aligned_depth_to_color/image_raw", m.Image), qos=RELIABLE)
        optical = "camera_color_optical_frame"
        x, y, z = cam["mount_t"]
        qx, qy, qz, qw = cam["mount_q"]
        static_w.write(m.TFMessage(transforms=[
            m.TransformStamped(header=m.Header(stamp=stamp(), frame_id="base_link"), child_frame_id="camera_link",
                               transform=m.Transform(translation=m.Vector3(x=x, y=y, z=z))),
            m.TransformStamped(header=m.Header(stamp=stamp(), frame_id="camera_link"), child_frame_id=optical,
                               transform=m.Transform(rotation=m.Quaternion(x=qx, y=qy, z=qz, w=qw))),
        ]))
        w, h, k = cam["width"], cam["height"], cam["k"]
        p = [k[0], 0.0, k[2], 0.0, 0.0, k[4], k[5], 0.0, 0.0, 0.0, 1.0, 0.0]
        poses = [tuple(f) for f in cam["frames"]]
        map_odom = (1.5, -0.7, 0.6)

        def base_at(pose, t):
            odom = compose(inverse(map_odom), pose)
            self.odom_w.write(odometry(odom, t=t))
            self.tf_w.write(m.TFMessage(transforms=[transform("map", "odom", map_odom, t)]))

        def frame(i, t):
            header = m.Header(stamp=stamp(t), frame_id=optical)
            with open(os.path.join(folder, f"{i:05}.bgr"), "rb") as f:
                bgr = f.read()
            with open(os.path.join(folder, f"{i:05}.depth"), "rb") as f:
                depth = f.read()
            info_w.write(m.CameraInfo(header=header, height=h, width=w, distortion_model="plumb_bob",
                                      d=[0.0] * 5, k=k, r=[1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0], p=p))
            image_w.write(m.Image(header=header, height=h, width=w, encoding="bgr8", step=3 * w, data=bgr))
            depth_w.write(m.Image(header=header, height=h, width=w, encoding="16UC1", step=2 * w, data=depth))

        def tick(pose, then=lambda now, t: None):
            """One base period at `pose`; `then` runs after the odometry stamped `t` went."""
            now, t = time.monotonic(), time.time()
            base_at(pose, t)
            then(now, t)
            self.read(now)
            self.t_next += 1.0 / RATE_HZ
            time.sleep(max(0.0, self.t_next - time.monotonic()))

        def hold(pose, seconds, until=lambda: False):
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                tick(pose)
                if until():
                    return True
            return False

        r = {}
        self.start_supervisor()
        r["bridge_up"] = hold(poses[0], 90, lambda: "no camera frame yet" in self.last_status.get("reason", ""))
        # Time for the image topics' endpoints to match.
        hold(poses[0], 1.5)
        per_frame = int(RATE_HZ / cam["rate_hz"])
        pending, sent = [], []

        def frames_due(i):
            """Frame `i` (if any) stamped now and queued; the queued frames whose delay is up sent."""
            def then(now, t):
                if i is not None:
                    pending.append((now + cam["late_s"], t, i))
                while pending and pending[0][0] <= time.monotonic():
                    _, ts, n = pending.pop(0)
                    frame(n, ts)
                    sent.append(n)
            return then

        for i, pose in enumerate(poses):
            nxt = poses[min(i + 1, len(poses) - 1)]
            for j in range(per_frame):
                tick(lerp_pose(pose, nxt, j / per_frame), frames_due(i if j == 0 else None))
        for _, ts, n in pending:
            frame(n, ts)
            sent.append(n)
        r["frames_sent"] = len(sent)
        # Time for the mapper's last frames and its last map (it publishes every 0.5 s).
        hold(poses[-1], 5.0)
        r["status"] = self.last_status
        r["map"] = self.save_map()
        self.stopping = True
        self.sup.send_signal(signal.SIGINT)
        hold(poses[-1], 15, lambda: self.sup.poll() is not None)
        r["supervisor_exit"] = self.sup.poll()
        return r


def nodes_of(namespace):
    """Processes whose environment names the loop's namespace."""
    want = f"NAVONE_NAMESPACE={namespace}".encode()
    left = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{pid}/environ", "rb") as f:
                if want in f.read().split(b"\0"):
                    with open(f"/proc/{pid}/stat") as s:
                        if s.read().rsplit(")", 1)[1].split()[0] != "Z":
                            left.append(int(pid))
        except OSError:
            pass
    return left


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--mode", choices=["drive", "kill", "episodes", "camera"], required=True)
    p.add_argument("--frames", help="camera mode: the folder of camera.json and the raw frames")
    p.add_argument("--episodes", help="episodes mode: a JSON list of {id, start, goal, instruction} (ROS map frame)")
    p.add_argument("--drift", type=float, default=0.05, help="odometry's speed error (0.05: 5 %%)")
    p.add_argument("--start", type=float, nargs=3, required=True, metavar=("X", "Y", "YAW"),
                   help="the base's pose in the ROS map frame")
    p.add_argument("--instruction", default="", help="the instruction sent again on /navone/instruction while driving")
    p.add_argument("--next-instruction", default="", help="the instruction sent once the first mission reached its goal")
    p.add_argument("--goal-pose", type=float, nargs=2, default=[0.0, 0.0], metavar=("X", "Y"),
                   help="drive mode: the goal pose sent last (ROS map frame)")
    p.add_argument("--namespace", required=True, help="the loop's namespace (to find its nodes)")
    p.add_argument("--out", required=True, help="folder for the map and the supervisor's log")
    p.add_argument("supervisor", nargs=argparse.REMAINDER, help="-- and the supervisor's command")
    args = p.parse_args()
    if args.supervisor[:1] == ["--"]:
        args.supervisor = args.supervisor[1:]
    peer = Peer(args)
    peer.cmds_seen = []
    try:
        modes = {"drive": peer.drive, "kill": peer.kill, "episodes": peer.episodes, "camera": peer.camera}
        result = modes[args.mode]()
    finally:
        if getattr(peer, "sup", None) is not None and peer.sup.poll() is None:
            peer.sup.send_signal(signal.SIGINT)
            try:
                peer.sup.wait(10)
            except subprocess.TimeoutExpired:
                peer.sup.kill()
    print(json.dumps(result))


if __name__ == "__main__":
    sys.exit(main())
