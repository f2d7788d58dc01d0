"""A bench robot process: the product's :class:`Controller` over real ZeroMQ, measured from inside.

It is ``robot/standalone.py`` (same controller, transport, kinematic behaviour, potential, OR work
estimate and clocks)
plus a meter, and without the scenario file's 64-object limit, so trees of 1,000 nodes can run. What it
measures, per *phase* of the run (cycle-aligned, so a phase holds whole cycles):

* cycles, hence the achieved loop rate;
* the CPU time of each ``step()`` (``time.thread_time``: the cycle's own work, whatever else the machine
  does) and its wall time;
* the process's CPU time (``time.process_time``: every thread, ZeroMQ's I/O thread included, and the
  message handling ``Controller.run`` does between cycles);
* messages and bytes sent and received (the transport's counters);
* at the end, the process's resident memory (``VmRSS``, peak ``VmHWM``).

Phases: ``--mode window`` runs ``warmup`` then ``window`` wall seconds from the common start ``--t0``;
``--mode complete`` runs until the task is complete (``run``), lets the team settle, then loops ``idle``
seconds more with nothing to do (``idle``).

One process may host several robots (``--robots a,b``) when a team is larger than the processes the
machine should run: they are stepped one after the other in one loop (``Controller.run``'s loop, written
out for several controllers). With one robot the process runs ``Controller.run`` itself.

    python -m bench.robot --case case.json --robots r0 --team r0@127.0.0.1:5601,r1@127.0.0.1:5602 \\
        --t0 1712345678.5 --rate 100 --mode window --warmup 0.25 --window 3 --out r0.json
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import json
import math
import signal
import sys
import time
from pathlib import Path

import zmq

from multi_robot_task_tree.analysis.executions import executions_from_events
from multi_robot_task_tree.apps.kinematic_robot import parse_team
from multi_robot_task_tree.behaviours.base import carry_work, inverse_horizontal_distance
from multi_robot_task_tree.behaviours.kinematic import KinematicExecutor
from multi_robot_task_tree.behaviours.kinematic_world import KinematicWorld
from multi_robot_task_tree.behaviours.motion import MotionModel
from multi_robot_task_tree.peers.transport import PeerTransport
from multi_robot_task_tree.peers.wire import MAX_MESSAGE_BYTES
from multi_robot_task_tree.robot.clocks import ScaledClock
from multi_robot_task_tree.robot.controller import Controller, ControllerParams
from multi_robot_task_tree.tree import activation
from multi_robot_task_tree.tree.activation import ActivationParams
from multi_robot_task_tree.tree.loader import parse_task

SETTLE_S = 0.5  # after the task is complete, before the idle window: late 'done's and answers arrive
STATES_PER_MESSAGE = 400  # nodes per 'states' message, so each stays under the wire's 64 KiB limit


class ChunkedStates:
    """A link that splits the paper scheme's ``states`` message into parts under the wire limit.

    ``Controller`` sends every node in one ``states`` message, which is over 64 KiB for trees of more
    than about 600 nodes (``encode`` then raises). The published implementation sent one message per
    node anyway, so splitting keeps the scheme and its byte count honest.
    """

    def __init__(self, link: PeerTransport):
        self.link = link
        self.stats = link.stats

    def send(self, msg: dict, to: str | None = None) -> None:
        nodes = msg.get("nodes") if msg.get("type") == "states" else None
        if nodes is None or len(nodes) <= STATES_PER_MESSAGE:
            self.link.send(msg, to)
            return
        for i in range(0, len(nodes), STATES_PER_MESSAGE):
            self.link.send({**msg, "nodes": nodes[i:i + STATES_PER_MESSAGE]}, to)

    def poll(self, timeout_s: float = 0.0) -> list[dict]:
        return self.link.poll(timeout_s)


class MeasuredController(Controller):
    """The controller with each ``step()`` timed (CPU of this thread, and wall)."""

    step_cpu: list[float]
    step_wall: list[float]
    step_start: list[float]
    profiler: cProfile.Profile | None = None

    def step(self) -> None:
        cpu, wall = time.thread_time(), time.perf_counter()
        self.step_start.append(wall)
        with self._profiled():
            super().step()
        self.step_cpu.append(time.thread_time() - cpu)
        self.step_wall.append(time.perf_counter() - wall)

    def handle(self, messages: list[dict]) -> None:
        with self._profiled():
            super().handle(messages)

    @contextlib.contextmanager
    def _profiled(self):
        """Profile the outermost call only (step() calls handle(): a nested disable would cut it short)."""
        outer = self.profiler is not None and not getattr(self, "_profiling", False)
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

    def __init__(self, controllers: list[MeasuredController], transports: list[PeerTransport]):
        self.controllers, self.transports = controllers, transports
        self.phase: str | None = None
        self.phases: dict[str, dict] = {}
        self.robot_phases: dict[str, dict[str, dict]] = {c.robot: {} for c in controllers}
        self._mark: dict = {}

    def switch(self, phase: str | None) -> None:
        """Close the current phase (if any) and open ``phase`` (None: just close)."""
        wall, cpu = time.perf_counter(), time.process_time()
        if self.phase is not None:
            self.phases[self.phase] = {"wall_s": wall - self._mark["wall"], "process_cpu_s": cpu - self._mark["cpu"]}
            for c, t in zip(self.controllers, self.transports, strict=True):
                before = self._mark[c.robot]
                now = _transport_counts(t.stats)
                by_type = {k: v - before["transport"]["sent_by_type"].get(k, 0) for k, v in now["sent_by_type"].items()}
                steps_cpu = c.step_cpu[before["steps"]:]
                steps_wall = c.step_wall[before["steps"]:]
                starts = c.step_start[before["steps"]:]
                self.robot_phases[c.robot][self.phase] = {
                    "cycles": c.cycle - before["cycles"],
                    "step_cpu_s": summary(steps_cpu),
                    "step_wall_s": summary(steps_wall),
                    "gap_s": summary([b - a for a, b in zip(starts, starts[1:], strict=False)]),
                    **{k: now[k] - before["transport"][k] for k in now if k != "sent_by_type"},
                    "sent_by_type": {k: v for k, v in by_type.items() if v},
                }
        self.phase = phase
        self._mark = {"wall": wall, "cpu": cpu}
        for c, t in zip(self.controllers, self.transports, strict=True):
            self._mark[c.robot] = {"cycles": c.cycle, "steps": len(c.step_cpu), "transport": _transport_counts(t.stats)}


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


def memory_kb() -> dict:
    out = {}
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            key, _, value = line.partition(":")
            if key in ("VmRSS", "VmHWM"):
                out[key] = int(value.split()[0])
    except OSError:
        pass
    return {"rss_kb": out.get("VmRSS"), "peak_rss_kb": out.get("VmHWM")}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="bench.robot", description=__doc__.split("\n\n")[0])
    parser.add_argument("--case", required=True, help="case JSON: task, robots, objects (bench/cases.py)")
    parser.add_argument("--robots", required=True, help="the robots this process runs, comma-separated")
    parser.add_argument("--team", required=True, help="every robot's endpoint: name@host:port,...")
    parser.add_argument("--t0", type=float, required=True, help="common start, UNIX time")
    parser.add_argument("--speed", type=float, default=1.0, help="simulated seconds per wall second")
    parser.add_argument("--robot-speed", type=float, default=0.1, help="gripper speed, m/s")
    parser.add_argument("--rate", type=float, default=20.0, help="update-loop rate, Hz")
    parser.add_argument("--traffic", choices=("changes", "paper"), default="changes")
    parser.add_argument("--threshold", type=float, default=ActivationParams.threshold)
    parser.add_argument("--falloff", type=float, default=ActivationParams.falloff)
    parser.add_argument("--mode", choices=("window", "complete"), default="window")
    parser.add_argument("--warmup", type=float, default=0.25, help="window mode: seconds before the window")
    parser.add_argument("--window", type=float, default=3.0, help="window mode: seconds measured")
    parser.add_argument("--idle", type=float, default=2.0, help="complete mode: idle seconds measured")
    parser.add_argument("--timeout", type=float, default=120.0, help="wall seconds after t0 at most")
    parser.add_argument("--profile", help="write cProfile statistics of this process's loop here")
    parser.add_argument("--profile-scope", choices=("controller", "loop"), default="controller",
                        help="controller: steps and message handling only; loop: the whole loop, waits included")
    parser.add_argument("--out", required=True, help="this process's report (JSON)")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    case = json.loads(Path(args.case).read_text())
    tree_doc = case["task"]
    team = parse_team(args.team)
    names = [n for n in args.robots.split(",") if n]
    t0 = args.t0

    clock = ScaledClock(t0, args.speed)

    objects = {name: tuple(obj["position"]) for name, obj in case["objects"].items()}
    places = {name: tuple(obj["place"]) for name, obj in case["objects"].items()}
    params = ControllerParams(activation=ActivationParams(threshold=args.threshold, falloff=args.falloff),
                              loop_hz=args.rate, traffic=args.traffic)
    controllers: list[MeasuredController] = []
    transports: list[PeerTransport] = []
    # The robots of this process share one world (robots in other processes do not see it).
    world = KinematicWorld.for_points({n: tuple(r["gripper_start"]) for n, r in case["robots"].items()}, objects,
                                      clock.now, MotionModel.load(robot_speed=args.robot_speed), places,
                                      {n: tuple(r["base"]) for n, r in case["robots"].items() if "base" in r})
    for name in names:
        tree = parse_task(tree_doc, file=args.case)  # every robot its own copy, as on separate machines
        me = next(e for e in team if e.robot == name)
        transport = PeerTransport(me, [e for e in team if e.robot != name])
        executor = KinematicExecutor(name, world)
        controller = MeasuredController(
            name, tree, [e.robot for e in team], ChunkedStates(transport), executor,
            potential=lambda leaf, gripper, ex=executor: inverse_horizontal_distance(gripper, ex.object_position(leaf.obj)),
            place_of=lambda leaf: places[leaf.obj], params=params, team_clock=clock,
            work=lambda leaf: carry_work(objects[leaf.obj], places[leaf.obj]))
        controller.step_cpu, controller.step_wall, controller.step_start = [], [], []
        controller.events = []
        controller.on_event = controller.events.append
        controllers.append(controller)
        transports.append(transport)
    meter = Meter(controllers, transports)
    poller = zmq.Poller()
    for transport in transports:
        poller.register(transport._router, zmq.POLLIN)  # bench only: wait on every hosted robot's socket

    stop = {"signal": False}
    signal.signal(signal.SIGTERM, lambda *_: stop.update(signal=True))
    while time.time() < t0 and not stop["signal"]:
        for controller in controllers:
            controller.keep_alive(0.0)
        poller.poll(max(1, min(20, int((t0 - time.time()) * 1000))))

    start = time.monotonic()
    schedule = {"completed_at": None, "window_at": None}
    meter.switch("warmup" if args.mode == "window" else "run")

    def all_complete() -> bool:
        return all(c.complete and not c.busy for c in controllers)

    def after_step() -> None:
        elapsed = time.monotonic() - start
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
        if stop["signal"] or elapsed > args.timeout:
            return True
        if args.mode == "window":
            # A full window for every robot, even one whose slow cycles opened it late.
            return meter.phase == "window" and elapsed >= schedule["window_at"] + args.window
        return meter.phase == "idle" and elapsed >= schedule["completed_at"] + SETTLE_S + args.idle

    # Profile the controller's own work (steps and message handling), not the waits between cycles.
    profiler = cProfile.Profile() if args.profile else None
    whole_loop = profiler is not None and args.profile_scope == "loop"
    for controller in controllers:
        controller.profiler = None if whole_loop else profiler
    if whole_loop:
        profiler.enable()
    if len(controllers) == 1:
        controllers[0].run(should_stop, after_step)
    else:
        run_several(controllers, poller, should_stop, after_step)
    if whole_loop:
        profiler.disable()
    if profiler is not None:
        profiler.dump_stats(args.profile)
    meter.switch(None)

    report = {
        "robots": names,
        "pid": __import__("os").getpid(),
        **memory_kb(),
        "phases": meter.phases,
        "completed_at_s": schedule["completed_at"],
        "robot": {c.robot: {"completed": c.complete,
                            "executions": [e.to_dict() for e in executions_from_events(c.events, run_start=0.0)],
                            "stats": c.stats,
                            "cycles": c.cycle, "phases": meter.robot_phases[c.robot], **leaf_census(c)}
                  for c in controllers},
    }
    for transport in transports:
        transport.close()
    Path(args.out).write_text(json.dumps(report))
    return 0


def run_several(controllers: list[Controller], poller: zmq.Poller, should_stop, after_step) -> None:
    """``Controller.run`` for several robots in one process: step each, answer teammates between cycles."""
    for controller in controllers:
        controller.begin()
    period = 1.0 / controllers[0].params.loop_hz
    clock = controllers[0].wall_clock
    next_tick = clock()
    while not should_stop():
        for controller in controllers:
            controller.step()
        after_step()
        next_tick += period
        while (remaining := next_tick - clock()) > 0:
            poller.poll(max(1, math.ceil(remaining * 1000)))
            for controller in controllers:
                controller.handle(controller.link.poll(0.0))
        if clock() - next_tick > period:
            next_tick = clock()


assert STATES_PER_MESSAGE * 160 < MAX_MESSAGE_BYTES  # a node's status is about 110 bytes on the wire

if __name__ == "__main__":
    sys.exit(main())
