"""Simulator: wall time and real-time factor of the tea-time demo in pybullet, headless, with and
without vision. (The sim's parts one at a time, without ROS: bench/sim_parts.py.)

Each run is the real ``run_experiment --sim pybullet`` path (roslaunch on a master of its own, the sim
node, two robot nodes, the run monitor), with the sim stepping as fast as it can (real-time factor 0) or at
a given real-time factor. Wall time counts from the start of roslaunch to its end, set-up and shut-down
included; "makespan / wall" (simulated seconds of work per wall second of the whole demo) is a lower
bound of the real-time factor the sim reached.

    ./rosenv python -m bench.simulator [--runs 2] [--real-time-factors 0,5]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

from multi_robot_task_tree.experiment import run_pybullet

from .common import table, write_result

ROOT = Path(__file__).resolve().parents[1]


def one_run(vision: bool, real_time_factor: float, scenario: str) -> dict:
    started = time.monotonic()
    run = run_pybullet(str(ROOT / "config/tasks/tea_time.yaml"), str(ROOT / f"config/scenarios/{scenario}.yaml"),
                       real_time_factor=real_time_factor, loop_hz=50.0, timeout=300.0, vision=vision)
    wall = time.monotonic() - started
    return {"vision": vision, "speed": real_time_factor, "scenario": scenario, "wall_s": round(wall, 2),
            "makespan_s": run["makespan"], "completed": run["completed"], "violations": len(run["violations"])}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench.simulator", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=2, help="runs per configuration (default 2)")
    parser.add_argument("--real-time-factors", default="0,5",
                        help="sim real-time factors, comma-separated, 0 = as fast as it goes (default 0,5)")
    parser.add_argument("--scenario", default="tea_time_1")
    parser.add_argument("--out-dir", default=None)
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    args = parser.parse_args(argv)
    factors = [float(s) for s in args.real_time_factors.split(",") if s]
    rows, raw = [], []
    configs = [(vision, factor) for factor in factors for vision in (False, True)]
    for k, (vision, factor) in enumerate(configs, 1):
        runs = []
        for i in range(args.runs):
            runs.append(one_run(vision, factor, args.scenario))
            if not args.quiet:
                print(f"[{k}/{len(configs)} run {i + 1}/{args.runs}] vision={vision} real-time factor={factor:g}: "
                      f"{runs[-1]['wall_s']} s wall, makespan {runs[-1]['makespan_s']} s", flush=True)
        raw += runs
        wall = statistics.median(r["wall_s"] for r in runs)
        makespan = statistics.median(r["makespan_s"] for r in runs)
        rows.append({"vision": vision, "speed": "max" if factor <= 0 else f"{factor:g}x",
                     "wall_s": wall, "makespan_s": makespan, "makespan_per_wall": round(makespan / wall, 2),
                     "completed": f"{sum(r['completed'] for r in runs)}/{len(runs)}",
                     "violations": sum(r["violations"] for r in runs)})
    md = table(["vision", "sim rate", "demo wall s (median)", "makespan s (sim)", "makespan / wall", "completed",
                "violations"],
               [[("on" if r["vision"] else "off"), r["speed"], f"{r['wall_s']:.1f}", f"{r['makespan_s']:.1f}",
                 f"{r['makespan_per_wall']:.2f}", r["completed"], str(r["violations"])] for r in rows], markdown=True)
    if not args.quiet:
        print(md)
    write_result("simulator", vars(args), {"rows": rows, "runs": raw}, args.out_dir and Path(args.out_dir),
                 extra={"table_md": md, "aims": {"demo_wall_s": 60}}, argv=argv)
    return 0 if all(r["completed"] for r in raw) else 1


if __name__ == "__main__":
    sys.exit(main())
