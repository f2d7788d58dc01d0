"""The fault campaign: many randomised team runs under message loss, delay, duplication and reordering,
killed and restarted robots, and partitions that heal; each run judged from its merged timeline.

``bench/fault_campaign`` runs it at full size; ``test/test_fault_campaign.py`` runs a short form. Each
run is a real ``run_kinematic`` (one OS process per robot, CURVE-authenticated ZeroMQ on loopback) with
the kinematic clock sped up. What is measured per run:

* completed: every robot alive at the end saw the root done;
* duplicates: leaves run successfully more than once, or by two robots at overlapping times;
* violations: any broken rule of the tree (analysis/timeline.py), duplicates included;
* lost steps: leaves some robot finished that a robot alive at the end does not know as done;
* recovery: for a kill, a restart or a partition, the run time from the fault (the kill, or the heal)
  to the next step started anywhere on the team.
"""

from __future__ import annotations

import random
import statistics
import tempfile
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path

from .experiment import STARTUP_S, run_kinematic
from .instances import random_case, write_case

SPEED = 25.0  # simulated seconds per wall second
RATE_HZ = 50.0
STEP_S = 5.0  # a typical kinematic step in simulated seconds (0.1 m/s over ~0.4 m plus grasps)


@dataclass
class FaultCase:
    """One fault category: what the robots' links and processes go through."""

    name: str
    faults: Callable[[random.Random, list[str], float], dict] | None = None
    process: str | None = None  # "kill" or "restart"
    on_silence: str = "takeover"


def _loss(rng, robots, est):
    return {"drop": 0.2, "seed": rng.randrange(2**31)}


def _delay(rng, robots, est):
    return {"delay_s": 0.05, "jitter_s": 0.05, "seed": rng.randrange(2**31)}  # 0 to 100 ms


def _duplicate_reorder(rng, robots, est):
    return {"duplicate": 0.3, "jitter_s": 0.03, "seed": rng.randrange(2**31)}


def _partition(rng, robots, est):
    shuffled = robots[:]
    rng.shuffle(shuffled)
    cut = rng.randint(1, len(robots) - 1)
    start = STARTUP_S + rng.uniform(0.3, max(0.4, 0.5 * est / SPEED))
    # Healing within the lease (2 s): no robot is presumed gone, so nothing may be duplicated.
    return {"partitions": [[shuffled[:cut], shuffled[cut:]]], "partition_start_s": round(start, 3),
            "partition_end_s": round(start + rng.uniform(0.3, 1.5), 3), "seed": rng.randrange(2**31)}


CASES = {
    "loss_20": FaultCase("loss_20", _loss),
    "delay_0_100ms": FaultCase("delay_0_100ms", _delay),
    "duplicate_reorder": FaultCase("duplicate_reorder", _duplicate_reorder),
    "kill_one": FaultCase("kill_one", process="kill"),
    "restart_one": FaultCase("restart_one", process="restart"),
    "partition_heals": FaultCase("partition_heals", _partition),
}


@dataclass
class RunOutcome:
    case: str
    seed: int
    robots: int
    leaves: int
    completed: bool
    duplicates: int
    violations: list[str]
    lost: int
    recovery_s: float | None
    makespan: float
    fault: dict = field(default_factory=dict)


def duplicates_of(executions: list[dict]) -> int:
    """Leaves run successfully more than once, or attempted by two robots at overlapping times."""
    by_leaf: dict[str, list[dict]] = {}
    for e in executions:
        by_leaf.setdefault(e["behavior"], []).append(e)
    count = 0
    for runs in by_leaf.values():
        successes = [e for e in runs if e.get("outcome", "done") == "done"]
        overlap = any(a["robot"] != b["robot"] and a["start"] < (b["end"] or 1e18) and b["start"] < (a["end"] or 1e18)
                      for i, a in enumerate(runs) for b in runs[i + 1:])
        count += int(len(successes) > 1 or overlap)
    return count


