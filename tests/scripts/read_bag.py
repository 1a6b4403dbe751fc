"""Reads a NavOne recording as ROS 2 tools read it and prints what it holds as JSON.

rosbags parses the folder's metadata.yaml and its zstd-compressed MCAP file like rosbag2,
decodes the standard messages with the ROS 2 Humble definitions it ships (not the schemas
in the file) and the navone_msgs types with the definitions the file carries. The Rust
test (tests/tests/python.rs) checks the summary against the mission's own report.

usage: read_bag.py BAG_FOLDER
"""

import json
import math
import sys
from collections import Counter
from pathlib import Path

from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore


def yaw(q):
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


def cell(grid, x, y):
    """The occupancy of the grid cell under ROS point (x, y), as a ROS consumer finds it."""
    o = grid.info.origin
    t = -yaw(o.orientation)
    dx, dy = x - o.position.x, y - o.position.y
    gx, gy = dx * math.cos(t) - dy * math.sin(t), dx * math.sin(t) + dy * math.cos(t)
    col, row = int(gx // grid.info.resolution), int(gy // grid.info.resolution)
    if not (0 <= col < grid.info.width and 0 <= row < grid.info.height):
        return None
    return int(grid.data[row * grid.info.width + col])


def main(folder):
    store = get_typestore(Stores.ROS2_HUMBLE)
    out = {"counts": Counter(), "metadata_counts": {}, "poses": [], "heartbeat_nodes": set()}
    grid = None
    with Reader(Path(folder)) as bag:
        own = {}
        for c in bag.connections:
            out["metadata_counts"][c.topic] = c.msgcount
            if c.msgtype.startswith("navone_msgs/"):
                own.update(get_types_from_msg(c.msgdef.data, c.msgtype))
        store.register(own)
        for conn, _, raw in bag.messages():
            out["counts"][conn.topic] += 1
            m = store.deserialize_cdr(raw, conn.msgtype)
            if conn.topic == "/pose":
                p = m.pose.position
                out["poses"].append([p.x, p.y, p.z, yaw(m.pose.orientation)])
            elif conn.topic == "/map":
                grid = m
            elif conn.topic == "/plan":
                out["plan"] = [[q.pose.position.x, q.pose.position.y] for q in m.poses]
            elif conn.topic == "/instruction":
                out["instruction"] = m.text
            elif conn.topic == "/heartbeat":
                out["heartbeat_nodes"].add(m.node)
            elif conn.topic == "/map/rgb":
                out["map_rgb"] = [m.width, m.height, m.encoding, len(m.data)]
    if grid is not None:
        data = [int(v) for v in grid.data]
        out["map"] = {
            "width": grid.info.width,
            "height": grid.info.height,
            "resolution": grid.info.resolution,
            "frame_id": grid.header.frame_id,
            "free": data.count(0),
            "occupied": data.count(100),
            "unknown": data.count(-1),
            "under_poses": [cell(grid, p[0], p[1]) for p in out["poses"]],
        }
    out["heartbeat_nodes"] = sorted(out["heartbeat_nodes"])
    print(json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1])
