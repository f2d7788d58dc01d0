"""Decision latency: from "step allowed and robot free" to "step started", on loopback, 2 and 8 robots.

Each run is ``run_kinematic`` (one robot process per robot, real ZeroMQ on loopback). From its
executions, :mod:`bench.latency` computes each step's ready time (its THEN predecessors done, as logged,
and the robot's previous step ended) and the latency to its logged start. Times are simulated seconds;
dividing by the real-time factor gives wall seconds. Reported per team size, loop rate and real-time
factor: median, 95th percentile, mean and range, in wall milliseconds and in loop periods (a period is
``1 / (loop_hz * real_time_factor)`` wall seconds). Aim: p95 within one loop period. At a real-time
factor of 1 a period is what it is on a robot (50 ms at 20 Hz); at 4 the same loop has a quarter of
that in wall time for the same messages and processes, a stress case. Both allocation rules: with the
paper's (nearest first) a free robot claims the best step at once, so the figure is the protocol's
latency; with the look-ahead it also holds the waits its plan makes on purpose (a robot kept free for
the next step of a chain), which are allocation, not latency, and its plan's CPU time.

The published implementation, measured the same way: 0.40-0.45 s on average
(0.19-0.58 s), at a 50 ms loop.

    ./rosenv python -m bench.decision_latency [--loop-hz 20,100] [--real-time-factors 1,4] [--allocations paper,lookahead]
        [--repeats 1] [--scenarios 1,2,3]
        [--two-leaves 14] [--eight-leaves 28]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from multi_robot_task_tree.experiment import run_kinematic
from multi_robot_task_tree.instances import write_case
from multi_robot_task_tree.tree.loader import load_task

from .cases import REPO, sized_case
from .common import Progress, mean, percentile, table, write_result
from .latency import decision_latencies

NAME = "decision_latency"
PUBLISHED = {"mean_s": [0.40, 0.45], "range_s": [0.19, 0.58], "loop_hz": 20}
TEA_TIME = str(REPO / "config" / "tasks" / "tea_time.yaml")
TEA_SCENARIOS = [str(REPO / "config" / "scenarios" / f"tea_time_{i}.yaml") for i in (1, 2, 3)]


def cases(tmp: Path, eight_leaves: int, two_leaves: int, scenarios: list[int]) -> list[tuple[int, str, str, str]]:
    """(team size, label, task file, scenario file): tea time, a bigger task for 2 robots, one for 8."""
    out = [(2, f"tea_time on {Path(s).stem}", TEA_TIME, s) for i, s in enumerate(TEA_SCENARIOS, 1)
           if i in scenarios]
    for robots, leaves in ((2, two_leaves), (8, eight_leaves)):
        if leaves <= 0:
            continue
        case = sized_case(n_leaves=leaves, n_robots=robots, seed=7)
        case["name"] = f"{case['name']}_{robots}"
        task, scenario = write_case(case, tmp)
        out.append((robots, f"{case['name']} ({case['leaves']} leaves)", task, scenario))
    return out


def summarize(latencies_s: list[float], period_s: float) -> dict:
    ms = [x * 1e3 for x in latencies_s]
    return {"n": len(ms), "median_ms": percentile(ms, 50), "p95_ms": percentile(ms, 95), "mean_ms": mean(ms),
            "min_ms": min(ms, default=float("nan")), "max_ms": max(ms, default=float("nan")),
            "median_periods": percentile(ms, 50) / (period_s * 1e3),
            "p95_periods": percentile(ms, 95) / (period_s * 1e3)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench.decision_latency", description=__doc__.split("\n\n")[0])
    parser.add_argument("--loop-hz", default="20,100",
                        help="the robots' loop rates, cycles per simulated second, comma-separated (default 20,100)")
    parser.add_argument("--repeats", type=int, default=1, help="runs per case and loop rate")
    parser.add_argument("--real-time-factors", default="1,4",
                        help="simulated seconds per wall second, comma-separated (default 1,4)")
    parser.add_argument("--allocations", default="paper,lookahead",
                        help="allocation rules, comma-separated (default paper,lookahead)")
    parser.add_argument("--eight-leaves", type=int, default=28, help="leaves of the 8-robot task")
    parser.add_argument("--two-leaves", type=int, default=14, help="leaves of the bigger 2-robot task (0: none)")
    parser.add_argument("--teams", default="2,8", help="which team sizes to run")
    parser.add_argument("--scenarios", default="1,2,3", help="tea_time_N scenarios of the 2-robot runs")
    parser.add_argument("--out-dir", type=Path, default=None)
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
    rates = [float(r) for r in args.loop_hz.split(",") if r]
    factors = [float(f) for f in args.real_time_factors.split(",") if f]
    if not factors or any(f <= 0 for f in factors):
        parser.error(f"--real-time-factors: expected positive numbers, got {args.real_time_factors!r}")
    allocations = [a for a in args.allocations.split(",") if a]
    if not allocations or any(a not in ("paper", "lookahead") for a in allocations):
        parser.error(f"--allocations: expected paper and/or lookahead, got {args.allocations!r}")
    teams = {int(t) for t in args.teams.split(",") if t}
    runs, samples = [], {}
    with tempfile.TemporaryDirectory(prefix="mrtt_latency_") as tmp:
        todo = [(c, a, f, r, k) for c in cases(Path(tmp), args.eight_leaves, args.two_leaves,
                                      [int(x) for x in args.scenarios.split(",") if x]) if c[0] in teams
                for a in allocations for f in factors for r in rates for k in range(args.repeats)]
        progress = Progress(len(todo), NAME, args.quiet)
        for (team, label, task, scenario), alloc, factor, rate, _k in todo:
            run = run_kinematic(task, scenario, real_time_factor=factor, loop_hz=rate, timeout=240.0,
                                allocation=alloc)
            tree = load_task(task)
            records = decision_latencies(tree, run["executions"])
            wall = [r["latency"] / factor for r in records if r["waited_for"] != "run start"]
            first = [r["latency"] / factor for r in records if r["waited_for"] == "run start"]
            samples.setdefault((team, alloc, factor, rate, "later"), []).extend(wall)
            samples.setdefault((team, alloc, factor, rate, "first"), []).extend(first)
            runs.append({"team": team, "case": label, "allocation": alloc, "rate_hz": rate, "real_time_factor": factor,
                         "makespan": run["makespan"], "completed": run["completed"], "violations": run["violations"],
                         "steps": [{**r, "latency_wall_s": r["latency"] / factor} for r in records]})
            progress.step(f"{label}, {alloc} @ {rate:g} Hz, {factor:g}x: median {percentile(wall, 50) * 1e3:.0f} ms "
                          f"over {len(wall)} steps")
    results = []
    for team in sorted(teams):
        for alloc in allocations:
            for factor in factors:
                for rate in rates:
                    # The loop's period in wall seconds, as the latencies are: loop_hz counts cycles per
                    # simulated second, and simulated time runs real_time_factor times faster than the wall.
                    period = 1.0 / (rate * factor)
                    later = summarize(samples.get((team, alloc, factor, rate, "later"), []), period)
                    first = summarize(samples.get((team, alloc, factor, rate, "first"), []), period)
                    results.append({"robots": team, "allocation": alloc, "rate_hz": rate, "real_time_factor": factor,
                                    "period_ms": period * 1e3, "after_a_predecessor_or_previous_step": later,
                                    "first_steps": first, "aim_met": later["p95_periods"] <= 1.0})
    headers = ["robots", "allocation", "rate Hz", "real-time factor", "period ms", "steps", "median ms", "p95 ms",
               "mean ms", "range ms", "median periods", "p95 periods", "aim (p95 <= 1 period)",
               "first steps median ms"]
    rows = []
    for r in results:
        later = r["after_a_predecessor_or_previous_step"]
        rows.append([r["robots"], r["allocation"], r["rate_hz"], r["real_time_factor"], r["period_ms"], later["n"],
                     later["median_ms"], later["p95_ms"], later["mean_ms"], f"{later['min_ms']:.0f}-{later['max_ms']:.0f}",
                     later["median_periods"], later["p95_periods"], "met" if r["aim_met"] else "NOT met",
                     r["first_steps"]["median_ms"]])
    rows.append(["2 (published)", "paper", 20.0, 1.0, 50.0, "-", "-", "-", "400-450", "190-580", "-", "-", "-", "-"])
    if not args.quiet:
        print(table(headers, rows))
    path = write_result(NAME, {"rates": rates, "repeats": args.repeats, "real_time_factors": factors,
                               "allocations": allocations,
                               "eight_leaves": args.eight_leaves,
                               "two_leaves": args.two_leaves}, results, args.out_dir, argv=argv,
                        extra={"published": PUBLISHED, "runs": runs, "table_md": table(headers, rows, markdown=True)})
    if not args.quiet:
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
