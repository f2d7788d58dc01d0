"""Allocation quality: our makespan against the optimum, a sequential auction and a greedy planner.

Random instances (:func:`bench.cases.random_instance`): trees of 4 to 8 leaves mixing THEN, AND and OR;
2 or 3 robots at the table's ends; objects and places at random on the table. Ours is a real team run
(``run_kinematic``: one process per robot over ZeroMQ, kinematic behaviours); the others are computed on
the same duration model (:mod:`bench.schedule`) with zero decision latency:

* ``optimum``: exhaustive search over OR choices, assignments and orders;
* ``auction``: each step, as it becomes allowed, to the free robot with the lowest distance bid;
* ``greedy``: a central planner giving the globally nearest (free robot, step) pair first;
* ``ours (replayed)``: our robots' assignment and order, every step started as early as possible: the
  allocation without the protocol's latency;
* ``ours, from the first start``: the team run's makespan less the time its first step started (the
  robots' start-up: each waits for every teammate's digest before taking anything);
* two variants of greedy that test changes to the decision rule (``bench.schedule.greedy``): OR
  branches charged their work (which the controller now does, ``activation.or_detours``), and steps
  left to a busy robot that would reach them sooner.

Reported: mean and worst ratio to the optimum, how often each method is best (within 1%, ties shared)
and how often ours is no worse than the auction. A sweep of the activation threshold and falloff shows
whether the constants matter. A diagnosis counts our steps that another robot would have reached sooner
(it was busy, but would have been done and there earlier): the "free first" effect.

Aim: mean within 10% of the optimum, no worse than the auction on average.

    ./rosenv python -m bench.allocation [--instances 30] [--sweep-instances 10] [--speed 10] [--rate 100]
        [--thresholds 0.05,0.1,0.3] [--falloffs 0.005,0.02,0.1] [--jobs 2]
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from multi_robot_task_tree.experiment import run_kinematic
from multi_robot_task_tree.instances import write_case
from multi_robot_task_tree.tree.activation import ActivationParams
from multi_robot_task_tree.tree.loader import parse_task

from .cases import random_instance
from .common import Progress, mean, percentile, table, write_result
from .schedule import Model, Schedule, auction, greedy, optimum, replay

NAME = "allocation"
METHODS = ("ours", "ours_net", "ours_replayed", "auction", "greedy", "greedy_or_aware", "greedy_eta_aware")
RIVALS = ("ours", "auction", "greedy")  # the ones that "win" against each other
TIE = 0.01


def our_run(case: dict, tmp: Path, speed: float, rate: float, threshold: float, falloff: float) -> dict:
    task, scenario = write_case(case, tmp / f"{case['name']}_{threshold:g}_{falloff:g}")
    extra = {robot: {"--threshold": threshold, "--falloff": falloff} for robot in case["robots"]}
    return run_kinematic(task, scenario, real_time_factor=speed, loop_hz=rate, timeout=60.0, extra_args=extra)


def far_grabs(model: Model, schedule_steps: list[tuple[str, str, float, float]]) -> list[dict]:
    """Steps another robot would have reached sooner, counting the work it still had to finish.

    For each step robot A started at t, robot B's arrival at the object is (B free) + (B's distance
    from where it would be) / speed. Fewer than A's arrival: A took the step because it was free first.
    """
    by_robot: dict[str, list[tuple[str, float, float]]] = {}
    for robot, label, start, end in sorted(schedule_steps, key=lambda s: s[2]):
        by_robot.setdefault(robot, []).append((label, start, end))

    def where_and_when(robot: str, t: float):
        pos, free = model.robots[robot], 0.0
        for label, start, end in by_robot.get(robot, []):
            if start >= t:
                break
            pos, free = model.places[label[label.index("(") + 1: -1]], end
        return pos, max(free, t)

    out = []
    for robot, label, start, _ in schedule_steps:
        obj = label[label.index("(") + 1: -1]
        pos, _ = where_and_when(robot, start)
        mine = start + math.dist(pos, model.objects[obj]) / model.speed
        for other in model.robots:
            if other == robot:
                continue
            other_pos, other_free = where_and_when(other, start)
            theirs = other_free + math.dist(other_pos, model.objects[obj]) / model.speed
            if theirs < mine - 0.25:  # a quarter second sooner at least
                # Idle: the other robot had nothing to do (it lost the race to claim); else it was busy.
                idle = not any(s <= start < e for r, _, s, e in schedule_steps if r == other)
                out.append({"step": label, "took": robot, "sooner": other, "gain_s": mine - theirs,
                            "sooner_was_idle": idle})
                break
    return out


def evaluate(case: dict, tmp: Path, speed: float, rate: float, threshold: float, falloff: float,
             baselines: dict | None = None) -> dict:
    tree = parse_task(case["task"])
    model = Model.of_case(case)
    if baselines is None:
        greedy_schedule = greedy(model, tree)
        best, info = optimum(model, tree, greedy_schedule)
        baselines = {"optimum": best.makespan, "auction": auction(model, tree).makespan,
                     "greedy": greedy_schedule.makespan,
                     "greedy_or_aware": greedy(model, tree, or_aware=True).makespan,
                     "greedy_eta_aware": greedy(model, tree, eta_aware=True).makespan,
                     "optimum_allocation": best.allocation(), "optimum_steps": best.steps, "search": info}
    run = our_run(case, tmp, speed, rate, threshold, falloff)
    ok = run["completed"] and not run["violations"]
    replayed = replay(model, tree, run["executions"]) if ok else Schedule()
    first_start = min((e["start"] for e in run["executions"]), default=0.0)
    spans = {"ours": run["makespan"] if ok else None,
             "ours_net": run["makespan"] - first_start if ok else None,
             "ours_replayed": replayed.makespan if ok else None,
             **{m: baselines[m] for m in ("auction", "greedy", "greedy_or_aware", "greedy_eta_aware")}}
    stats = {k: sum((r or {}).get("stats", {}).get(k, 0) for r in run["robot_stats"].values())
             for k in ("claims", "won", "lost", "timeouts")}
    return {
        "instance": case["name"], "seed": case["seed"], "leaves": case["leaves"], "robots": len(case["robots"]),
        "tree": case["task"]["root"], "threshold": threshold, "falloff": falloff,
        "completed": run["completed"], "violations": run["violations"],
        "optimum": baselines["optimum"], "makespan": spans,
        "ratio": {m: (v / baselines["optimum"] if v is not None else None) for m, v in spans.items()},
        "our_allocation": sorted(f"{e['robot']}:{e['behavior']}" for e in run["executions"]),
        "optimum_allocation": baselines["optimum_allocation"],
        "our_executions": run["executions"], "optimum_steps": baselines["optimum_steps"],
        "first_start": first_start, "claim_stats": stats,
        "far_grabs": far_grabs(model, replayed.steps) if ok else [],
        "search": baselines["search"],
        "_baselines": baselines,
    }


def summarize(rows: list[dict]) -> dict:
    done = [r for r in rows if r["ratio"]["ours"] is not None]
    out: dict = {"instances": len(rows), "completed": len(done)}
    for m in METHODS:
        ratios = [r["ratio"][m] for r in done]
        out[m] = {"mean_ratio": mean(ratios), "worst_ratio": max(ratios, default=math.nan),
                  "at_optimum": sum(1 for x in ratios if x <= 1 + TIE)}
    wins = dict.fromkeys(RIVALS, 0)
    for r in done:
        best = min(r["makespan"][m] for m in RIVALS)
        for m in RIVALS:
            if r["makespan"][m] <= best * (1 + TIE):
                wins[m] += 1
    out["wins"] = wins
    replayed_wins = {"ours_replayed": 0, "auction": 0, "greedy": 0}
    for r in done:
        best = min(r["makespan"][m] for m in replayed_wins)
        for m in replayed_wins:
            if r["makespan"][m] <= best * (1 + TIE):
                replayed_wins[m] += 1
    out["wins_replayed"] = replayed_wins
    out["ours_no_worse_than_auction"] = sum(1 for r in done if r["makespan"]["ours"] <= r["makespan"]["auction"] * (1 + TIE))
    out["ours_replayed_no_worse_than_auction"] = sum(
        1 for r in done if r["makespan"]["ours_replayed"] <= r["makespan"]["auction"] * (1 + TIE))
    out["far_grabs_per_instance"] = mean(len(r["far_grabs"]) for r in done)
    out["far_grab_gain_s"] = mean(g["gain_s"] for r in done for g in r["far_grabs"])
    grabs = [g for r in done for g in r["far_grabs"]]
    out["far_grabs"] = {"total": len(grabs), "sooner_robot_idle": sum(1 for g in grabs if g["sooner_was_idle"]),
                        "sooner_robot_busy": sum(1 for g in grabs if not g["sooner_was_idle"])}
    return out


def sweep_point(subset: list[dict], threshold: float, falloff: float, rerun: bool, default_of: dict) -> dict:
    """One point of the sweep, and how many instances got better or worse than at the defaults (5%)."""
    s = summarize(subset)
    replayed = [(r["ratio"]["ours_replayed"], default_of[r["instance"]]) for r in subset
                if r["ratio"]["ours_replayed"] is not None]
    return {"threshold": threshold, "falloff": falloff, "rerun_of_defaults": rerun, "instances": s["instances"],
            "completed": s["completed"], "ours_mean_ratio": s["ours"]["mean_ratio"],
            "ours_worst_ratio": s["ours"]["worst_ratio"], "net_mean_ratio": s["ours_net"]["mean_ratio"],
            "replayed_mean_ratio": s["ours_replayed"]["mean_ratio"],
            "replayed_median_ratio": percentile([x for x, _ in replayed], 50),
            "better_than_defaults": sum(1 for x, d in replayed if x < d * 0.95),
            "worse_than_defaults": sum(1 for x, d in replayed if x > d * 1.05)}


def run_many(jobs: list[tuple], workers: int, progress: Progress, label) -> list[dict]:
    with ThreadPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(evaluate, *job) for job in jobs]
        rows = []
        for future in futures:
            row = future.result()
            rows.append(row)
            progress.step(label(row))
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench.allocation", description=__doc__.split("\n\n")[0])
    parser.add_argument("--instances", type=int, default=30, help="random instances at the default constants")
    parser.add_argument("--sweep-instances", type=int, default=10, help="instances per sweep point (0: no sweep)")
    parser.add_argument("--thresholds", default="0.05,0.1,0.3", help="activation thresholds to sweep")
    parser.add_argument("--falloffs", default="0.005,0.02,0.1", help="activation falloffs to sweep")
    parser.add_argument("--speed", type=float, default=10.0, help="simulated seconds per wall second")
    parser.add_argument("--rate", type=float, default=100.0, help="loop rate, Hz")
    parser.add_argument("--max-leaves", type=int, default=8)
    parser.add_argument("--seed", type=int, default=1000, help="first instance seed")
    parser.add_argument("--jobs", type=int, default=2, help="team runs at once (each 2-3 processes)")
    parser.add_argument("--out-dir", type=Path, default=None)
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
    defaults = ActivationParams()
    thresholds = [float(x) for x in args.thresholds.split(",") if x]
    falloffs = [float(x) for x in args.falloffs.split(",") if x]
    cases = [random_instance(args.seed + i, 2 + i % 2, args.max_leaves) for i in range(args.instances)]
    # Every sweep point but the defaults, plus the defaults once more: how much a rerun alone changes
    # (which robot claims first can decide an OR), the noise floor the sweep is read against.
    sweep_points = [(t, f) for t in thresholds for f in falloffs
                    if not (math.isclose(t, defaults.threshold) and math.isclose(f, defaults.falloff))]
    sweep_points.append((defaults.threshold, defaults.falloff))
    sweep_cases = cases[: args.sweep_instances] if args.sweep_instances else []
    progress = Progress(len(cases) + len(sweep_points) * len(sweep_cases), NAME, args.quiet)

    def label(row: dict) -> str:
        ours = row["ratio"]["ours"]
        shown = f"{ours:.3f}" if ours is not None else "INCOMPLETE"
        return (f"{row['instance']} ({row['leaves']} leaves, {row['robots']} robots, threshold {row['threshold']:g}, "
                f"falloff {row['falloff']:g}): ours/optimum {shown}")

    with tempfile.TemporaryDirectory(prefix="mrtt_alloc_") as tmp:
        rows = run_many([(c, Path(tmp), args.speed, args.rate, defaults.threshold, defaults.falloff) for c in cases],
                        args.jobs, progress, label)
        baselines = {r["instance"]: r["_baselines"] for r in rows}
        sweep_rows = run_many([(c, Path(tmp), args.speed, args.rate, t, f, baselines[c["name"]])
                               for t, f in sweep_points for c in sweep_cases], args.jobs, progress, label)
    for r in rows + sweep_rows:
        r.pop("_baselines")
    overall = summarize(rows)
    sweep = []
    default_of = {r["instance"]: r["ratio"]["ours_replayed"] for r in rows}
    default_sweep_names = {c["name"] for c in sweep_cases}
    is_default = [math.isclose(r["threshold"], defaults.threshold) and math.isclose(r["falloff"], defaults.falloff)
                  for r in sweep_rows]
    points = [(t, f, False) for t in thresholds for f in falloffs] + [(defaults.threshold, defaults.falloff, True)]
    for t, f, rerun in points:
        if rerun:
            subset = [r for r, d in zip(sweep_rows, is_default, strict=True) if d]
        elif math.isclose(t, defaults.threshold) and math.isclose(f, defaults.falloff):
            subset = [r for r in rows if r["instance"] in default_sweep_names]
        else:
            subset = [r for r in sweep_rows if r["threshold"] == t and r["falloff"] == f]
        if subset:
            sweep.append(sweep_point(subset, t, f, rerun, default_of))
    headers = ["method", "mean ratio", "worst ratio", "at optimum (1%)", "wins (1%, ties shared)",
               "wins, ours replayed"]
    n = overall["completed"]
    rows_out = [["optimum (exhaustive)", 1.0, 1.0, n, "-", "-"]]
    names = {"ours": "ours (team run)", "ours_net": "ours, from the first start (start-up excluded)",
             "ours_replayed": "ours, replayed without latency", "auction": "sequential auction",
             "greedy": "greedy nearest-first", "greedy_or_aware": "greedy, OR branches weighed by their work",
             "greedy_eta_aware": "greedy, a step left to a robot there sooner"}
    for m in METHODS:
        rows_out.append([names[m], overall[m]["mean_ratio"], overall[m]["worst_ratio"], overall[m]["at_optimum"],
                         overall["wins"].get(m, "-"), overall["wins_replayed"].get(m, "-")])
    rows_out.append(["our mean start-up (first start), s", mean(r["first_start"] for r in rows), "-", "-", "-", "-"])
    sweep_headers = ["threshold", "falloff", "completed", "ours mean ratio", "ours worst", "replayed mean",
                     "replayed median", "instances better / worse than defaults (5%)"]
    sweep_table = [[s["threshold"], f"{s['falloff']:g}" + (" (rerun)" if s["rerun_of_defaults"] else ""),
                    f"{s['completed']}/{s['instances']}", s["ours_mean_ratio"],
                    s["ours_worst_ratio"], s["replayed_mean_ratio"], s["replayed_median_ratio"],
                    f"{s['better_than_defaults']} / {s['worse_than_defaults']}"] for s in sweep]
    aim = {"aim": "mean within 10% of the optimum, no worse than the auction on average",
           "met": overall["ours"]["mean_ratio"] <= 1.10 and overall["ours"]["mean_ratio"] <= overall["auction"]["mean_ratio"],
           "measured": f"ours {overall['ours']['mean_ratio']:.3f}, auction {overall['auction']['mean_ratio']:.3f}, "
                       f"greedy {overall['greedy']['mean_ratio']:.3f} (mean ratio to the optimum, {n} instances)"}
    if not args.quiet:
        print(table(headers, rows_out))
        print(f"ours no worse than the auction on {overall['ours_no_worse_than_auction']} of {n} instances; "
              f"steps another robot would have reached sooner: {overall['far_grabs_per_instance']:.2f} per instance")
        print(f"aim: {aim['aim']}: {'met' if aim['met'] else 'NOT met'} ({aim['measured']})")
        if sweep:
            print()
            print(table(sweep_headers, sweep_table))
    path = write_result(NAME, {"instances": args.instances, "sweep_instances": args.sweep_instances,
                               "thresholds": thresholds, "falloffs": falloffs, "speed": args.speed,
                               "rate_hz": args.rate, "max_leaves": args.max_leaves, "seed": args.seed,
                               "defaults": {"threshold": defaults.threshold, "falloff": defaults.falloff}},
                        {"summary": overall, "sweep": sweep, "instances": rows, "sweep_runs": sweep_rows},
                        args.out_dir, argv=argv, extra={"aims": [aim], "table_md": table(headers, rows_out, markdown=True),
                                             "sweep_md": table(sweep_headers, sweep_table, markdown=True)})
    if not args.quiet:
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
