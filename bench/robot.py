"""A bench robot process: the product's robot (:func:`~multi_robot_task_tree.apps.assembly.build_robot`)
over real ZeroMQ, measured from inside.

The same assembly, controller, transport, kinematic behaviour, potential, OR work estimate and clocks as
the kinematic robot process, plus a meter, and reading a case file (``bench/cases.py``: task, robots and
objects in one JSON) instead of a task and a scenario file, so trees of 1,000 nodes can run (a scenario
file holds at most 64 objects). What it measures, per *phase* of the run (cycle-aligned, so a phase
holds whole cycles):

* cycles run (the loop cycles at its rate only while it has something to decide, and otherwise sleeps
  until a message or a deadline), and of them the *ticks* (cycles the loop's period called for) and the
  late ticks (started more than a period after they were due: the loop could not keep its rate);
* the CPU time of each cycle (``time.thread_time``: the cycle's own work, whatever else the machine
  does) and its wall time;
* the process's CPU time (``time.process_time``: every thread, ZeroMQ's I/O threads included, plus its
  child processes', the transport's receive process among them, from ``/proc``; and the
  message handling ``Controller.run`` does between cycles);
* messages and bytes sent and received (the transport's counters);
* at the end, the resident memory (``VmRSS``, peak ``VmHWM``) of the process and its children.

Phases: ``--mode window`` runs ``warmup`` then ``window`` wall seconds from the common start ``--t0``;
``--mode complete`` runs until the task is complete (``run``), lets the team settle, then loops ``idle``
seconds more with nothing to do (``idle``).

One process may host several robots (``--robots a,b``) when a team is larger than the processes the
machine should run: each runs its own loop (``Controller.run``) in its own thread, as it would in its
own process.

    python -m bench.robot --case case.json --robots r0 --team r0@127.0.0.1:5601,r1@127.0.0.1:5602 \\
        --t0 1712345678.5 --loop-hz 100 --mode window --warmup 0.25 --window 3 --out r0.json
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import dataclasses
import json
import os
import signal
import sys
import threading
import time
from pathlib import Path

from multi_robot_task_tree.analysis.executions import executions_from_events
from multi_robot_task_tree.apps.assembly import Layout, Robot, build_robot, run_in_threads
from multi_robot_task_tree.apps.params import PROCESS, RobotConfig
from multi_robot_task_tree.behaviours.kinematic import KinematicExecutor
from multi_robot_task_tree.behaviours.kinematic_world import KinematicWorld
from multi_robot_task_tree.behaviours.motion import MotionModel, PickAndPlaceSteps
from multi_robot_task_tree.robot.clocks import ScaledClock
from multi_robot_task_tree.robot.controller import Controller
from multi_robot_task_tree.tree import activation
from multi_robot_task_tree.tree.loader import parse_task

SETTLE_S = 0.5  # after the task is complete, before the idle window: late 'done's and answers arrive


class StepMeter:
    """Times each cycle (``cycle_once``, what ``Controller.run`` calls) of one controller (CPU of its
    thread, and wall); optionally profiles it."""

    def __init__(self, controller: Controller, profiler: cProfile.Profile | None):
        self.controller = controller
        self.step_cpu: list[float] = []
        self.step_wall: list[float] = []
        self.step_start: list[float] = []
        self.profiler = profiler
        self._profiling = False
        step, handle = controller.cycle_once, controller.handle

        def timed_step() -> None:
            cpu, wall = time.thread_time(), time.perf_counter()
            self.step_start.append(wall)
            with self._profiled():
                step()
            self.step_cpu.append(time.thread_time() - cpu)
            self.step_wall.append(time.perf_counter() - wall)

        def profiled_handle(messages: list[dict]) -> None:
            with self._profiled():
                handle(messages)

        controller.cycle_once = timed_step  # the instance's loop calls these: the product's run, metered
        controller.handle = profiled_handle

    @contextlib.contextmanager
    def _profiled(self):
        """Profile the outermost call only (step() calls handle(): a nested disable would cut it short)."""
        outer = self.profiler is not None and not self._profiling
        if outer:
            self._profiling = True
            self.profiler.enable()
        try:
            yield
        finally:
            if outer:
                self.profiler.disable()
                self._profiling = False


def _transport_counts(stats) -> dict:
    return {"messages_sent": stats.messages_sent, "bytes_sent": stats.bytes_sent,
            "messages_received": stats.messages_received, "bytes_received": stats.bytes_received,
            "send_dropped": stats.send_dropped, "sent_by_type": dict(stats.sent_by_type)}


class Meter:
    """Per-phase figures of the robots hosted in this process."""

    def __init__(self, meters: list[StepMeter], transports: list):
        self.meters, self.transports = meters, transports
        self.lock = threading.Lock()  # robots in threads switch phases
        self.phase: str | None = None
        self.phases: dict[str, dict] = {}
        self.robot_phases: dict[str, dict[str, dict]] = {m.controller.robot: {} for m in meters}
        self._mark: dict = {}

    def switch(self, phase: str | None) -> None:
        """Close the current phase (if any) and open ``phase`` (None: just close)."""
        wall, cpu = time.perf_counter(), time.process_time() + children_cpu_s()
        if self.phase is not None:
            self.phases[self.phase] = {"wall_s": wall - self._mark["wall"], "process_cpu_s": cpu - self._mark["cpu"]}
            for m, t in zip(self.meters, self.transports, strict=True):
                c = m.controller
                before = self._mark[c.robot]
                now = _transport_counts(t.stats)
                by_type = {k: v - before["transport"]["sent_by_type"].get(k, 0) for k, v in now["sent_by_type"].items()}
                steps_cpu = m.step_cpu[before["steps"]:]
                steps_wall = m.step_wall[before["steps"]:]
                starts = m.step_start[before["steps"]:]
                self.robot_phases[c.robot][self.phase] = {
                    "cycles": c.cycle - before["cycles"],
                    "ticks": c.stats["ticks"] - before["ticks"],
                    "late_ticks": c.stats["late_ticks"] - before["late_ticks"],
                    "step_cpu_s": summary(steps_cpu),
                    "step_wall_s": summary(steps_wall),
                    "gap_s": summary([b - a for a, b in zip(starts, starts[1:], strict=False)]),
                    **{k: now[k] - before["transport"][k] for k in now if k != "sent_by_type"},
                    "sent_by_type": {k: v for k, v in by_type.items() if v},
                }
        self.phase = phase
        self._mark = {"wall": wall, "cpu": cpu}
        for m, t in zip(self.meters, self.transports, strict=True):
            self._mark[m.controller.robot] = {"cycles": m.controller.cycle, "ticks": m.controller.stats["ticks"],
                                              "late_ticks": m.controller.stats["late_ticks"], "steps": len(m.step_cpu),
                                              "transport": _transport_counts(t.stats)}


def summary(values: list[float]) -> dict:
    """n, sum, mean, median, 95th percentile and max of per-step times (seconds)."""
    data = sorted(values)
    if not data:
        return {"n": 0, "sum": 0.0, "mean": None, "p50": None, "p95": None, "max": None}

    def pick(q: float) -> float:
        return data[min(len(data) - 1, round((len(data) - 1) * q))]

    return {"n": len(data), "sum": sum(data), "mean": sum(data) / len(data), "p50": pick(0.5), "p95": pick(0.95),
            "max": data[-1]}


def leaf_census(controller: Controller) -> dict:
    """At the end: open leaves the tree allows now, and how many of them are over the threshold.

    Allowed but under the threshold means the activation reaching the leaf is too thin (e.g. split by
    wide AND nodes) for it ever to be taken.
    """
    tree, params = controller.tree, controller.params.activation
    open_allowed = [leaf for leaf in tree.leaves if not (leaf.state.peer_done or leaf.state.peer_active)
                    and activation.precondition(leaf)]
    levels = sorted(leaf.state.activation_level for leaf in open_allowed)
    return {"open_allowed_leaves": len(open_allowed),
            "over_threshold": sum(1 for x in levels if x > params.threshold),
            "min_level": levels[0] if levels else None, "max_level": levels[-1] if levels else None}


def _children() -> list[Path]:
    """/proc entries of this process's live children (the transports' receive processes)."""
    me, out = os.getpid(), []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1]) == me:
                    out.append(entry)
            except OSError:
                continue  # gone meanwhile
    return out


def children_cpu_s() -> float:
    """CPU seconds (user and system) of this process's live children."""
    total = 0
    for entry in _children():
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        total += int(fields[11]) + int(fields[12])  # utime, stime: fields 14 and 15 of stat
    return total / os.sysconf("SC_CLK_TCK")


