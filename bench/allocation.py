"""Allocation quality: our makespan against the optimum, a sequential auction and a greedy planner.

Two sets of random instances (:func:`bench.cases.random_instance`), measured in one run: the *small* set
(trees of 4 to 8 leaves mixing THEN, AND and OR; 2 or 3 robots) and the *large* set (4 to 12 leaves; 2 to 4
robots). Robots stand at the table's ends; objects and places lie at random on the table.

Ours is a real team run (``run_kinematic``: one process per robot over ZeroMQ, kinematic behaviours), in
the default allocation (``lookahead``) and, for comparison in the same run, in the paper's (``paper``:
nearest first, the published constants). The others are computed with zero decision latency on the
duration model the team's robots move and plan with (:mod:`bench.schedule`: their motion model at
``ROBOT_SPEED``, each step ending with the gripper back home):

* ``optimum``: exhaustive search over OR choices, assignments and orders (bounded in time: an instance
  whose search does not finish within ``--optimum-timeout`` is reported and left out of the ratios);
* ``auction``: each step, as it becomes allowed, to the free robot with the lowest distance bid;
* ``greedy``: a central planner giving the globally nearest (free robot, step) pair first;
* ``ours, replayed``: our robots' assignment and order, every step started as early as possible: the
  allocation without the protocol's latency; ``ours, from the first start``: the team run's makespan less
  the time its first step started (the robots' start-up);
* diagnostics of decision rules (:mod:`bench.simulated_team`: the robots' rules simulated on the model,
  no messages): the look-ahead as the product runs it, its list schedule alone (no search), and the
  potential that weighs the work chained behind a step (the rule tried before the look-ahead); and two
  variants of greedy: OR branches charged their work, and steps left to a busy robot that would reach
  them sooner.

Reported: mean and worst ratio to the optimum, how often each method is best (within 1%, ties shared)
and how often ours is no worse than the auction. An optional sweep of the activation threshold and
falloff shows whether the constants matter. A diagnosis counts our steps that another robot would have
reached sooner (it was busy, but would have been done and there earlier).

Aim: mean within 10% of the optimum and worst within 30%, in the team runs.

    ./rosenv python -m bench.allocation [--instances 24] [--large-instances 100] [--allocations lookahead,paper]
        [--sweep-instances 0] [--real-time-factor 10] [--loop-hz 100] [--jobs 2] [--optimum-timeout 120]
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import os
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from multi_robot_task_tree.experiment import run_kinematic
from multi_robot_task_tree.instances import write_case
from multi_robot_task_tree.robot import allocation as product_allocation
from multi_robot_task_tree.tree.activation import ActivationParams
from multi_robot_task_tree.tree.loader import parse_task
from multi_robot_task_tree.tree.nodes import TaskTree

from .cases import random_instance
from .common import Progress, mean, percentile, table, write_result
from .schedule import Model, Schedule, auction, greedy, optimum, replay
from .simulated_team import chained, lookahead, simulate

NAME = "allocation"
# m/s: the team runs' robots (r0, r1, ...: not calibrated) move at it, and the model's robots with them.
ROBOT_SPEED = 0.1
TEAM_MODES = {"lookahead": "ours", "paper": "ours_paper"}  # allocation mode -> method key of its team run
TEAM_PARTS = ("", "_net", "_replayed")
MODELLED = ("auction", "greedy", "greedy_or_aware", "greedy_eta_aware", "sim_lookahead", "sim_list_schedule",
            "sim_chained")
RIVALS = ("ours", "auction", "greedy")  # the ones that "win" against each other
TIE = 0.01
AIM_MEAN, AIM_WORST = 1.10, 1.30
NAMES = {"ours": "ours (team run, look-ahead)", "ours_net": "ours, from the first start (start-up excluded)",
         "ours_replayed": "ours, replayed without latency",
         "ours_paper": "paper's rule (team run)", "ours_paper_net": "paper's rule, from the first start",
         "ours_paper_replayed": "paper's rule, replayed without latency",
         "auction": "sequential auction", "greedy": "greedy nearest-first",
         "greedy_or_aware": "greedy, OR branches weighed by their work",
         "greedy_eta_aware": "greedy, a step left to a robot there sooner",
         "sim_lookahead": "look-ahead, simulated (no messages)",
         "sim_list_schedule": "look-ahead's list schedule alone, simulated",
         "sim_chained": "potential weighing chained work (x0.5), simulated"}


# --- the baselines, on the duration model ------------------------------------------------------------------
def _optimum_worker(case: dict, incumbent_steps: list, conn) -> None:
    tree, model = parse_task(case["task"]), Model.of_case(case, ROBOT_SPEED)
    started = time.process_time()
    best, info = optimum(model, tree, Schedule(list(incumbent_steps)))
    conn.send({"makespan": best.makespan, "allocation": best.allocation(), "steps": best.steps,
               "search": {**info, "cpu_s": time.process_time() - started}})
    conn.close()


def bounded_optimum(case: dict, incumbent: Schedule, timeout_s: float) -> dict | None:
    """The optimum in a child process, given ``timeout_s`` of wall time; None if it did not finish."""
    context = multiprocessing.get_context("fork")
    receive, send = context.Pipe(duplex=False)
    worker = context.Process(target=_optimum_worker, args=(case, incumbent.steps, send), daemon=True)
    worker.start()
    send.close()
    result = receive.recv() if receive.poll(timeout_s) else None
    if result is None:
        worker.kill()
    worker.join()
    return result


def baselines(case: dict, optimum_timeout_s: float) -> dict:
    tree, model = parse_task(case["task"]), Model.of_case(case, ROBOT_SPEED)
    spans = {"auction": auction(model, tree), "greedy": greedy(model, tree),
             "greedy_or_aware": greedy(model, tree, or_aware=True),
             "greedy_eta_aware": greedy(model, tree, eta_aware=True),
             "sim_lookahead": simulate(model, tree, lookahead()),
             "sim_list_schedule": simulate(model, tree, lookahead(budget=0)),
             "sim_chained": simulate(model, tree, chained(0.5))}
    # The best heuristic schedule bounds the search from the start: the optimum stays exact, only sooner.
    incumbent = min(spans.values(), key=lambda s: s.makespan)
    best = bounded_optimum(case, incumbent, optimum_timeout_s)
    return {"optimum": best["makespan"] if best else None, **{k: s.makespan for k, s in spans.items()},
            "optimum_allocation": best["allocation"] if best else [], "optimum_steps": best["steps"] if best else [],
            "search": best["search"] if best else {"timed_out_s": optimum_timeout_s}}


# --- team runs ---------------------------------------------------------------------------------------------
def our_run(case: dict, tmp: Path, mode: str, speed: float, rate: float, threshold: float, falloff: float) -> dict:
    task, scenario = write_case(case, tmp / f"{case['name']}_{mode}_{threshold:g}_{falloff:g}")
    extra = {robot: {"--threshold": threshold, "--falloff": falloff, "--allocation": mode} for robot in case["robots"]}
    return run_kinematic(task, scenario, real_time_factor=speed, loop_hz=rate, timeout=60.0, extra_args=extra,
                         robot_speed=ROBOT_SPEED)


def far_grabs(model: Model, tree: TaskTree, schedule_steps: list[tuple[str, str, float, float]]) -> list[dict]:
    """Steps another robot would have reached sooner, counting the work it still had to finish.

    For each step robot A started at t, robot B's arrival at the object is (B free) + (B's distance
    from where it would be: where its last step left it) / speed. Fewer than A's arrival: A took the
    step because it was free first.
    """
    by_robot: dict[str, list[tuple[str, float, float]]] = {}
    for robot, label, start, end in sorted(schedule_steps, key=lambda s: s[2]):
        by_robot.setdefault(robot, []).append((label, start, end))

    def where_and_when(robot: str, t: float):
        pos, free = model.robots[robot], 0.0
        for label, start, end in by_robot.get(robot, []):
            if start >= t:
                break
            pos, free = model.end_position(robot, tree.by_label[label]), end
        return pos, max(free, t)

    out = []
    for robot, label, start, _ in schedule_steps:
        obj = tree.by_label[label].obj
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


def evaluate(case: dict, base: dict, tmp: Path, modes: list[str], speed: float, rate: float, threshold: float,
             falloff: float) -> dict:
    tree, model = parse_task(case["task"]), Model.of_case(case, ROBOT_SPEED)
    optimum_span = base["optimum"]
    spans: dict[str, float | None] = {m: base[m] for m in MODELLED}
    runs, far, fallbacks, plans = {}, [], 0, 0
    for mode in modes:
        key = TEAM_MODES[mode]
        run = our_run(case, tmp, mode, speed, rate, threshold, falloff)
        ok = run["completed"] and not run["violations"]
        replayed = replay(model, tree, run["executions"]) if ok else Schedule()
        first_start = min((e["start"] for e in run["executions"]), default=0.0)
        spans[key] = run["makespan"] if ok else None
        spans[key + "_net"] = run["makespan"] - first_start if ok else None
        spans[key + "_replayed"] = replayed.makespan if ok else None
        stats = {k: sum(((r or {}).get("stats") or {}).get(k, 0) for r in run["robot_stats"].values())
                 for k in ("claims", "reservations", "won", "lost", "timeouts", "closer", "plans", "fallbacks")}
        runs[mode] = {"completed": run["completed"], "violations": run["violations"], "first_start": first_start,
                      "executions": run["executions"], "claim_stats": stats,
                      "allocation": sorted(f"{e['robot']}:{e['behavior']}" for e in run["executions"])}
        if mode == "lookahead":
            far = far_grabs(model, tree, replayed.steps) if ok else []
            fallbacks, plans = stats["fallbacks"], stats["plans"]
    ratio = {m: (v / optimum_span if v is not None and optimum_span else None) for m, v in spans.items()}
    return {
        "instance": case["name"], "seed": case["seed"], "leaves": case["leaves"], "robots": len(case["robots"]),
        "tree": case["task"]["root"], "threshold": threshold, "falloff": falloff,
        "completed": all(r["completed"] for r in runs.values()),
        "violations": [v for r in runs.values() for v in r["violations"]],
        "optimum": optimum_span, "makespan": spans, "ratio": ratio, "runs": runs,
        "first_start": runs.get("lookahead", next(iter(runs.values())))["first_start"],
        "optimum_allocation": base["optimum_allocation"], "optimum_steps": base["optimum_steps"],
        "far_grabs": far, "fallbacks": fallbacks, "plans": plans, "search": base["search"],
    }


# --- summaries ---------------------------------------------------------------------------------------------
def summarize(rows: list[dict], methods: list[str]) -> dict:
    done = [r for r in rows if r["optimum"] is not None and all(r["ratio"][m] is not None for m in methods)]
    out: dict = {"instances": len(rows), "completed": len(done),
                 "optimum_timed_out": sum(1 for r in rows if r["optimum"] is None)}
    for m in methods:
        ratios = [r["ratio"][m] for r in done]
        out[m] = {"mean_ratio": mean(ratios), "worst_ratio": max(ratios, default=math.nan),
                  "at_optimum": sum(1 for x in ratios if x <= 1 + TIE)}
    for name, rivals in (("wins", RIVALS), ("wins_replayed", ("ours_replayed", "auction", "greedy"))):
        wins = dict.fromkeys(rivals, 0)
        for r in done:
            best = min(r["makespan"][m] for m in rivals)
            for m in rivals:
                if r["makespan"][m] <= best * (1 + TIE):
                    wins[m] += 1
        out[name] = wins
    out["ours_no_worse_than_auction"] = sum(1 for r in done if r["makespan"]["ours"] <= r["makespan"]["auction"] * (1 + TIE))
    out["ours_replayed_no_worse_than_auction"] = sum(
        1 for r in done if r["makespan"]["ours_replayed"] <= r["makespan"]["auction"] * (1 + TIE))
    grabs = [g for r in done for g in r["far_grabs"]]
    out["far_grabs_per_instance"] = mean(len(r["far_grabs"]) for r in done)
    out["far_grabs"] = {"total": len(grabs), "sooner_robot_idle": sum(1 for g in grabs if g["sooner_was_idle"]),
                        "sooner_robot_busy": sum(1 for g in grabs if not g["sooner_was_idle"])}
    out["fallbacks"] = sum(r["fallbacks"] for r in done)
    out["plans_per_instance"] = mean(r["plans"] for r in done)
    out["first_start_s"] = mean(r["first_start"] for r in done)
    searches = [r["search"] for r in rows if "cpu_s" in r["search"]]
    out["optimum_search"] = {"max_cpu_s": max((s["cpu_s"] for s in searches), default=math.nan),
                             "max_nodes": max((s["search_nodes"] for s in searches), default=0),
                             "total_cpu_s": sum(s["cpu_s"] for s in searches)}
    return out


def sweep_point(subset: list[dict], threshold: float, falloff: float, rerun: bool, default_of: dict) -> dict:
    """One point of the sweep, and how many instances got better or worse than at the defaults (5%)."""
    s = summarize(subset, ["ours", "ours_net", "ours_replayed"])
    replayed = [(r["ratio"]["ours_replayed"], default_of[r["instance"]]) for r in subset
                if r["ratio"]["ours_replayed"] is not None]
    return {"threshold": threshold, "falloff": falloff, "rerun_of_defaults": rerun, "instances": s["instances"],
            "completed": s["completed"], "ours_mean_ratio": s["ours"]["mean_ratio"],
            "ours_worst_ratio": s["ours"]["worst_ratio"], "net_mean_ratio": s["ours_net"]["mean_ratio"],
            "replayed_mean_ratio": s["ours_replayed"]["mean_ratio"],
            "replayed_median_ratio": percentile([x for x, _ in replayed], 50),
            "better_than_defaults": sum(1 for x, d in replayed if x < d * 0.95),
            "worse_than_defaults": sum(1 for x, d in replayed if x > d * 1.05)}


def method_table(summary: dict, methods: list[str]) -> tuple[list[str], list[list]]:
    headers = ["method", "mean ratio", "worst ratio", "at optimum (1%)", "wins (1%, ties shared)",
               "wins, ours replayed"]
    rows = [["optimum (exhaustive)", 1.0, 1.0, summary["completed"], "-", "-"]]
    for m in methods:
        rows.append([NAMES[m], summary[m]["mean_ratio"], summary[m]["worst_ratio"], summary[m]["at_optimum"],
                     summary["wins"].get(m, "-"), summary["wins_replayed"].get(m, "-")])
    rows.append(["our mean start-up (first start), s", summary["first_start_s"], "-", "-", "-", "-"])
    return headers, rows


def int_list(text: str) -> list[int]:
    return [int(x) for x in text.split(",") if x]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench.allocation", description=__doc__.split("\n\n")[0])
    parser.add_argument("--instances", type=int, default=24, help="instances of the small set")
    parser.add_argument("--robots", default="2,3", help="team sizes of the small set, in turn")
    parser.add_argument("--max-leaves", type=int, default=8, help="leaves of the small set's trees, at most")
    parser.add_argument("--seed", type=int, default=1000, help="first seed of the small set")
    parser.add_argument("--large-instances", type=int, default=100, help="instances of the large set (0: none)")
    parser.add_argument("--large-robots", default="2,3,4", help="team sizes of the large set, in turn")
    parser.add_argument("--large-max-leaves", type=int, default=12)
    parser.add_argument("--large-seed", type=int, default=2000)
    parser.add_argument("--allocations", default="lookahead,paper",
                        help="the robots' allocation rules (--allocation) of the team runs (lookahead is 'ours'; paper for comparison)")
    parser.add_argument("--sweep-instances", type=int, default=0,
                        help="small-set instances rerun per threshold/falloff pair (0: no sweep)")
    parser.add_argument("--thresholds", default="0.05,0.1,0.3", help="activation thresholds to sweep")
    parser.add_argument("--falloffs", default="0.005,0.02,0.1", help="activation falloffs to sweep")
    parser.add_argument("--real-time-factor", type=float, default=10.0, help="simulated seconds per wall second")
    parser.add_argument("--loop-hz", type=float, default=100.0, help="loop cycles per simulated second")
    parser.add_argument("--jobs", type=int, default=2, help="team runs at once (each 2-4 processes)")
    parser.add_argument("--optimum-timeout", type=float, default=120.0,
                        help="wall seconds the exhaustive search may take per instance")
    parser.add_argument("--out-dir", type=Path, default=None)
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
    modes = [m for m in args.allocations.split(",") if m]
    if "lookahead" not in modes or any(m not in TEAM_MODES for m in modes):
        parser.error(f"--allocations: lookahead and any of {', '.join(TEAM_MODES)}, got {args.allocations!r}")
    defaults = ActivationParams()
    thresholds = [float(x) for x in args.thresholds.split(",") if x]
    falloffs = [float(x) for x in args.falloffs.split(",") if x]
    small_robots, large_robots = int_list(args.robots), int_list(args.large_robots)
    sets = {"small": [random_instance(args.seed + i, small_robots[i % len(small_robots)], args.max_leaves)
                      for i in range(args.instances)],
            "large": [random_instance(args.large_seed + i, large_robots[i % len(large_robots)], args.large_max_leaves)
                      for i in range(args.large_instances)]}
    team_methods = [TEAM_MODES[m] + part for m in modes for part in TEAM_PARTS]
    methods = team_methods + list(MODELLED)
    sweep_points = [(t, f) for t in thresholds for f in falloffs
                    if not (math.isclose(t, defaults.threshold) and math.isclose(f, defaults.falloff))]
    sweep_points.append((defaults.threshold, defaults.falloff))
    sweep_cases = sets["small"][: args.sweep_instances] if args.sweep_instances else []
    cases = [c for group in sets.values() for c in group]
    progress = Progress(2 * len(cases) + len(sweep_points) * len(sweep_cases), NAME, args.quiet)
    load_before = os.getloadavg()

    # The baselines first, one at a time: the optimum's search would otherwise compete with the team runs.
    base = {}
    for case in cases:
        base[case["name"]] = baselines(case, args.optimum_timeout)
        opt = base[case["name"]]["optimum"]
        progress.step(f"{case['name']} ({case['leaves']} leaves, {len(case['robots'])} robots): optimum "
                      + (f"{opt:.2f} s" if opt is not None else f"not found in {args.optimum_timeout:g} s"))

    def label(row: dict) -> str:
        ratios = {mode: row["ratio"].get(TEAM_MODES[mode]) for mode in modes if TEAM_MODES[mode] in row["ratio"]}
        shown = " ".join(f"{mode} {r:.3f}" if r is not None else f"{mode} -" for mode, r in ratios.items())
        return (f"{row['instance']} ({row['leaves']} leaves, {row['robots']} robots, threshold {row['threshold']:g}, "
                f"falloff {row['falloff']:g}): makespan / optimum {shown}")

    def run_many(jobs: list[tuple]) -> list[dict]:
        with ThreadPoolExecutor(max_workers=args.jobs) as pool:
            futures = [pool.submit(evaluate, *job) for job in jobs]
            rows = []
            for future in futures:
                rows.append(future.result())
                progress.step(label(rows[-1]))
        return rows

    with tempfile.TemporaryDirectory(prefix="mrtt_alloc_") as tmp:
        rows = run_many([(c, base[c["name"]], Path(tmp), modes, args.real_time_factor, args.loop_hz, defaults.threshold,
                          defaults.falloff) for c in cases])
        sweep_rows = run_many([(c, base[c["name"]], Path(tmp), ["lookahead"], args.real_time_factor, args.loop_hz, t, f)
                               for t, f in sweep_points for c in sweep_cases])
    load_after = os.getloadavg()
    by_set = {name: [r for r in rows if r["instance"] in {c["name"] for c in group}]
              for name, group in sets.items() if group}
    summaries = {name: summarize(set_rows, methods) for name, set_rows in by_set.items()}
    sweep = []
    default_of = {r["instance"]: r["ratio"]["ours_replayed"] for r in rows}
    default_sweep_names = {c["name"] for c in sweep_cases}
    points = [(t, f, False) for t in thresholds for f in falloffs] + [(defaults.threshold, defaults.falloff, True)]
    for t, f, rerun in points if sweep_cases else []:
        is_default = math.isclose(t, defaults.threshold) and math.isclose(f, defaults.falloff)
        if rerun:
            subset = [r for r in sweep_rows if is_default and r["threshold"] == t and r["falloff"] == f]
        elif is_default:
            subset = [r for r in rows if r["instance"] in default_sweep_names]
        else:
            subset = [r for r in sweep_rows if r["threshold"] == t and r["falloff"] == f]
        if subset:
            sweep.append(sweep_point(subset, t, f, rerun, default_of))
    tables_md, aims = {}, []
    for name, summary in summaries.items():
        headers, table_rows = method_table(summary, methods)
        tables_md[name] = table(headers, table_rows, markdown=True)
        ours = summary["ours"]
        aims.append({"set": name, "aim": f"team runs: mean <= {AIM_MEAN:.2f}, worst <= {AIM_WORST:.2f} of the optimum",
                     "met": ours["mean_ratio"] <= AIM_MEAN and ours["worst_ratio"] <= AIM_WORST,
                     "measured": f"ours {ours['mean_ratio']:.3f} mean, {ours['worst_ratio']:.3f} worst; auction "
                                 f"{summary['auction']['mean_ratio']:.3f}; greedy {summary['greedy']['mean_ratio']:.3f} "
                                 f"({summary['completed']} instances)"})
        if not args.quiet:
            print(f"\n{name} set: {summary['completed']} of {summary['instances']} instances "
                  f"({summary['optimum_timed_out']} without an optimum within {args.optimum_timeout:g} s)")
            print(table(headers, table_rows))
            print(f"ours no worse than the auction on {summary['ours_no_worse_than_auction']} of {summary['completed']}; "
                  f"steps another robot would have reached sooner: {summary['far_grabs_per_instance']:.2f} per instance; "
                  f"plans per run {summary['plans_per_instance']:.1f}, fallbacks to the paper's rule "
                  f"{summary['fallbacks']}; optimum search at most {summary['optimum_search']['max_cpu_s']:.2f} s CPU "
                  f"({summary['optimum_search']['max_nodes']} nodes)")
            print(f"aim ({aims[-1]['aim']}): {'met' if aims[-1]['met'] else 'NOT met'} ({aims[-1]['measured']})")
    sweep_headers = ["threshold", "falloff", "completed", "ours mean ratio", "ours worst", "replayed mean",
                     "replayed median", "instances better / worse than defaults (5%)"]
    sweep_table = [[s["threshold"], f"{s['falloff']:g}" + (" (rerun)" if s["rerun_of_defaults"] else ""),
                    f"{s['completed']}/{s['instances']}", s["ours_mean_ratio"],
                    s["ours_worst_ratio"], s["replayed_mean_ratio"], s["replayed_median_ratio"],
                    f"{s['better_than_defaults']} / {s['worse_than_defaults']}"] for s in sweep]
    if sweep and not args.quiet:
        print()
        print(table(sweep_headers, sweep_table))
    first = next(iter(summaries.values()))
    path = write_result(NAME, {"instances": args.instances, "robots": small_robots, "max_leaves": args.max_leaves,
                               "seed": args.seed, "large_instances": args.large_instances,
                               "large_robots": large_robots, "large_max_leaves": args.large_max_leaves,
                               "large_seed": args.large_seed, "modes": modes,
                               "sweep_instances": args.sweep_instances, "thresholds": thresholds,
                               "falloffs": falloffs, "speed": args.real_time_factor, "rate_hz": args.loop_hz, "jobs": args.jobs,
                               "optimum_timeout_s": args.optimum_timeout,
                               "lookahead": {"budget": product_allocation.DEFAULT_BUDGET,
                                             "stall_s": product_allocation.STALL_S,
                                             "max_open_leaves": product_allocation.MAX_OPEN_LEAVES},
                               "defaults": {"threshold": defaults.threshold, "falloff": defaults.falloff}},
                        {"summary": first, "summaries": summaries, "sweep": sweep, "instances": rows,
                         "sweep_runs": sweep_rows},
                        args.out_dir, argv=argv,
                        extra={"aims": aims, "loadavg_before": list(load_before), "loadavg_after": list(load_after),
                               "table_md": tables_md.get("small", ""), "tables_md": tables_md,
                               "sweep_md": table(sweep_headers, sweep_table, markdown=True)})
    if not args.quiet:
        print(f"load average before {load_before[0]:.1f}, after {load_after[0]:.1f}; wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
