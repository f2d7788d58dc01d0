"""Executions from events: the one derivation of who did which step, when.

The run monitor, ``run_experiment``, ``analyze_bag`` and the fault campaign all build their execution
tables here, from the robots' own :class:`~multi_robot_task_tree.robot.events.Event` records (a journal,
the ROS events topic), so a table never re-infers from tree states what a robot already said it did.

Pairing: a robot's START opens an execution of its claim; the same robot's next DONE, FAILED or
INTERRUPTED of that claim closes it with that outcome. A START with no such end is ``running`` while
its robot may still be at work, and ``interrupted`` once the robot is known to have stopped: its own
END, or a later BEGIN of it (a restart: a new process does not carry on the old one's behaviour).
A teammate's PEER_GONE is not such proof: a robot presumed gone may only be cut off, and still working.

An arm can finish what its robot's process began: the sim's action server carries on a goal whose
client died, a kinematic motion runs to its end in the shared world. A START cut short so (interrupted,
or running) whose leaf a teammate later finds done in the world (its WORLD_DONE) is ``done``: nobody
else worked on it; its end is when the world was seen to show it (the arm finished by then), or the
robot's next START if that came first: an arm runs one motion at a time (the sim's action server and
the kinematic world refuse a new one while one runs), so it had finished before it began the next.

A robot killed just after its arm began may also take its START with it (the journal has it, the
topic's send queue died with the process). Its leaf, found done in the world, then has no attempt on
record at all; the world itself saw whose arm did it (the sim's ``picking`` list, read into
:class:`ArmMotion` records by :func:`arm_motions`), and that motion is the execution, from the world's
times. Without such a record (a kinematic run, an older bag) the leaf stays without an execution.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping

from ..robot.events import EXECUTION_ENDS, Event, EventKind
from .timeline import Execution, object_of

_OUTCOME = {EventKind.DONE: "done", EventKind.FAILED: "failed", EventKind.INTERRUPTED: "interrupted"}


@dataclasses.dataclass(frozen=True)
class ArmMotion:
    """A robot's arm at work on an object, as the world saw it: ``end`` None while still at work.

    Times are on the events' clock (the team clock, simulated seconds), as the sim stamps them.
    """

    robot: str
    object: str
    start: float
    end: float | None


def arm_motions(samples: Iterable[tuple[float, Mapping[str, str]]]) -> list[ArmMotion]:
    """Motions from time-ordered samples ``(time, {object: robot whose arm is on it})``.

    A motion runs from the first sample that shows the pair to the first that does not (the world's
    sampling: within one sample period of the truth). Samples need only be given when they change.
    """
    out: list[ArmMotion] = []
    since: dict[tuple[str, str], float] = {}
    for time, picking in samples:
        now = {(obj, robot) for obj, robot in picking.items()}
        for pair in [p for p in since if p not in now]:
            out.append(ArmMotion(pair[1], pair[0], since.pop(pair), time))
        for pair in now:
            since.setdefault(pair, time)
    out += [ArmMotion(robot, obj, start, None) for (obj, robot), start in since.items()]
    out.sort(key=lambda m: (m.start, m.robot))
    return out


def run_start_of(events: Iterable[Event]) -> float:
    """Time 0 of a run's tables: the team's earliest BEGIN (0.0 when no robot began)."""
    return min((e.time for e in events if e.kind is EventKind.BEGIN), default=0.0)


def executions_from_events(events: Iterable[Event], run_start: float | None = None,
                           motions: Iterable[ArmMotion] = ()) -> list[Execution]:
    """One :class:`Execution` per START, times relative to ``run_start`` (default: the earliest BEGIN).

    ``events`` may come from several robots and in any order; each robot's own events are taken in
    time order (ties keep their given order, which is the order the robot emitted them). ``motions``,
    on the events' clock, are what the world saw the arms do: they give an execution only to a leaf
    found done in the world that no START on record was for.
    """
    ordered = sorted(events, key=lambda e: e.time)
    start_at = run_start_of(ordered) if run_start is None else run_start
    by_robot: dict[str, list[Event]] = {}
    for event in ordered:
        by_robot.setdefault(event.robot, []).append(event)
    out: list[Execution] = []
    started: list[Event] = []  # the START of each execution in ``out``
    for robot, mine in by_robot.items():
        for i, event in enumerate(mine):
            if event.kind is not EventKind.START:
                continue
            outcome, end = "running", None
            for later in mine[i + 1:]:
                if later.kind in EXECUTION_ENDS and _same_attempt(event, later):
                    outcome, end = _OUTCOME[later.kind], later.time
                    break
                if later.kind in (EventKind.END, EventKind.BEGIN):
                    outcome, end = "interrupted", later.time  # the robot stopped, or a new process began
                    break
            label = event.label or event.node
            out.append(Execution(robot, label, object_of(label), event.time - start_at,
                                 None if end is None else end - start_at, outcome))
            started.append(event)
    motions = list(motions)
    for found in (e for e in ordered if e.kind is EventKind.WORLD_DONE):
        if not _finished_in_the_world(out, started, found, start_at, by_robot):
            _seen_by_the_world(out, started, found, start_at, motions)
    out.sort(key=lambda e: (e.start, e.robot))
    return out


def _finished_in_the_world(out: list[Execution], started: list[Event], found: Event, start_at: float,
                           by_robot: dict[str, list[Event]]) -> bool:
    """The latest attempt at ``found``'s leaf cut short before ``found`` becomes done, unless one is done.

    False when no attempt on record was at the leaf by then.
    """
    node, seen = found.node, found.time - start_at
    attempts = [i for i, start in enumerate(started) if start.node == node and out[i].start <= seen]
    if not attempts:
        return False
    if any(out[i].outcome == "done" for i in attempts):
        return True
    cut = [i for i in attempts if out[i].outcome in ("interrupted", "running")]
    if cut:
        last = max(cut, key=lambda i: out[i].start)
        start = started[last]
        next_start = min((e.time - start_at for e in by_robot[start.robot]
                          if e.kind is EventKind.START and e.time > start.time), default=seen)
        out[last] = dataclasses.replace(out[last], outcome="done", end=min(seen, next_start))
    return True


def _seen_by_the_world(out: list[Execution], started: list[Event], found: Event, start_at: float,
                       motions: list[ArmMotion]) -> None:
    """The world's last motion on ``found``'s object begun by then is its execution, if there is one.

    Its end is the world's (the arm's retreat may end after the leaf was seen done), or when the
    leaf was seen done if the record stops first.
    """
    label = found.label or found.node
    obj, seen = object_of(label), found.time - start_at
    begun = [m for m in motions if m.object == obj and m.start - start_at <= seen]
    if not begun:
        return
    motion = max(begun, key=lambda m: m.start)
    end = seen if motion.end is None else motion.end - start_at
    out.append(Execution(motion.robot, label, obj, motion.start - start_at, end, "done"))
    started.append(dataclasses.replace(found, robot=motion.robot, kind=EventKind.START, time=motion.start))


def _same_attempt(start: Event, end: Event) -> bool:
    if start.claim or end.claim:
        return start.claim == end.claim
    return start.node == end.node
