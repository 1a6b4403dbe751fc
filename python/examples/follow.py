"""Watches a running NavOne loop and gives it an instruction.

    python examples/follow.py --namespace sim --instruction "walk to the sofa in the lounge"

Prints the robot's pose and the map, waits for the loop's first plan (the loop is running
its mission), sends the instruction, prints the plan made for it and waits until the robot
reaches its goal. `--json` prints one JSON summary instead.
"""

import argparse
import json
import sys

import numpy as np

import navone


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--namespace", default="default", help="the loop's namespace")
    ap.add_argument("--instruction", help="what to tell the robot (default: follow the current plan)")
    ap.add_argument("--timeout", type=float, default=120.0, help="seconds to wait for the goal")
    ap.add_argument("--json", action="store_true", help="print one JSON summary")
    a = ap.parse_args()

    loop = navone.Loop(a.namespace)
    pose, world = loop.pose(timeout=30), loop.map(timeout=30)
    if pose is None or world is None:
        print(f"no pose or map in namespace {a.namespace!r} within 30 s: is the loop running?", file=sys.stderr)
        return 1
    free = float(np.mean(world.occupancy == 255))
    # Wait until the loop runs its mission (its first plan), so that the plan and the goal
    # reported below are the ones made for this instruction.
    if loop.plan(timeout=30) is None:
        print("the loop made no plan within 30 s", file=sys.stderr)
        return 1
    sent = loop.send_instruction(a.instruction) if a.instruction else None
    plan = loop.plan(timeout=30, instruction_id=sent)
    if plan is None:
        print("no plan within 30 s", file=sys.stderr)
        return 1
    if not a.json:
        x, _, z = pose.position
        h, w = world.occupancy.shape
        print(f"robot at ({x:.2f}, {z:.2f}), yaw {np.degrees(pose.yaw):.0f}°; map {w}×{h} at {world.meters_per_pixel} m, {100 * free:.0f} % free")
        print(f"plan {plan.id} ({plan.kind}, {len(plan.waypoints)} waypoints, {plan.plan_ms:.1f} ms) to ({plan.goal[0]:.2f}, {plan.goal[2]:.2f})")
    result = loop.wait_result(a.timeout, instruction_id=plan.instruction_id)
    end = loop.pose()
    summary = {
        "result": result,
        "pose": list(end.position),
        "map": {"width": world.occupancy.shape[1], "height": world.occupancy.shape[0], "free": free, "seq": world.seq},
        "plan": {"id": plan.id, "instruction_id": plan.instruction_id, "waypoints": len(plan.waypoints), "goal": list(plan.goal)},
        "sent_instruction": sent,
        "rejected": loop.rejected,
    }
    print(json.dumps(summary) if a.json else f"{result} at ({end.position[0]:.2f}, {end.position[2]:.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
