"""Run every benchmark (11 minutes on a 2-core Xeon, 37 and more on a 2-core AMD EPYC), then summarize.

Writes ``bench/results/<name>.json`` for each benchmark, ``bench/results/scale.png`` and
``bench/results/summary.md``: one Markdown table of the headline figures with their aims, stamped with
the machine, date and commit (README includes it). ``--quick`` runs tiny sizes (the smoke test).

    bench/run_all                 # or: ./rosenv python -m bench.run_all [--quick] [--only traffic,scale]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from . import allocation, decision_latency, loop_cost, scale, simulator, traffic
from .common import RESULTS, stamp, table

BENCHMARKS = {
    "loop_cost": (loop_cost.main, ["--window", "2.5", "--profile"],
                  ["--wall-loop-hz", "50", "--trees", "tea_time", "--teams", "2", "--window", "0.5", "--warmup", "0.2",
                   "--profile"]),
    "decision_latency": (decision_latency.main, ["--loop-hz", "20,100", "--real-time-factors", "1,4"],
                         ["--loop-hz", "50", "--teams", "2", "--real-time-factors", "10", "--allocations", "lookahead",
                          "--eight-leaves", "8",
                          "--two-leaves", "0", "--scenarios", "1"]),
    "traffic": (traffic.main, ["--scenarios", "1,2,3"],
                ["--scenarios", "1", "--real-time-factor", "10", "--idle", "0.5"]),
    "allocation": (allocation.main, ["--instances", "24", "--large-instances", "100"],
                   ["--instances", "2", "--large-instances", "1", "--large-max-leaves", "5", "--sweep-instances", "1",
                    "--thresholds", "0.1,0.3", "--falloffs", "0.02", "--max-leaves", "4", "--real-time-factor", "20"]),
    "simulator": (simulator.main, ["--runs", "2", "--real-time-factors", "0,5"],
                  ["--runs", "1", "--real-time-factors", "0"]),
    "scale": (scale.main, ["--window", "2.5"],
              ["--robots", "2,3", "--leaves", "10,20", "--fixed-leaves", "10", "--fixed-robots", "2", "--window", "1.0",
               "--warmup", "0.3"]),
}


def load(out_dir: Path, name: str) -> dict | None:
    path = out_dir / f"{name}.json"
    return json.loads(path.read_text()) if path.exists() else None


def _fmt(x: float | None, unit: str = "", digits: int = 1) -> str:
    return "-" if x is None else f"{x:.{digits}f}{unit}"


def summary_rows(out_dir: Path) -> list[list[str]]:
    rows: list[list[str]] = []
    lc = load(out_dir, "loop_cost")
    if lc:
        res = lc["results"]
        tea = [r for r in res if r["tree"] == "tea_time" and r["target_hz"] == 200]
        for r in tea:
            late = r.get("late_tick_share_max", 0.0)
            rows.append([f"loop: tea_time, {r['robots']} robots, 200 Hz",
                         f"{r['cpu_share_max'] * 100:.1f}% of a core (worst), {late * 100:.1f}% of ticks late",
                         "200 Hz at < 5% of a core per robot",
                         "yes" if r["cpu_share_max"] < 0.05 and late <= 0.01 else "no"])
        big = [r for r in res if r["nodes"] >= 1000 and r["robots"] == 8]
        for r in sorted(big, key=lambda r: r["target_hz"]):
            late = r.get("late_tick_share_max", 0.0)
            rows.append([f"loop: 1,000 nodes, 8 robots, target {r['target_hz']:g} Hz",
                         f"capacity {r.get('capacity_hz') or 0:.0f} Hz (p95 cycle), {late * 100:.1f}% of ticks late, "
                         f"{r['team_cpu_cores']:.2f} cores for the team, {r['step_cpu_ms_mean']:.1f} ms CPU per cycle",
                         ">= 20 Hz on half of 2 cores",
                         "yes" if (r.get("capacity_hz") or 0) >= 20 and late <= 0.01 and r["team_cpu_cores"] <= 1.0
                         else "no"])
        rss = [r["rss_mb_mean"] for r in res]
        if rss:
            rows.append(["memory per robot process (RSS)", f"{min(rss):.0f}-{max(rss):.0f} MB", "-", "-"])
    dl = load(out_dir, "decision_latency")
    if dl:
        for r in dl["results"]:
            s = r["after_a_predecessor_or_previous_step"]
            factor = r.get("real_time_factor", dl["params"].get("speed", 1.0))
            alloc = r.get("allocation", "lookahead")
            rows.append([f"decision latency: {r['robots']} robots, {alloc}, {r['rate_hz']:g} Hz loop, {factor:g}x real time",
                         f"median {_fmt(s['median_ms'], ' ms', 0)}, p95 {_fmt(s['p95_ms'], ' ms', 0)} "
                         f"({_fmt(s['p95_periods'], ' periods', 2)}; published: 400-450 ms mean)",
                         "p95 <= 1 loop period", "yes" if r["aim_met"] else "no"])
    tr = load(out_dir, "traffic")
    if tr:
        for r in tr["results"]:
            ours, paper = r["modes"]["changes"], r["modes"]["paper"]
            rows.append([f"peer traffic per robot: {r['case']}, {tr['params']['rate_hz']:g} Hz",
                         f"ours {ours['run']['bytes_sent_per_s'] / 1000:.1f} kB/s run, "
                         f"{ours['idle']['bytes_sent_per_s'] / 1000:.1f} kB/s idle; paper's scheme "
                         f"{paper['run']['bytes_sent_per_s'] / 1000:.1f} kB/s ({r['bytes_ratio_run']:.0f}x); "
                         f"same allocation: {'yes' if r['same_allocation'] else 'no'}",
                         ">= 10x fewer bytes, same allocations",
                         "yes" if r["bytes_ratio_run"] >= 10 and r["same_allocation"] else "no"])
    al = load(out_dir, "allocation")
    if al:
        summaries = al["results"].get("summaries") or {"small": al["results"]["summary"]}
        for name, s in summaries.items():
            paper = (f"; the paper's rule {s['ours_paper']['mean_ratio']:.2f} (worst {s['ours_paper']['worst_ratio']:.2f})"
                     if "ours_paper" in s else "")
            rows.append([f"allocation: makespan / optimum, {s['completed']} random instances ({name} set)",
                         f"ours {s['ours']['mean_ratio']:.2f} mean (worst {s['ours']['worst_ratio']:.2f}); from the "
                         f"first start {s['ours_net']['mean_ratio']:.2f} (worst {s['ours_net']['worst_ratio']:.2f}); "
                         f"replayed {s['ours_replayed']['mean_ratio']:.2f}{paper}; auction "
                         f"{s['auction']['mean_ratio']:.2f}; greedy {s['greedy']['mean_ratio']:.2f}",
                         "mean <= 1.10, worst <= 1.30",
                         "yes" if s["ours"]["mean_ratio"] <= 1.10 and s["ours"]["worst_ratio"] <= 1.30 else "no"])
    sim = load(out_dir, "simulator")
    if sim:
        for r in sim["results"]["rows"]:
            rows.append([f"simulator: tea-time demo, pybullet headless, vision {'on' if r['vision'] else 'off'}, "
                         f"sim rate {r['speed']}",
                         f"{r['wall_s']:.1f} s wall (median; roslaunch start to end), makespan {r['makespan_s']:.1f} s "
                         f"simulated, {r['makespan_per_wall']:.2f} simulated s of work per wall s",
                         "the whole demo in < 60 s of wall time", "yes" if r["wall_s"] < 60 else "no"])
    sc = load(out_dir, "scale")
    if sc:
        def order(axis: str, key: str) -> str:
            g = sc["results"]["growth"][axis][key]
            return f"{g['upper_order']} (slope {g['upper_slope']:.2f})"

        rows.append(["scale: CPU per step, largest three sizes",
                     f"ours {order('leaves', 'changes:step_cpu_ms')} in leaves, "
                     f"{order('robots', 'changes:step_cpu_ms')} in robots; paper's scheme "
                     f"{order('leaves', 'paper:step_cpu_ms')} in leaves", "-", "-"])
        rows.append(["scale: bytes sent per robot, largest three sizes",
                     f"ours {order('robots', 'changes:bytes_sent_per_s')} in robots, "
                     f"{order('leaves', 'changes:bytes_sent_per_s')} in leaves; paper's scheme "
                     f"{order('robots', 'paper:bytes_sent_per_s')} in robots, "
                     f"{order('leaves', 'paper:bytes_sent_per_s')} in leaves", "-", "-"])
        big = [p for p in sc["results"]["by_leaves"] if p["mode"] == "changes"]
        if big:
            top = max(big, key=lambda p: p["leaves"])
            rows.append([f"scale: thin leaves in the {top['leaves']}-leaf tree",
                         f"{top['thin_leaves']} of {top['leaves']} leaves get too little activation to cross the "
                         f"threshold while their AND siblings are open; the first crossing takes "
                         f"{top['cycles_to_cross_slowest']} cycles", "-", "-"])
    return rows


def write_summary(out_dir: Path, elapsed_s: float | None = None) -> Path:
    """summary.md: when, where and on what each benchmark ran, then the headline figures against their aims."""
    m = stamp()["machine"]
    runs = []
    for name in BENCHMARKS:
        doc = load(out_dir, name)
        if doc is not None:
            runs.append(f"`{name}` {doc['date']} (commit {doc['commit'][:10]}{', local changes' if doc['dirty'] else ''}, "
                        f"load average {doc['machine']['loadavg'][0]:.1f})")
    took = f"; the last `bench/run_all` took {elapsed_s / 60:.1f} min" if elapsed_s is not None else ""
    head = (f"On {m['nproc']} cores ({m['cpu_model']}), a machine shared with other jobs (the load average says "
            f"how busy){took}. Measured: " + "; ".join(runs) + ". Details and commands: docs/benchmarks.md.")
    text = "\n".join(["# Benchmark summary", "", head, "",
                      table(["figure", "measured", "aim", "met"], summary_rows(out_dir), markdown=True), ""])
    path = out_dir / "summary.md"
    path.write_text(text)
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench.run_all", description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="tiny sizes (seconds, for the smoke test)")
    parser.add_argument("--only", default="", help="comma-separated benchmarks to run (default all)")
    parser.add_argument("--out-dir", type=Path, default=RESULTS)
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
    names = [n for n in args.only.split(",") if n] or list(BENCHMARKS)
    unknown = [n for n in names if n not in BENCHMARKS]
    if unknown:
        parser.error(f"unknown benchmark(s) {', '.join(unknown)}; known: {', '.join(BENCHMARKS)}")
    started = time.monotonic()
    for i, name in enumerate(names, 1):
        run, full, quick = BENCHMARKS[name]
        print(f"== [{i}/{len(names)}] {name} ({time.monotonic() - started:.0f} s so far)", file=sys.stderr, flush=True)
        extra = ["--quiet"] if args.quiet else []
        code = run([*(quick if args.quick else full), "--out-dir", str(args.out_dir), *extra])
        if code:
            print(f"{name} failed with exit code {code}", file=sys.stderr)
            return code
    # The time is quoted only when this run measured everything (a partial run keeps the others' files).
    path = write_summary(args.out_dir, time.monotonic() - started if names == list(BENCHMARKS) else None)
    if not args.quiet:
        print(path.read_text())
    print(f"== done in {(time.monotonic() - started) / 60:.1f} min; wrote {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
