"""The fault campaign: many randomised team runs under message loss, delay, duplication and reordering,
killed and restarted robots, partitions that heal and partitions that outlast the lease, a robot killed
right after a step, and hostile connections holding a team key (spoofing, handover attempts, a flood);
each run judged from its merged timeline.

``bench/fault_campaign`` runs it at full size; ``test/test_fault_campaign.py`` runs a short form. Each
run is a real ``run_kinematic`` (one OS process per robot, CURVE-authenticated ZeroMQ on loopback) with
the kinematic clock sped up. What is measured per run:

* completed: every robot alive at the end saw the root done;
* duplicates: leaves run successfully more than once, or by two robots at overlapping times;
* violations: any broken rule of the tree (analysis/timeline.py), duplicates included;
* lost steps: leaves some robot finished that a robot alive at the end does not know as done;
* recovery: for a kill, a restart or a partition, the run time from the fault (the kill, or the heal)
  to the next step started anywhere on the team;
* crashes: robots that died without being killed (no report);
* under a flood: the flooded robot's loop period (median and 99th percentile, wall milliseconds), to
  hold against the nominal :data:`NOMINAL_PERIOD_MS`.

The attackers are ``peers/flood.py`` processes started beside the robots with a key of the run's team
(a stolen key file): they target one robot's ROUTER for the whole run.
"""

from __future__ import annotations

import random
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path

from .defaults import RUN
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
    process: str | None = None  # "kill", "restart" or "kill_after_step"
    on_silence: str = RUN.on_silence
    attacks: Callable[[random.Random, list[str]], list[dict]] | None = None  # flood.py arguments per attacker
    sim: str = "kinematic"  # "pybullet": the two-robot demo through a real master (slow: a few runs only)
    max_runs: int | None = None  # at most this many runs, whatever the campaign's runs per case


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


def _partition_long(rng, robots, est):
    shuffled = robots[:]
    rng.shuffle(shuffled)
    cut = rng.randint(1, len(robots) - 1)
    start = STARTUP_S + rng.uniform(0.1, 0.3)
    # Longer than the lease (2 s of wall time): each side presumes the other gone and may take over.
    return {"partitions": [[shuffled[:cut], shuffled[cut:]]], "partition_start_s": round(start, 3),
            "partition_end_s": round(start + rng.uniform(2.5, 4.0), 3), "seed": rng.randrange(2**31)}


def _insider(rng, robots):
    """With one robot's key, at another robot's ROUTER: speak as a third robot under its routing id, and
    hold connections named after the key's robot (a handover attempt against its real link)."""
    key, target = rng.sample(robots, 2)
    others = [r for r in robots if r != key]
    name = rng.choice(others)  # with two robots: the target itself
    # Not a flood (that is the next case): a steady 200 messages per second.
    return [{"kind": "spoof", "as": key, "target": target, "name": name, "rate": 200},
            {"kind": "silent", "as": key, "target": target, "name": key}]


def _flood(rng, robots):
    """With one robot's key, 60 KB invalid frames from one connection at another robot, all run long."""
    key, target = rng.sample(robots, 2)
    return [{"kind": "junk", "as": key, "target": target, "size": 60_000}]


CASES = {
    "loss_20": FaultCase("loss_20", _loss),
    "delay_0_100ms": FaultCase("delay_0_100ms", _delay),
    "duplicate_reorder": FaultCase("duplicate_reorder", _duplicate_reorder),
    "kill_one": FaultCase("kill_one", process="kill"),
    "restart_one": FaultCase("restart_one", process="restart"),
    "partition_heals": FaultCase("partition_heals", _partition),
    "insider_spoof_handover": FaultCase("insider_spoof_handover", attacks=_insider),
    "flood": FaultCase("flood", attacks=_flood),
    "kill_after_step": FaultCase("kill_after_step", process="kill_after_step"),
    "partition_long": FaultCase("partition_long", _partition_long),
    "stray_goal": FaultCase("stray_goal", sim="pybullet", max_runs=5),
}
STRAY_TASK, STRAY_SCENARIO = "config/tasks/then.yaml", "config/scenarios/simple_1.yaml"
STRAY_OBJECTS = ("Left_Bread", "Lettuce", "Meat", "Right_Bread")
"""The stray-goal case's run: pr2 and baxter in pybullet; a stray client sends pr2's action server goals
while pr2 runs a step (ros/stray_goal.py)."""
NOMINAL_PERIOD_MS = 1000 / (RATE_HZ * SPEED)
"""The loop's wall-clock period: ``loop_hz`` counts cycles per simulated second."""
NEEDS_WORLD_CHECK = ("kill_after_step", "partition_long")
"""Cases whose 'no duplicate' rests on the world check (a robot looks at the object before it takes over
a step) seeing the other robots' work: from the messages alone a step whose 'done' died with its robot,
or one done on the far side of a long partition, looks open. In kinematic runs that needs one world
that all the team's robots move objects in."""
ATTACK_S = 30.0  # attackers outlast every run (they are killed when it ends)


