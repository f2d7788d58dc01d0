"""Executions from events: the one derivation of who did which step, when.

The run monitor, ``run_experiment``, ``analyze_bag`` and the fault campaign all build their execution
tables here, from the robots' own :class:`~multi_robot_task_tree.robot.events.Event` records (a journal,
the ROS events topic), so a table never re-infers from tree states what a robot already said it did.

Pairing: a robot's START opens an execution of its claim; the same robot's next DONE, FAILED or
INTERRUPTED of that claim closes it with that outcome. A START with no such end is ``running`` while
its robot may still be at work, and ``interrupted`` once the robot is known to have stopped: its own
END, or a later BEGIN of it (a restart: a new process does not carry on the old one's behaviour).
A teammate's PEER_GONE is not such proof: a robot presumed gone may only be cut off, and still working.
"""

from __future__ import annotations

from collections.abc import Iterable

from ..robot.events import EXECUTION_ENDS, Event, EventKind
from .timeline import Execution, object_of

_OUTCOME = {EventKind.DONE: "done", EventKind.FAILED: "failed", EventKind.INTERRUPTED: "interrupted"}


def run_start_of(events: Iterable[Event]) -> float:
    """Time 0 of a run's tables: the team's earliest BEGIN (0.0 when no robot began)."""
    return min((e.time for e in events if e.kind is EventKind.BEGIN), default=0.0)


def executions_from_events(events: Iterable[Event], run_start: float | None = None) -> list[Execution]:
    """One :class:`Execution` per START, times relative to ``run_start`` (default: the earliest BEGIN).

    ``events`` may come from several robots and in any order; each robot's own events are taken in
    time order (ties keep their given order, which is the order the robot emitted them).
    """
    ordered = sorted(events, key=lambda e: e.time)
    start_at = run_start_of(ordered) if run_start is None else run_start
    by_robot: dict[str, list[Event]] = {}
    for event in ordered:
        by_robot.setdefault(event.robot, []).append(event)
    out: list[Execution] = []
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
    out.sort(key=lambda e: (e.start, e.robot))
    return out


def _same_attempt(start: Event, end: Event) -> bool:
    if start.claim or end.claim:
        return start.claim == end.claim
    return start.node == end.node