def _status_kb(path: Path) -> dict[str, int]:
    out = {}
    try:
        for line in (path / "status").read_text().splitlines():
            key, _, value = line.partition(":")
            if key in ("VmRSS", "VmHWM"):
                out[key] = int(value.split()[0])
    except OSError:
        pass
    return out


def memory_kb() -> dict:
    """Resident memory of this process and its children (the receive processes), now and at peak."""
    parts = [_status_kb(Path("/proc/self")), *(_status_kb(c) for c in _children())]
    return {"rss_kb": sum(p.get("VmRSS", 0) for p in parts) or None,
            "peak_rss_kb": sum(p.get("VmHWM", 0) for p in parts) or None}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="bench.robot", description=__doc__.split("\n\n")[0])
    parser.add_argument("--case", required=True, help="case JSON: task, robots, objects (bench/cases.py)")
    parser.add_argument("--robots", required=True, help="the robots this process runs, comma-separated")
    parser.add_argument("--mode", choices=("window", "complete"), default="window")
    parser.add_argument("--warmup", type=float, default=0.25, help="window mode: seconds before the window")
    parser.add_argument("--window", type=float, default=3.0, help="window mode: seconds measured")
    parser.add_argument("--idle", type=float, default=2.0, help="complete mode: idle seconds measured")
    parser.add_argument("--profile", help="write cProfile statistics of this process's loop here")
    parser.add_argument("--profile-scope", choices=("controller", "loop"), default="controller",
                        help="controller: steps and message handling only; loop: the whole loop, waits included")
    parser.add_argument("--out", required=True, help="this process's report (JSON)")
    # The robot's own parameters, as the kinematic robot process takes them (the case replaces the
    # task and scenario files; --team lists every endpoint, on plain links).
    RobotConfig.add_arguments(parser, PROCESS, skip=("task", "scenario", "robot", "team_file", "key", "plain",
                                                     "journal", "out"))
    return parser


