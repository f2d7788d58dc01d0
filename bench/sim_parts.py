"""The sim's parts, one at a time: physics rate, one pick-and-place per object, IK, a head-camera frame.

    ./rosenv python -m bench.sim_parts [--scenario config/scenarios/tea_time_1.yaml] [--frames 5]

Prints one line per figure (medians over repeats), with the machine's load average; no ROS. The whole
demo's wall time is bench/simulator.py.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time

import pybullet as p

from multi_robot_task_tree.resources import package_file
from multi_robot_task_tree.scenario import load_scenario
from multi_robot_task_tree.sim.geometry import top_down_quat
from multi_robot_task_tree.sim.pick_and_place import PickAndPlaceMotion
from multi_robot_task_tree.sim.reach import reach_table
from multi_robot_task_tree.sim.world import World

DEFAULT_SCENARIO = package_file("config", "scenarios", "tea_time_1.yaml")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="bench.sim_parts", description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default=str(DEFAULT_SCENARIO))
    parser.add_argument("--frames", type=int, default=5, help="head-camera frames to render")
    args = parser.parse_args(argv)
    scenario = load_scenario(args.scenario)
    print(f"load average {os.getloadavg()[0]:.1f} (2 cores shared: wall times below grow with it)")
    reach = reach_table(scenario)

    t = time.perf_counter()
    world = World(scenario)
    print(f"world build (load, settle 0.3 s): {1000 * (time.perf_counter() - t):.0f} ms")

    steps = 2400
    t = time.perf_counter()
    world.step(steps)
    wall = time.perf_counter() - t
    print(f"physics, nothing moving: {steps / wall:.0f} steps/s = {steps * world.time_step / wall:.1f} sim s per wall s "
          f"(time step {1000 * world.time_step:.2f} ms)")

    ratios, walls, sims = [], [], []
    for name, spec in scenario.objects.items():
        robots = [r.name for r in scenario.robots if reach.get((r.name, name, "position")) and reach.get(
            (r.name, name, "place"))]
        if not robots:
            continue
        robot = min(robots, key=lambda r: math.dist(world.gripper_pose(r)[0], world.object_pose(name)[0]))
        t = time.perf_counter()
        result = PickAndPlaceMotion(world, robot, name, spec.place).run()
        wall = time.perf_counter() - t
        walls.append(wall)
        sims.append(result.duration)
        ratios.append(result.duration / wall)
        print(f"  {robot:7s} {name:12s} {'ok' if result.success else result.reason:4s} "
              f"{result.duration:5.2f} sim s in {wall:5.3f} wall s")
    if walls:
        print(f"pick-and-place (median of {len(walls)}): {statistics.median(sims):.2f} sim s, "
              f"{statistics.median(walls):.3f} wall s, {statistics.median(ratios):.1f}x real time incl. IK planning")

    arm = world.arm(world.robot_names[0])
    target = arm.tool_pose()[0]
    solves = 200
    t = time.perf_counter()
    for k in range(solves):
        arm.ik.solve((target[0], target[1] + 0.0001 * k, target[2]), top_down_quat(math.pi / 2),
                     seed=arm.joint_positions())
    print(f"IK solve (seeded, to 1.5 mm): {1000 * (time.perf_counter() - t) / solves:.2f} ms")

    if "pr2" in world.robot_names:
        times = []
        for _ in range(args.frames):
            t = time.perf_counter()
            world.render_head_camera(renderer=p.ER_TINY_RENDERER)
            times.append(time.perf_counter() - t)
        print(f"head camera 640x480 ER_TINY_RENDERER (median of {len(times)}): "
              f"{1000 * statistics.median(times):.0f} ms per frame (rgb + depth + segmentation)")
        times = []
        for _ in range(args.frames):
            t = time.perf_counter()
            world.render_head_camera(renderer=p.ER_TINY_RENDERER, segmentation=False)
            times.append(time.perf_counter() - t)
        print(f"  ... without the segmentation mask: {1000 * statistics.median(times):.0f} ms per frame")
    world.close()


if __name__ == "__main__":
    main()
