"""Start a team of bench robot processes on one case and gather what they measured.

The product's team launcher (:func:`multi_robot_task_tree.apps.team.launch`) starts the processes. At
most :data:`MAX_PROCESSES` run at once (the machine has 2 cores); a larger team shares them, several
robots to a process (see :mod:`bench.robot`). Each robot gets its own endpoint on loopback.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

from multi_robot_task_tree.analysis.timeline import check_executions, executions_from_dicts, makespan_of
from multi_robot_task_tree.apps.team import Member, launch
from multi_robot_task_tree.defaults import RUN
from multi_robot_task_tree.peers.transport import free_ports
from multi_robot_task_tree.robot.clocks import ScaledClock
from multi_robot_task_tree.tree.loader import parse_task

from .common import REPO

MAX_PROCESSES = 8
HOST = RUN.host


class TeamError(RuntimeError):
    """A bench robot process failed; the message carries the end of its stderr."""


def groups_of(names: list[str], max_processes: int) -> list[list[str]]:
    """Robots per process: one each up to ``max_processes``, then round-robin."""
    n = min(len(names), max_processes)
    return [names[i::n] for i in range(n)]


def run_team(case: dict, *, wall_loop_hz: float = RUN.loop_hz, traffic: str = RUN.traffic,
             real_time_factor: float = RUN.real_time_factor,
             mode: str = "window", warmup: float = 0.25, window: float = 3.0, idle: float = 2.0,
             timeout: float = RUN.timeout_s, threshold: float | None = None, falloff: float | None = None,
             max_processes: int = MAX_PROCESSES, profile: Path | None = None,
             profile_scope: str = "controller") -> dict:
    """Run ``case`` once; returns the processes' reports merged (see :func:`merge`).

    ``wall_loop_hz`` is the loop's target in cycles per *wall* second, as the figures report it: the robots
    run ``loop_hz = wall_loop_hz / real_time_factor`` cycles per simulated second on a clock
    ``real_time_factor`` times real time.
    """
    names = list(case["robots"])
    groups = groups_of(names, max_processes)
    ports = free_ports(len(names), HOST)
    team = ",".join(f"{name}@{HOST}:{port}" for name, port in zip(names, ports, strict=True))
    startup = 0.8 + 0.15 * len(groups)
    clock = ScaledClock(time.time() + startup, real_time_factor)
    with tempfile.TemporaryDirectory(prefix="mrtt_bench_") as tmp:
        case_file = Path(tmp, "case.json")
        case_file.write_text(json.dumps(case))
        members = []
        for i, group in enumerate(groups):
            cmd = [sys.executable, "-m", "bench.robot", "--case", str(case_file), "--robots", ",".join(group),
                   "--team", team, "--t0", repr(clock.t0), "--real-time-factor", str(real_time_factor),
                   "--loop-hz", repr(wall_loop_hz / real_time_factor), "--traffic", traffic, "--mode", mode, "--warmup", str(warmup),
                   "--window", str(window), "--idle", str(idle), "--timeout", str(timeout),
                   "--out", str(Path(tmp, f"p{i}.json"))]
            if threshold is not None:
                cmd += ["--threshold", str(threshold)]
            if falloff is not None:
                cmd += ["--falloff", str(falloff)]
            if profile is not None and i == 0:
                cmd += ["--profile", str(profile), "--profile-scope", profile_scope]
            members.append(Member(",".join(group), cmd, Path(tmp, f"p{i}.json"), stderr=Path(tmp, f"p{i}.err"),
                                  cwd=str(REPO)))
        launch(members, clock, startup + timeout + 15.0)
        reports = []
        for member in members:
            report = member.read_report()
            if member.proc.returncode != 0 or report is None:
                raise TeamError(f"bench robot process {member.name} exited with {member.proc.returncode}:\n"
                                f"{member.stderr_tail()}")
            reports.append(report)
    return merge(case, reports, real_time_factor=real_time_factor)


def merge(case: dict, reports: list[dict], real_time_factor: float) -> dict:
    """One document: per process (CPU, memory), per robot (cycles, steps, traffic), the merged timeline."""
    robots, executions = {}, []
    for report in reports:
        for name, robot in report["robot"].items():
            robots[name] = {**robot, "process": report["pid"], "process_robots": len(report["robots"])}
            executions.extend(robot["executions"])
    executions.sort(key=lambda e: (e["start"], e["robot"]))
    records = executions_from_dicts(executions)
    completed = all(robot["completed"] for robot in robots.values())
    tree = parse_task(case["task"])
    return {
        "case": case["name"], "nodes": len(tree.nodes), "leaves": len(tree.leaves),
        "real_time_factor": real_time_factor,
        "processes": [{k: r[k] for k in ("pid", "robots", "rss_kb", "peak_rss_kb", "phases", "completed_at_s")}
                      for r in reports],
        "robots": robots,
        "executions": [e.to_dict() for e in records],
        "makespan": makespan_of(records),
        "completed": completed,
        "violations": check_executions(tree, records, completed=completed),
    }


def robot_figures(run: dict, phase: str) -> dict[str, dict]:
    """Per robot, for one phase: cycles and ticks per second, late ticks, CPU share of a core, step CPU,
    traffic per second, memory.

    A process hosting k robots has its CPU split evenly among them (their steps are timed one by one).
    """
    by_pid = {p["pid"]: p for p in run["processes"]}
    out = {}
    for name, robot in run["robots"].items():
        process = by_pid[robot["process"]]
        figures = robot["phases"].get(phase)
        wall = process["phases"].get(phase, {}).get("wall_s", 0.0)
        if figures is None or wall <= 0:
            continue
        share = robot["process_robots"]
        out[name] = {
            "wall_s": wall,
            "rate_hz": figures["cycles"] / wall,  # cycles run per wall second (a sleeping robot runs few)
            "ticks_per_s": figures.get("ticks", 0) / wall,
            "late_tick_share": figures.get("late_ticks", 0) / figures["ticks"] if figures.get("ticks") else 0.0,
            "cpu_share": process["phases"][phase]["process_cpu_s"] / wall / share,
            "step_cpu_ms": None if figures["step_cpu_s"]["mean"] is None else figures["step_cpu_s"]["mean"] * 1e3,
            "step_cpu_p95_ms": None if figures["step_cpu_s"]["p95"] is None else figures["step_cpu_s"]["p95"] * 1e3,
            "step_wall_ms": None if figures["step_wall_s"]["mean"] is None else figures["step_wall_s"]["mean"] * 1e3,
            "max_gap_ms": None if figures["gap_s"]["max"] is None else figures["gap_s"]["max"] * 1e3,
            "gap_p95_ms": None if figures["gap_s"]["p95"] is None else figures["gap_s"]["p95"] * 1e3,
            "msgs_sent_per_s": figures["messages_sent"] / wall,
            "bytes_sent_per_s": figures["bytes_sent"] / wall,
            "msgs_received_per_s": figures["messages_received"] / wall,
            "bytes_received_per_s": figures["bytes_received"] / wall,
            "sent_by_type": figures["sent_by_type"],
            "rss_mb": (process["rss_kb"] or 0) / 1024 / share,
            "peak_rss_mb": (process["peak_rss_kb"] or 0) / 1024,
        }
    return out