def attackers(attacks: list[dict]) -> Callable:
    """A ``companions`` callback for ``run_kinematic``: one ``peers/flood.py`` process per attack."""

    def start(team_file, endpoints, t0) -> list[subprocess.Popen]:
        if team_file is None:
            raise ValueError("the campaign's attackers need a CURVE team (keys to steal)")
        procs = []
        for attack in attacks:
            cmd = [sys.executable, "-m", "multi_robot_task_tree.peers.flood", "--team-file", str(team_file),
                   "--target", attack["target"], "--as", attack["as"], "--kind", attack["kind"],
                   "--name", attack.get("name", ""), "--size", str(attack.get("size", 60_000)),
                   "--rate", str(attack.get("rate", 0)), "--seconds", str(ATTACK_S),
                   "--delay-s", str(max(0.0, t0 - time.time()))]
            procs.append(subprocess.Popen(cmd, stdout=subprocess.DEVNULL))
        return procs

    return start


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
    crashes: int = 0  # robots that died without being killed (no report)
    loop_period_ms: dict | None = None  # the flooded robot's loop period (median, p99, max), and the others' median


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


def stray_goals(robot: str, obj: str, count: int) -> Callable:
    """A ``companions`` callback for ``run_pybullet``: one ``ros/stray_goal.py`` process."""

    def start(env) -> list[subprocess.Popen]:
        cmd = [sys.executable, "-m", "multi_robot_task_tree.ros.stray_goal", "--robot", robot, "--object", obj,
               "--count", str(count)]
        return [subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)]

    return start


def run_stray_goal(case_name: str, seed: int) -> RunOutcome:
    """The two-robot demo in pybullet with stray goals to pr2's action server while it works."""
    from .experiment import run_pybullet  # ROS and pybullet are needed here only

    rng = random.Random(f"{case_name}:{seed}")
    root = Path(__file__).resolve().parents[2]
    count = rng.randint(1, 3)
    run = run_pybullet(str(root / STRAY_TASK), str(root / STRAY_SCENARIO), timeout=240.0,
                       companions=stray_goals("pr2", rng.choice(STRAY_OBJECTS), count))
    said = run.get("companions") or [{}]
    fault = {"stray_goals": said[0].get("sent", 0), "outcomes": said[0].get("outcomes", [])}
    # A node that died (the run monitor ending the launch on an incomplete run is not one).
    crashes = sum(1 for error in run.get("launch_errors", []) if "has died" in error and "run_monitor" not in error)
    return RunOutcome(case_name, seed, 2, len({e["behavior"] for e in run["executions"]}), run["completed"],
                      duplicates_of(run["executions"]), run["violations"], 0, None, run["makespan"], fault, crashes)


@dataclass
class FaultPlan:
    """What one run of a case goes through, drawn from the run's seed: link faults, a kill (and a
    restart), a kill right after a step, attackers; ``info`` is what the outcome records of it."""

    faults: dict | None = None
    kill: dict[str, float] | None = None
    restart: dict[str, float] | None = None
    kill_after_step: dict[str, int] | None = None
    attacks: list[dict] = field(default_factory=list)
    info: dict = field(default_factory=dict)

    @classmethod
    def draw(cls, case: FaultCase, rng: random.Random, robots: list[str], est: float) -> FaultPlan:
        """In a fixed order of draws (link faults, attacks, the victim, its kill and restart times), so
        a seed gives the same run whatever else changes."""
        faults = case.faults(rng, robots, est) if case.faults else None
        plan = cls(faults=faults, info=dict(faults or {}))
        plan.attacks = case.attacks(rng, robots) if case.attacks else []
        if plan.attacks:
            plan.info["attacks"] = plan.attacks
        if case.process == "kill_after_step":  # whichever robot finishes a step first (some do none)
            plan.kill_after_step = {"*": 1}
        elif case.process:
            victim = rng.choice(robots)
            plan.kill = {victim: round(rng.uniform(0.5, 0.8 * est), 2)}
            plan.info.update(victim=victim, kill_at=plan.kill[victim])
            if case.process == "restart":
                plan.restart = {victim: round(rng.uniform(1.0, 15.0), 2)}
                plan.info.update(restart_after=plan.restart[victim])
        return plan

    def fault_time(self, run: dict) -> float | None:
        """The run time of the fault recovery is measured from: the kill, or the partition's heal."""
        if self.kill_after_step:
            victim = next(iter(run["kill_delays_ms"]), None)
            fault_time = run["killed"].get(victim) if victim else None
            self.info.update(victim=victim, killed_at=fault_time, kill_delay_ms=run["kill_delays_ms"].get(victim))
            return fault_time
        if self.kill:
            return run["killed"].get(next(iter(self.kill)))
        if self.faults and self.faults.get("partitions"):
            return (self.faults["partition_end_s"] - STARTUP_S) * SPEED
        return None


