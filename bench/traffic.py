"""Peer traffic: messages and bytes per second per robot, during a run and at idle, ours against the paper's.

Two modes of the same controller, same task, same rate (``ControllerParams.traffic``):

* ``changes`` (ours): claims, answers and ``done`` as they happen; a heartbeat every 0.25 s and a digest
  every second (no node state: nothing reads it);
* ``paper``: the published scheme on top of that: every node's state to every peer every cycle.

Each run goes to completion (phase ``run``), then the team loops on with nothing to do (``idle``). The
transport counts every message and byte it hands to ZeroMQ, once per destination. The allocations of the
two modes are compared as sets of (robot, behaviour). Aim: at least 10 times fewer bytes, same allocations.

The published implementation: about 320 pickled messages/s, about 69 kB/s each way
across its ZeroMQ bridge, at a 20 Hz loop, tea-time tree, two robots.

    ./rosenv python -m bench.traffic [--wall-loop-hz 20] [--real-time-factor 2] [--scenarios 1,2,3] [--idle 3]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import yaml

from multi_robot_task_tree.defaults import RUN

from .cases import REPO, tea_time_case
from .common import Progress, mean, table, write_result
from .team import robot_figures, run_team

NAME = "traffic"
MODES = ("changes", "paper")
PUBLISHED = {"messages_per_s_each_way": 320, "bytes_per_s_each_way": 69_000, "loop_hz": 20}


def scenario_case(number: int) -> dict:
    case = tea_time_case(2)
    scenario = yaml.safe_load((REPO / "config" / "scenarios" / f"tea_time_{number}.yaml").read_text())
    return {**case, "name": f"tea_time on tea_time_{number}", "robots": scenario["robots"],
            "objects": scenario["objects"]}


def allocation(run: dict) -> list[str]:
    return sorted(f"{e['robot']}:{e['behavior']}" for e in run["executions"])


def phase_means(run: dict, phase: str) -> dict:
    figures = robot_figures(run, phase)
    return {key: mean(f[key] for f in figures.values())
            for key in ("msgs_sent_per_s", "bytes_sent_per_s", "msgs_received_per_s", "bytes_received_per_s",
                        "cpu_share")} | {"by_type": _types(figures)}


def _types(figures: dict) -> dict:
    out: dict[str, float] = {}
    for f in figures.values():
        for kind, n in f["sent_by_type"].items():
            out[kind] = out.get(kind, 0.0) + n / f["wall_s"] / len(figures)
    return dict(sorted(out.items()))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench.traffic", description=__doc__.split("\n\n")[0])
    # The published figures were measured at the published loop rate: the comparison runs at it.
    parser.add_argument("--wall-loop-hz", type=float, default=float(PUBLISHED["loop_hz"]),
                        help="loop cycles per wall second, both modes (the robots' --loop-hz is this over the "
                             f"real-time factor; default {PUBLISHED['loop_hz']:g}, the published rate)")
    parser.add_argument("--real-time-factor", type=float, default=2.0,
                        help="simulated seconds per wall second (default 2)")
    parser.add_argument("--scenarios", default="1,2,3", help="tea_time_N scenarios to run")
    parser.add_argument("--idle", type=float, default=3.0, help="idle seconds measured after the run")
    parser.add_argument("--out-dir", type=Path, default=None)
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
    scenarios = [int(s) for s in args.scenarios.split(",") if s]
    progress = Progress(len(scenarios) * len(MODES), NAME, args.quiet)
    results = []
    for number in scenarios:
        case = scenario_case(number)
        by_mode = {}
        for mode in MODES:
            run = run_team(case, wall_loop_hz=args.wall_loop_hz, traffic=mode, real_time_factor=args.real_time_factor,
                           mode="complete", idle=args.idle, timeout=RUN.timeout_s)
            by_mode[mode] = {"run": phase_means(run, "run"), "idle": phase_means(run, "idle"),
                             "makespan": run["makespan"], "completed": run["completed"],
                             "violations": run["violations"], "allocation": allocation(run)}
            progress.step(f"{case['name']} {mode}: {by_mode[mode]['run']['bytes_sent_per_s']:.0f} B/s per robot")
        ours, paper = by_mode["changes"], by_mode["paper"]
        results.append({
            "case": case["name"], "modes": by_mode,
            "bytes_ratio_run": paper["run"]["bytes_sent_per_s"] / ours["run"]["bytes_sent_per_s"],
            "bytes_ratio_idle": paper["idle"]["bytes_sent_per_s"] / ours["idle"]["bytes_sent_per_s"],
            "messages_ratio_run": paper["run"]["msgs_sent_per_s"] / ours["run"]["msgs_sent_per_s"],
            "same_allocation": ours["allocation"] == paper["allocation"],
            "allocation_difference": sorted(set(ours["allocation"]) ^ set(paper["allocation"])),
        })
    headers = ["case", "mode", "run msg/s", "run B/s", "idle msg/s", "idle B/s", "CPU/robot", "makespan s",
               "paper/ours bytes (run)", "same allocation"]
    rows = []
    for r in results:
        for mode in MODES:
            m = r["modes"][mode]
            rows.append([r["case"], mode, m["run"]["msgs_sent_per_s"], m["run"]["bytes_sent_per_s"],
                         m["idle"]["msgs_sent_per_s"], m["idle"]["bytes_sent_per_s"],
                         f"{m['run']['cpu_share'] * 100:.1f}%", m["makespan"],
                         f"{r['bytes_ratio_run']:.1f}x" if mode == "paper" else "-",
                         ("yes" if r["same_allocation"] else "NO") if mode == "paper" else "-"])
    rows.append(["tea_time (published)", "ROS+bridge", PUBLISHED["messages_per_s_each_way"],
                 PUBLISHED["bytes_per_s_each_way"], "-", "-", "24%", "45.5", "-", "-"])
    aim = {"aim": ">= 10x fewer bytes than the paper's scheme, same allocations",
           "met": all(r["bytes_ratio_run"] >= 10 and r["same_allocation"] for r in results),
           "measured": ", ".join(f"{r['bytes_ratio_run']:.1f}x run / {r['bytes_ratio_idle']:.1f}x idle"
                                 for r in results)}
    if not args.quiet:
        print(table(headers, rows))
        print(f"aim: {aim['aim']}: {'met' if aim['met'] else 'NOT met'} ({aim['measured']})")
        for r in results:
            if not r["same_allocation"]:
                print(f"{r['case']}: allocations differ: {', '.join(r['allocation_difference'])}")
    path = write_result(NAME, {"rate_hz": args.wall_loop_hz, "speed": args.real_time_factor, "scenarios": scenarios,
                               "idle_s": args.idle}, results, args.out_dir, argv=argv,
                        extra={"aims": [aim], "published": PUBLISHED, "table_md": table(headers, rows, markdown=True)})
    if not args.quiet:
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
