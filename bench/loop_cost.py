"""Update-loop cost: achieved loop rate, CPU share and memory per robot, by rate, tree size and team size.

Each configuration runs a team of bench robot processes (:mod:`bench.robot`: the product's controller
over real ZeroMQ on loopback) for a measured window in the middle of a run, and reports per robot:

* ``rate``: cycles per wall second in the window (target: the configured rate);
* ``cpu``: the robot process's CPU time (every thread, the handling of messages between cycles
  included) over the window's wall time, as a share of one core;
* ``step``: the CPU time of one ``Controller.step()`` (its own thread, so it does not grow when the
  machine is loaded), mean and 95th percentile;
* ``rss``: the process's resident memory at the end.

Aims: 200 Hz on the tea-time tree at under 5% of a core per robot; 1,000 nodes with 8 robots at
20 Hz or more on this 2-core machine.

    ./rosenv python -m bench.loop_cost [--rates 20,100,200] [--trees tea_time,100,1000] [--teams 2,4,8]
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
SPEED = 2.0  # simulated seconds per wall second: leaves end and new claims are made inside the window


def measure(tree: str, robots: int, rate: float, window: float, warmup: float) -> dict:
    case = case_for(tree, robots)
    run = run_team(case, rate=rate, mode="window", warmup=warmup, window=window, speed=SPEED,
                   timeout=warmup + window + 30)
    per_robot = robot_figures(run, "window")
    rates = [f["rate_hz"] for f in per_robot.values()]
    cpus = [f["cpu_share"] for f in per_robot.values()]
    return {
        "tree": tree, "nodes": run["nodes"], "leaves": run["leaves"], "robots": robots, "target_hz": rate,
        "rate_hz_mean": mean(rates), "rate_hz_min": min(rates),
        "cpu_share_mean": mean(cpus), "cpu_share_max": max(cpus),
        "team_cpu_cores": sum(cpus),
        "step_cpu_ms_mean": mean(f["step_cpu_ms"] for f in per_robot.values()),
        "step_cpu_ms_p95": max(f["step_cpu_p95_ms"] for f in per_robot.values()),
        "rss_mb_mean": mean(f["rss_mb"] for f in per_robot.values()),
        # The longest wait between two cycle starts: a stall (the machine busy elsewhere) makes the loop drop
        # the cycles it missed rather than catch up in a burst, so it shows as a lower rate.
        "max_gap_ms": max(f["max_gap_ms"] or 0.0 for f in per_robot.values()),
        "violations": run["violations"],
        "per_robot": per_robot,
    }


def profile(tree: str, robots: int, rate: float, window: float, top: int = 25) -> dict:
    """cProfile one robot process of a run; the functions with the most own time, and cumulative."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp, "robot.prof")
        run_team(case_for(tree, robots), rate=rate, mode="window", warmup=0.25, window=window, speed=SPEED,
                 timeout=window + 30, profile=path)
        stats = pstats.Stats(str(path))
    total = stats.total_tt
    rows = []
    for (file, line, func), (_cc, ncalls, tottime, cumtime, _callers) in stats.stats.items():
        rows.append({"function": f"{Path(file).name}:{line}({func})", "calls": ncalls, "own_s": tottime,
                     "cum_s": cumtime, "own_share": tottime / total if total else 0.0})
    by_own = sorted(rows, key=lambda r: -r["own_s"])[:top]
    by_cum = sorted(rows, key=lambda r: -r["cum_s"])[:top]
    return {"tree": tree, "robots": robots, "target_hz": rate, "total_s": total, "by_own_time": by_own,
            "by_cumulative": by_cum}


def parse_list(text: str, kind=float) -> list:
    return [kind(x) if x != "tea_time" else x for x in text.split(",") if x]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench.loop_cost", description=__doc__.split("\n\n")[0])
    parser.add_argument("--rates", default="20,100,200", help="target loop rates, Hz")
    parser.add_argument("--trees", default="tea_time,100,1000", help="tea_time or node counts")
    parser.add_argument("--teams", default="2,4,8", help="team sizes (robot processes; at most 8)")
    parser.add_argument("--window", type=float, default=3.0, help="measured wall seconds per configuration")
    parser.add_argument("--warmup", type=float, default=0.5, help="wall seconds before the window")
    parser.add_argument("--profile", action="store_true",
                        help="also cProfile one robot on the largest tree with the largest team at 20 Hz")
    parser.add_argument("--out-dir", type=Path, default=None, help="results directory (default bench/results)")
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
    rates = parse_list(args.rates)
    trees = parse_list(args.trees, str)
    teams = parse_list(args.teams, int)
    configs = [(t, n, r) for t in trees for n in teams for r in rates]
    progress = Progress(len(configs) + (1 if args.profile else 0), NAME, args.quiet)
    results = []
    for tree, robots, rate in configs:
        row = measure(tree, robots, rate, args.window, args.warmup)
        results.append(row)
        progress.step(f"{tree} x{robots} @ {rate:g} Hz: {row['rate_hz_mean']:.1f} Hz, "
                      f"{row['cpu_share_mean'] * 100:.1f}% of a core per robot")
    prof = None
    if args.profile:
        biggest = max(trees, key=lambda t: 13 if t == "tea_time" else int(t))
        prof = profile(biggest, max(teams), min(rates), args.window)
        progress.step(f"profile of {biggest} x{max(teams)}")
    headers = ["tree", "nodes", "robots", "target Hz", "rate Hz", "min Hz", "CPU/robot", "max CPU", "team cores",
               "step ms", "step p95 ms", "longest gap ms", "RSS MB"]
    rows = [[r["tree"], r["nodes"], r["robots"], r["target_hz"], r["rate_hz_mean"], r["rate_hz_min"],
             f"{r['cpu_share_mean'] * 100:.1f}%", f"{r['cpu_share_max'] * 100:.1f}%", r["team_cpu_cores"],
             r["step_cpu_ms_mean"], r["step_cpu_ms_p95"], r["max_gap_ms"], r["rss_mb_mean"]] for r in results]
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
                               "warmup_s": args.warmup, "speed": SPEED},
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
        slowest = min(r["rate_hz_min"] for r in tea)
        aims.append({"aim": "200 Hz on tea_time at < 5% of a core per robot",
                     "met": worst < 0.05 and slowest >= 190,
                     "measured": f"slowest robot {slowest:.0f} Hz, highest CPU {worst * 100:.1f}% of a core"})
    big = [r for r in results if r["nodes"] >= 1000 and r["robots"] >= 8]
    if big:
        best = max(big, key=lambda r: r["rate_hz_min"])
        aims.append({"aim": "1,000 nodes, 8 robots >= 20 Hz on this machine",
                     "met": any(r["rate_hz_min"] >= 19.5 and r["target_hz"] >= 20 for r in big),
                     "measured": f"slowest robot {best['rate_hz_min']:.1f} Hz at target {best['target_hz']:g} Hz, "
                                 f"team {best['team_cpu_cores']:.2f} cores"})
    return aims


if __name__ == "__main__":
    sys.exit(main())