def run_one(case_name: str, seed: int) -> RunOutcome:
    """One randomised run of one fault case (picklable: runs in a worker process)."""
    case = CASES[case_name]
    if case.sim == "pybullet":
        return run_stray_goal(case_name, seed)
    rng = random.Random(f"{case_name}:{seed}")
    n_robots = rng.randint(2, 6)
    instance = random_case(rng, n_robots)
    n_leaves = instance["leaves"]
    robots = list(instance["robots"])
    est = STEP_S * n_leaves / n_robots + STEP_S  # a rough makespan, to place faults inside the run
    plan = FaultPlan.draw(case, rng, robots, est)
    with tempfile.TemporaryDirectory(prefix="mrtt_campaign_") as tmp:
        task_file, scenario_file = write_case(instance, Path(tmp))
        extra = {r: {"--on-silence": case.on_silence} for r in robots}
        run = run_kinematic(task_file, scenario_file, real_time_factor=SPEED, loop_hz=RATE_HZ, timeout=90.0,
                            faults=plan.faults, kill=plan.kill, restart=plan.restart, extra_args=extra,
                            kill_after_done=plan.kill_after_step,
                            companions=attackers(plan.attacks) if plan.attacks else None)
    executions = run["executions"]
    fault_time = plan.fault_time(run)
    recovery = None
    if fault_time is not None:
        later = [e["start"] for e in executions if e["start"] > fault_time]
        recovery = round(min(later) - fault_time, 3) if later else None
    crashes = sum(1 for name, stats in run["robot_stats"].items() if stats is None and name not in run["killed"])
    return RunOutcome(case_name, seed, n_robots, n_leaves, run["completed"], duplicates_of(executions),
                      run["violations"], lost_steps(run), recovery, run["makespan"], plan.info, crashes,
                      flooded_period(run, plan.attacks))


def flooded_period(run: dict, attacks: list[dict]) -> dict | None:
    """The flooded robot's loop period (median, p99, max), beside the median of the robots not flooded
    on the same loaded machine; None without a flood."""
    flooded = next((a["target"] for a in attacks if a["kind"] == "junk"), None)
    period = (run["robot_stats"].get(flooded) or {}).get("loop_period_ms") if flooded else None
    if not period:
        return period
    others = [stats["loop_period_ms"]["median"] for name, stats in run["robot_stats"].items()
              if name != flooded and stats and stats.get("loop_period_ms")]
    return {**period, "others_median": round(statistics.median(others), 2) if others else None}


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
            "crashes": sum(o.crashes for o in runs),
            "flood_period_ms": _flood_period(runs),
        })
    return rows


def _flood_period(runs: list[RunOutcome]) -> str | None:
    """The flooded robots' loop period over the runs: median of medians / worst p99, in ms."""
    periods = [o.loop_period_ms for o in runs if o.loop_period_ms]
    if not periods:
        return None
    others = [p["others_median"] for p in periods if p.get("others_median") is not None]
    return (f"{statistics.median(p['median'] for p in periods):.1f} / {max(p['p99'] for p in periods):.1f} "
            f"(others {statistics.median(others) if others else float('nan'):.1f}, nominal {NOMINAL_PERIOD_MS:.1f})")


def table(rows: list[dict]) -> str:
    head = ["case", "runs", "completed", "duplicates", "violations", "lost", "crashes", "median_recovery_s",
            "flood_period_ms"]
    lines = [" | ".join(head), " | ".join("---" for _ in head)]
    for row in rows:
        lines.append(" | ".join("-" if row[h] is None else str(row[h]) for h in head))
    return "\n".join(lines)


def run_campaign(runs_per_case: int, workers: int = 2, seed: int = 0, cases: list[str] | None = None,
                 progress: Callable[[RunOutcome, int, int], None] | None = None) -> list[RunOutcome]:
    jobs = [(case, seed * 100_000 + i) for case in (cases or list(CASES))
            for i in range(min(runs_per_case, CASES[case].max_runs or runs_per_case))]
    outcomes: list[RunOutcome] = []
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for outcome in pool.map(run_one, *zip(*jobs, strict=True)):
            outcomes.append(outcome)
            if progress:
                progress(outcome, len(outcomes), len(jobs))
    return outcomes


def outcome_dict(outcome: RunOutcome) -> dict:
    return asdict(outcome)
