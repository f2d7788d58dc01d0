"""Update-loop cost: CPU share, cycles, whether the loop keeps its rate, and memory per robot, by loop rate,
tree size and team size.

Loop rates here are cycles per wall second (``--wall-loop-hz``; the robots run that over the real-time
factor per simulated second). Each configuration runs a team of bench robot processes (:mod:`bench.robot`: the product's robot over
real ZeroMQ on loopback) for a measured window in the middle of a run, and reports per robot:

* ``cycles/s``: cycles run per wall second. The loop cycles at its rate only while it has something to
  decide (a leaf rising towards the threshold); a busy robot whose behaviour's end is known, or a free
  one with nothing it may take, sleeps until the next message or deadline, so this is well under the
  rate;
* ``ticks/s`` and ``late``: the cycles the loop's period called for, and the share of them that started
  more than one period late (the loop could not keep its rate);
* ``cpu``: the robot process's CPU time (every thread, the handling of messages between cycles
  included) over the window's wall time, as a share of one core;
* ``cycle``: the CPU time of one cycle (its own thread, so it does not grow when the machine is
  loaded), mean and 95th percentile, and the rate that p95 allows (``capacity``);
* ``rss``: the process's resident memory at the end.

Aims: 200 Hz on the tea-time tree at under 5% of a core per robot, with no more than 1% of its ticks late;
1,000 nodes with 8 robots at 20 Hz (capacity at least 20 Hz, no more than 1% late) in at most half the
2 cores. How soon the loop decides is ``bench.decision_latency``'s figure.

    ./rosenv python -m bench.loop_cost [--wall-loop-hz 20,100,200] [--trees tea_time,100,1000] [--teams 2,4,8]
        [--window 3] [--profile]
"""

from __future__ import annotations

import argparse
import pstats
import sys
import tempfile
from pathlib import Path

from .cases import case_for
from .common import Progress, mean, table, write_result
from .team import robot_figures, run_team

NAME = "loop_cost"
REAL_TIME_FACTOR = 2.0  # simulated seconds per wall second: leaves end and new claims are made inside the window


def measure(tree: str, robots: int, wall_loop_hz: float, window: float, warmup: float) -> dict:
    case = case_for(tree, robots)
    run = run_team(case, wall_loop_hz=wall_loop_hz, mode="window", warmup=warmup, window=window,
                   real_time_factor=REAL_TIME_FACTOR, timeout=warmup + window + 30)
    per_robot = robot_figures(run, "window")
    rates = [f["rate_hz"] for f in per_robot.values()]
    cpus = [f["cpu_share"] for f in per_robot.values()]
    p95 = max(f["step_cpu_p95_ms"] or 0.0 for f in per_robot.values())
    return {
        "tree": tree, "nodes": run["nodes"], "leaves": run["leaves"], "robots": robots, "target_hz": wall_loop_hz,
        "rate_hz_mean": mean(rates), "rate_hz_min": min(rates),
        "ticks_per_s_mean": mean(f["ticks_per_s"] for f in per_robot.values()),
        "late_tick_share_max": max(f["late_tick_share"] for f in per_robot.values()),
        "capacity_hz": 1e3 / p95 if p95 > 0 else None,
        "cpu_share_mean": mean(cpus), "cpu_share_max": max(cpus),
        "team_cpu_cores": sum(cpus),
        "step_cpu_ms_mean": mean(f["step_cpu_ms"] for f in per_robot.values()),
        "step_cpu_ms_p95": max(f["step_cpu_p95_ms"] for f in per_robot.values()),
        "rss_mb_mean": mean(f["rss_mb"] for f in per_robot.values()),
        # The longest wait between two cycle starts (a sleeping robot waits up to its next deadline).
        "max_gap_ms": max(f["max_gap_ms"] or 0.0 for f in per_robot.values()),
        "violations": run["violations"],
        "per_robot": per_robot,
    }


