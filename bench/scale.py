"""Scale: how one robot's loop time and traffic grow with the team (2 to 16) and the tree (10 to 1,000 leaves).

Each point is a team of bench robot processes (:mod:`bench.robot`) measured over a window in the middle
of a run, in both traffic modes (ours, ``changes``; the paper's, ``paper``). Per robot:

* loop time: CPU time of one ``Controller.step()`` (its own thread), mean over the window;
* traffic: bytes (and messages) sent per second, once per destination peer;
* the leaf census at the end: open leaves the tree allows, and how many are over the activation
  threshold; and, from the tree alone, the *thin* leaves: those whose inflow, split by the AND nodes
  above them, is too thin to cross the threshold while the rest of the tree is open (they wait until
  enough AND siblings are done), and the cycles the slowest crossing leaf needs.

At most 8 processes run at once: a team of 16 runs two robots per process, stepped one after the other.
The log-log slopes name the growth order. A PNG (matplotlib, Agg) shows the four curves.

    ./rosenv python -m bench.scale [--robots 2,4,8,16] [--leaves 10,30,100,300,1000] [--fixed-leaves 30]
        [--fixed-robots 4] [--wall-loop-hz 20] [--window 3]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from multi_robot_task_tree.defaults import RUN
from multi_robot_task_tree.tree import activation
from multi_robot_task_tree.tree.activation import ActivationParams
from multi_robot_task_tree.tree.loader import parse_task

from .cases import sized_case
from .common import RESULTS, Progress, growth_name, loglog_slope, mean, table, write_result
from .team import robot_figures, run_team

NAME = "scale"
MODES = ("changes", "paper")
REAL_TIME_FACTOR = 2.0  # simulated seconds per wall second


def thin_leaves(task: dict, params: ActivationParams | None = None) -> dict:
    """Leaves whose inflow is too thin to cross the threshold while the rest of the tree is still open.

    A leaf fed ``q`` per cycle reaches at most ``q / falloff``; with every node open, ``q`` is the product
    of ``1 / width`` over the AND nodes above it (THEN and OR pass their inflow whole). Such a leaf waits
    until enough of its AND siblings are done. Also: the cycles the thinnest crossing leaf needs.
    """
    params = params or ActivationParams()
    tree = parse_task(task)
    never, slowest = 0, 0.0
    root = activation.root_inflow(tree, params)  # what the controller feeds the root (scaled to the tree)
    for leaf in tree.leaves:
        q = root
        for node in leaf.ancestors():
            q = node.share(q, len(node.children))
        if q / params.falloff <= params.threshold:
            never += 1
        else:
            slowest = max(slowest, math.log(1 - params.threshold * params.falloff / q) / math.log(1 - params.falloff))
    return {"thin_leaves": never, "cycles_to_cross_slowest": math.ceil(slowest)}


def point(robots: int, leaves: int, mode: str, wall_loop_hz: float, window: float, warmup: float) -> dict:
    case = sized_case(n_leaves=leaves, n_robots=robots, seed=leaves)
    run = run_team(case, wall_loop_hz=wall_loop_hz, traffic=mode, mode="window", warmup=warmup, window=window,
                   real_time_factor=REAL_TIME_FACTOR, timeout=window + 30)
    figures = robot_figures(run, "window")
    census = list(run["robots"].values())
    return {"robots": robots, "leaves": run["leaves"], "nodes": run["nodes"], "mode": mode, "target_hz": wall_loop_hz,
            "processes": len(run["processes"]),
            "step_cpu_ms": mean(f["step_cpu_ms"] for f in figures.values()),
            "rate_hz": mean(f["rate_hz"] for f in figures.values()),
            "cpu_share": mean(f["cpu_share"] for f in figures.values()),
            "bytes_sent_per_s": mean(f["bytes_sent_per_s"] for f in figures.values()),
            "msgs_sent_per_s": mean(f["msgs_sent_per_s"] for f in figures.values()),
            "open_allowed_leaves": mean(c["open_allowed_leaves"] for c in census),
            "over_threshold": mean(c["over_threshold"] for c in census),
            "min_level": min((c["min_level"] for c in census if c["min_level"] is not None), default=None),
            "started_steps": len(run["executions"]), **thin_leaves(case["task"])}


def slopes(points: list[dict], axis: str) -> dict:
    """Log-log slopes over every point, and over the upper three (where fixed costs no longer dominate)."""
    out = {}
    for mode in MODES:
        series = sorted((p for p in points if p["mode"] == mode), key=lambda p: p[axis])
        xs = [p[axis] for p in series]
        for key in ("step_cpu_ms", "bytes_sent_per_s"):
            ys = [p[key] for p in series]
            k = loglog_slope(xs, ys)
            upper = loglog_slope(xs[-3:], ys[-3:]) if len(xs) > 3 else k
            out[f"{mode}:{key}"] = {"slope": k, "order": growth_name(k), "upper_slope": upper,
                                    "upper_order": growth_name(upper)}
    return out


def plot(by_robots: list[dict], by_leaves: list[dict], fixed: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, axes = plt.subplots(2, 2, figsize=(10, 7.5))
    for col, (points, axis, label) in enumerate(
            [(by_robots, "robots", f"robots (tree of {fixed['leaves']} leaves)"),
             (by_leaves, "leaves", f"leaves (team of {fixed['robots']})")]):
        for row, (key, ylabel) in enumerate([("step_cpu_ms", "loop time: CPU per step, ms"),
                                             ("bytes_sent_per_s", "traffic: bytes sent per s per robot")]):
            ax = axes[row][col]
            for mode, style in zip(MODES, ("o-", "s--"), strict=True):
                series = sorted((p for p in points if p["mode"] == mode), key=lambda p: p[axis])
                if series:
                    ax.loglog([p[axis] for p in series], [max(p[key], 1e-6) for p in series], style,
                              label="ours (changes)" if mode == "changes" else "paper (every node, every cycle)")
            ax.set_xlabel(label)
            ticks = sorted({p[axis] for p in points})
            ax.set_xticks(ticks)
            ax.xaxis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
            ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
            ax.set_ylabel(ylabel)
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=8)
    fig.suptitle("Per-robot cost growth, kinematic team on loopback")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench.scale", description=__doc__.split("\n\n")[0])
    parser.add_argument("--robots", default="2,4,8,16", help="team sizes (tree of --fixed-leaves)")
    parser.add_argument("--leaves", default="10,30,100,300,1000", help="tree sizes (team of --fixed-robots)")
    parser.add_argument("--fixed-leaves", type=int, default=30)
    parser.add_argument("--fixed-robots", type=int, default=4)
    parser.add_argument("--wall-loop-hz", type=float, default=RUN.loop_hz,
                        help="loop cycles per wall second (the robots' --loop-hz is this over the real-time factor, "
                             f"{REAL_TIME_FACTOR:g}; default {RUN.loop_hz:g}, the run default)")
    parser.add_argument("--window", type=float, default=3.0, help="measured wall seconds per point")
    parser.add_argument("--warmup", type=float, default=0.5, help="wall seconds before the window")
    parser.add_argument("--out-dir", type=Path, default=None)
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
    team_sizes = [int(x) for x in args.robots.split(",") if x]
    tree_sizes = [int(x) for x in args.leaves.split(",") if x]
    jobs = [("robots", n, args.fixed_leaves, m) for n in team_sizes for m in MODES] + \
           [("leaves", args.fixed_robots, n, m) for n in tree_sizes for m in MODES]
    progress = Progress(len(jobs), NAME, args.quiet)
    by_robots, by_leaves = [], []
    for axis, robots, leaves, mode in jobs:
        p = point(robots, leaves, mode, args.wall_loop_hz, args.window, args.warmup)
        (by_robots if axis == "robots" else by_leaves).append(p)
        progress.step(f"{robots} robots, {leaves} leaves, {mode}: {p['step_cpu_ms']:.2f} ms/step, "
                      f"{p['bytes_sent_per_s']:.0f} B/s")
    growth = {"robots": slopes(by_robots, "robots"), "leaves": slopes(by_leaves, "leaves")}
    out_dir = args.out_dir if args.out_dir is not None else RESULTS
    png = Path(out_dir) / "scale.png"
    plot(by_robots, by_leaves, {"leaves": args.fixed_leaves, "robots": args.fixed_robots}, png)
    headers = ["robots", "leaves", "nodes", "mode", "step ms", "rate Hz", "CPU/robot", "B/s sent", "msg/s sent",
               "allowed open leaves", "over threshold", "thin leaves", "cycles to cross"]
    rows = [[p["robots"], p["leaves"], p["nodes"], p["mode"], p["step_cpu_ms"], p["rate_hz"],
             f"{p['cpu_share'] * 100:.1f}%", p["bytes_sent_per_s"], p["msgs_sent_per_s"], p["open_allowed_leaves"],
             p["over_threshold"], p["thin_leaves"], p["cycles_to_cross_slowest"]] for p in by_robots + by_leaves]
    growth_headers = ["grows with", "mode", "figure", "log-log slope", "order", "slope, top 3 points", "order, top 3"]
    growth_rows = [[axis, key.split(":")[0], key.split(":")[1], g["slope"], g["order"], g["upper_slope"], g["upper_order"]]
                   for axis, series in growth.items() for key, g in series.items()]
    if not args.quiet:
        print(table(headers, rows))
        print()
        print(table(growth_headers, growth_rows))
    growth_md = table(growth_headers, growth_rows, markdown=True)
    path = write_result(NAME, {"robots": team_sizes, "leaves": tree_sizes, "fixed_leaves": args.fixed_leaves,
                               "fixed_robots": args.fixed_robots, "rate_hz": args.wall_loop_hz, "window_s": args.window,
                               "warmup_s": args.warmup, "speed": REAL_TIME_FACTOR},
                        {"by_robots": by_robots, "by_leaves": by_leaves, "growth": growth}, out_dir, argv=argv,
                        extra={"png": png.name, "table_md": table(headers, rows, markdown=True),
                               "growth_md": growth_md})
    if not args.quiet:
        print(f"wrote {path} and {png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