def run_one(case_name: str, seed: int) -> RunOutcome:
    """One randomised run of one fault case (picklable: runs in a worker process)."""
    case = CASES[case_name]
    rng = random.Random(f"{case_name}:{seed}")
    n_robots = rng.randint(2, 6)
    instance = random_case(rng, n_robots)
    n_leaves = instance["leaves"]
    robots = list(instance["robots"])
    est = STEP_S * n_leaves / n_robots + STEP_S  # a rough makespan, to place faults inside the run
    faults = case.faults(rng, robots, est) if case.faults else None
    kill = restart = None
    fault_info: dict = dict(faults or {})
    if case.process:
        victim = rng.choice(robots)
        kill = {victim: round(rng.uniform(0.5, 0.8 * est), 2)}
        fault_info.update(victim=victim, kill_at=kill[victim])
        if case.process == "restart":
            restart = {victim: round(rng.uniform(1.0, 15.0), 2)}
            fault_info.update(restart_after=restart[victim])
    with tempfile.TemporaryDirectory(prefix="mrtt_campaign_") as tmp:
        task_file, scenario_file = write_case(instance, Path(tmp))
        extra = {r: {"--on-silence": case.on_silence} for r in robots}
        run = run_kinematic(task_file, scenario_file, real_time_factor=SPEED, loop_hz=RATE_HZ, timeout=90.0,
                            faults=faults, kill=kill, restart=restart, extra_args=extra)
    executions = run["executions"]
    fault_time = None
    if kill:
        fault_time = run["killed"].get(next(iter(kill)))
    elif faults and faults.get("partitions"):
        fault_time = (faults["partition_end_s"] - STARTUP_S) * SPEED
    recovery = None
    if fault_time is not None:
        later = [e["start"] for e in executions if e["start"] > fault_time]
        recovery = round(min(later) - fault_time, 3) if later else None
    return RunOutcome(case_name, seed, n_robots, n_leaves, run["completed"], duplicates_of(executions),
                      run["violations"], lost_steps(run), recovery, run["makespan"], fault_info)


def lost_steps(run: dict) -> int:
    """Leaves finished by some robot that a surviving robot does not know as done."""
    finished = {e["behavior"] for e in run["executions"] if e.get("outcome", "done") == "done" and e["end"] is not None}
    survivors = [name for name in run["robots"] if name not in run["killed"] or name in run["restarted"]]
    known: set[str] | None = None
    for name in survivors:
        stats = run.get("robot_done", {}).get(name)
        if stats is not None:
            known = set(stats) if known is None else known & set(stats)
    return 0 if known is None else len(finished - known)


def summarise(outcomes: list[RunOutcome]) -> list[dict]:
    rows = []
    for case in CASES:
        runs = [o for o in outcomes if o.case == case]
        if not runs:
            continue
        recoveries = [o.recovery_s for o in runs if o.recovery_s is not None]
        rows.append({
            "case": case,
            "runs": len(runs),
            "completed": sum(o.completed for o in runs),
            "duplicates": sum(o.duplicates for o in runs),
            "violations": sum(len(o.violations) for o in runs),
            "lost": sum(o.lost for o in runs),
            "median_recovery_s": round(statistics.median(recoveries), 2) if recoveries else None,
        })
    return rows


def table(rows: list[dict]) -> str:
    head = ["case", "runs", "completed", "duplicates", "violations", "lost", "median_recovery_s"]
    lines = [" | ".join(head), " | ".join("---" for _ in head)]
    for row in rows:
        lines.append(" | ".join("-" if row[h] is None else str(row[h]) for h in head))
    return "\n".join(lines)


def run_campaign(runs_per_case: int, workers: int = 2, seed: int = 0, cases: list[str] | None = None,
                 progress: Callable[[RunOutcome, int, int], None] | None = None) -> list[RunOutcome]:
    jobs = [(case, seed * 100_000 + i) for case in (cases or list(CASES)) for i in range(runs_per_case)]
    outcomes: list[RunOutcome] = []
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for outcome in pool.map(run_one, *zip(*jobs, strict=True)):
            outcomes.append(outcome)
            if progress:
                progress(outcome, len(outcomes), len(jobs))
    return outcomes


def outcome_dict(outcome: RunOutcome) -> dict:
    return asdict(outcome)