def profile(tree: str, robots: int, wall_loop_hz: float, window: float, top: int = 25) -> dict:
    """cProfile one robot process of a run; the functions with the most own time, and cumulative."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp, "robot.prof")
        run_team(case_for(tree, robots), wall_loop_hz=wall_loop_hz, mode="window", warmup=0.25, window=window,
                 real_time_factor=REAL_TIME_FACTOR, timeout=window + 30, profile=path)
        stats = pstats.Stats(str(path))
    total = stats.total_tt
    rows = []
    for (file, line, func), (_cc, ncalls, tottime, cumtime, _callers) in stats.stats.items():
        rows.append({"function": f"{Path(file).name}:{line}({func})", "calls": ncalls, "own_s": tottime,
                     "cum_s": cumtime, "own_share": tottime / total if total else 0.0})
    by_own = sorted(rows, key=lambda r: -r["own_s"])[:top]
    by_cum = sorted(rows, key=lambda r: -r["cum_s"])[:top]
    return {"tree": tree, "robots": robots, "target_hz": wall_loop_hz, "total_s": total, "by_own_time": by_own,
            "by_cumulative": by_cum}


def parse_list(text: str, kind=float) -> list:
    return [kind(x) if x != "tea_time" else x for x in text.split(",") if x]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench.loop_cost", description=__doc__.split("\n\n")[0])
    parser.add_argument("--wall-loop-hz", default="20,100,200",
                        help="target loop rates, cycles per wall second, comma-separated (the robots' --loop-hz is "
                             f"this over the real-time factor, {REAL_TIME_FACTOR:g}; default 20,100,200)")
    parser.add_argument("--trees", default="tea_time,100,1000", help="tea_time or node counts")
    parser.add_argument("--teams", default="2,4,8", help="team sizes (robot processes; at most 8)")
    parser.add_argument("--window", type=float, default=3.0, help="measured wall seconds per configuration")
    parser.add_argument("--warmup", type=float, default=0.5, help="wall seconds before the window")
    parser.add_argument("--profile", action="store_true",
                        help="also cProfile one robot on the largest tree with the largest team at 20 Hz")
    parser.add_argument("--out-dir", type=Path, default=None, help="results directory (default bench/results)")
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
    rates = parse_list(args.wall_loop_hz)
    trees = parse_list(args.trees, str)
    teams = parse_list(args.teams, int)
    configs = [(t, n, r) for t in trees for n in teams for r in rates]
    progress = Progress(len(configs) + (1 if args.profile else 0), NAME, args.quiet)
    results = []
    for tree, robots, rate in configs:
        row = measure(tree, robots, rate, args.window, args.warmup)
        results.append(row)
        progress.step(f"{tree} x{robots} @ {rate:g} Hz: {row['cpu_share_mean'] * 100:.1f}% of a core per robot, "
                      f"{row['late_tick_share_max'] * 100:.1f}% of ticks late")
    prof = None
    if args.profile:
        biggest = max(trees, key=lambda t: 13 if t == "tea_time" else int(t))
        prof = profile(biggest, max(teams), min(rates), args.window)
        progress.step(f"profile of {biggest} x{max(teams)}")
    headers = ["tree", "nodes", "robots", "rate Hz", "cycles/s", "ticks/s", "late", "CPU/robot", "max CPU",
               "team cores", "cycle ms", "cycle p95 ms", "capacity Hz", "RSS MB"]
    rows = [[r["tree"], r["nodes"], r["robots"], r["target_hz"], r["rate_hz_mean"], r["ticks_per_s_mean"],
             f"{r['late_tick_share_max'] * 100:.1f}%", f"{r['cpu_share_mean'] * 100:.1f}%",
             f"{r['cpu_share_max'] * 100:.1f}%", r["team_cpu_cores"], r["step_cpu_ms_mean"], r["step_cpu_ms_p95"],
             r["capacity_hz"], r["rss_mb_mean"]] for r in results]
    aims = aims_of(results)
    if not args.quiet:
        print(table(headers, rows))
        for aim in aims:
            print(f"aim: {aim['aim']}: {'met' if aim['met'] else 'NOT met'} ({aim['measured']})")
        if prof:
            print("\nhot spots (own time) of one robot process,", prof["tree"], f"x{prof['robots']}:")
            print(table(["function", "calls", "own s", "share"],
                        [[p["function"], p["calls"], p["own_s"], f"{p['own_share'] * 100:.1f}%"]
                         for p in prof["by_own_time"][:12]]))
    path = write_result(NAME, {"rates": rates, "trees": trees, "teams": teams, "window_s": args.window,
                               "warmup_s": args.warmup, "speed": REAL_TIME_FACTOR},
                        results, args.out_dir, argv=argv, extra={"aims": aims, "profile": prof,
                                                      "table_md": table(headers, rows, markdown=True)})
    if not args.quiet:
        print(f"wrote {path}")
    return 0


def aims_of(results: list[dict]) -> list[dict]:
    aims = []
    tea = [r for r in results if r["tree"] == "tea_time" and r["target_hz"] == 200]
    if tea:
        worst = max(r["cpu_share_max"] for r in tea)
        late = max(r["late_tick_share_max"] for r in tea)
        aims.append({"aim": "200 Hz on tea_time at < 5% of a core per robot, <= 1% of ticks late",
                     "met": worst < 0.05 and late <= 0.01,
                     "measured": f"highest CPU {worst * 100:.1f}% of a core, {late * 100:.1f}% of ticks late"})
    big = [r for r in results if r["nodes"] >= 1000 and r["robots"] >= 8 and r["target_hz"] >= 20]
    if big:
        best = min(big, key=lambda r: r["team_cpu_cores"])
        aims.append({"aim": "1,000 nodes, 8 robots at 20 Hz in at most half the 2 cores",
                     "met": any((r["capacity_hz"] or 0) >= 20 and r["late_tick_share_max"] <= 0.01
                                and r["team_cpu_cores"] <= 1.0 for r in big),
                     "measured": f"capacity {best['capacity_hz'] or 0:.0f} Hz (p95 cycle), "
                                 f"{best['late_tick_share_max'] * 100:.1f}% of ticks late, "
                                 f"team {best['team_cpu_cores']:.2f} cores"})
    return aims


if __name__ == "__main__":
    sys.exit(main())