def build_robots(args: argparse.Namespace, case: dict) -> tuple[list[Robot], ScaledClock]:
    base = RobotConfig.from_args(argparse.Namespace(
        **vars(args), task=args.case, scenario=args.case, robot="-", plain=True), PROCESS)
    clock = ScaledClock(base.t0 or time.time(), base.real_time_factor)
    objects = {name: tuple(obj["position"]) for name, obj in case["objects"].items()}
    places = {name: tuple(obj["place"]) for name, obj in case["objects"].items()}
    # The robots of this process share one kinematic world (robots in other processes do not see it).
    world = KinematicWorld.for_points({n: tuple(r["gripper_start"]) for n, r in case["robots"].items()}, objects,
                                      clock.now, MotionModel.load(robot_speed=base.robot_speed), places,
                                      {n: tuple(r["base"]) for n, r in case["robots"].items() if "base" in r})
    # The look-ahead plans with the durations the world moves the robots by, as in the product's robots.
    steps = PickAndPlaceSteps(world.model, {n: (world.arm(n).base, world.arm(n).home) for n in case["robots"]},
                              objects, places)
    robots = []
    for name in filter(None, args.robots.split(",")):
        config = dataclasses.replace(base, robot=name)
        layout = Layout(objects, places, tuple(case["robots"][name]["gripper_start"]),
                        starts={r: tuple(spec["gripper_start"]) for r, spec in case["robots"].items()})
        executor = KinematicExecutor(name, world)
        tree = parse_task(case["task"], file=args.case)  # every robot its own copy, as on separate machines
        robots.append(build_robot(config, tree=tree, layout=layout, executor=executor, world=world,
                                  team_clock=clock, steps=steps))
    return robots, clock


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    case = json.loads(Path(args.case).read_text())
    robots, clock = build_robots(args, case)
    config = robots[0].config
    profiler = cProfile.Profile() if args.profile else None
    whole_loop = profiler is not None and args.profile_scope == "loop"
    meters = [StepMeter(r.controller, None if whole_loop else profiler) for r in robots]
    meter = Meter(meters, [r.link for r in robots])

    stop = {"signal": False}
    signal.signal(signal.SIGTERM, lambda *_: stop.update(signal=True))
    if len(robots) == 1:
        robots[0].wait_for_start(clock.t0, lambda: stop["signal"])
    else:
        _wait_all(robots, clock.t0, stop)

    start = time.monotonic()
    schedule = {"completed_at": None, "window_at": None}
    meter.switch("warmup" if args.mode == "window" else "run")

    def all_complete() -> bool:
        return all(r.controller.complete and not r.controller.busy for r in robots)

    def after_step(_robot: Robot) -> None:
        elapsed = time.monotonic() - start
        with meter.lock:
            if args.mode == "window":
                if meter.phase == "warmup" and elapsed >= args.warmup:
                    schedule["window_at"] = elapsed
                    meter.switch("window")
                return
            if meter.phase == "run" and all_complete():
                schedule["completed_at"] = elapsed
                meter.switch("settle")
            elif meter.phase == "settle" and elapsed >= schedule["completed_at"] + SETTLE_S:
                meter.switch("idle")

    def should_stop() -> bool:
        elapsed = time.monotonic() - start
        if stop["signal"] or elapsed > config.timeout:
            return True
        if args.mode == "window":
            # A full window for every robot, even one whose slow cycles opened it late.
            return meter.phase == "window" and elapsed >= schedule["window_at"] + args.window
        return meter.phase == "idle" and elapsed >= schedule["completed_at"] + SETTLE_S + args.idle

    if whole_loop:
        profiler.enable()
    run_in_threads(robots, should_stop, after_step)
    if whole_loop:
        profiler.disable()
    if profiler is not None:
        profiler.dump_stats(args.profile)
    meter.switch(None)

    out = {
        "robots": [r.name for r in robots],
        "pid": os.getpid(),
        **memory_kb(),
        "phases": meter.phases,
        "completed_at_s": schedule["completed_at"],
        "robot": {r.name: {"completed": r.controller.complete,
                           "executions": [e.to_dict() for e in executions_from_events(r.events, run_start=0.0)],
                           "stats": r.controller.stats, "cycles": r.controller.cycle,
                           "phases": meter.robot_phases[r.name], **leaf_census(r.controller)}
                  for r in robots},
    }
    for robot in robots:
        robot.close("complete" if robot.controller.complete else "stopped")
    Path(args.out).write_text(json.dumps(out))
    return 0


def _wait_all(robots: list[Robot], t0: float, stop: dict) -> None:
    """Until the common start, keep every hosted robot answering (each from its own thread; a ZeroMQ socket
    may move to another thread after a join, which is where its loop then runs)."""
    threads = [threading.Thread(target=r.wait_for_start, args=(t0, lambda: stop["signal"])) for r in robots]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()


if __name__ == "__main__":
    sys.exit(main())
