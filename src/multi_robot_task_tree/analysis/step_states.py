"""Where each step of the task stands on the team: waiting, held by a robot, running, done.

What rviz's markers and the live views show per object. It is read from what the robots publish: each
robot's latest tree state (which leaf it runs, which it owns, which are done) and, where a robot sends
them, its events (a claim not yet answered is "held" before any tree state says so; a lost claim or a
failed step makes it wait again). Plain data in, plain data out: no ROS.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from enum import StrEnum

from multi_robot_task_tree.analysis.snapshot import TreeSnapshot


class StepState(StrEnum):
    WAITING = "waiting"  # nobody has it yet
    HELD = "held"  # a robot holds it: claimed, granted, about to start
    RUNNING = "running"  # a robot executes it
    DONE = "done"  # done on the team
    NOT_NEEDED = "not needed"  # a goal above it is done without it (an OR's other branch)

    @property
    def text(self) -> str:
        return {StepState.WAITING: "waiting", StepState.HELD: "held by", StepState.RUNNING: "running on",
                StepState.DONE: "done by", StepState.NOT_NEEDED: "not needed"}[self]


# RGBA (0..1) per state, the timing diagram's palette (analysis/snapshot.py): rviz's markers and the
# annotated frames use them, so every picture of a run speaks one colour language
STATE_COLOURS = {
    StepState.WAITING: (0.90, 0.90, 0.90, 1.0),
    StepState.HELD: (0.62, 0.79, 0.88, 1.0),
    StepState.RUNNING: (0.17, 0.63, 0.17, 1.0),
    StepState.DONE: (0.30, 0.30, 0.30, 1.0),
    StepState.NOT_NEEDED: (0.90, 0.90, 0.90, 0.35),
}


@dataclass(frozen=True)
class StepStatus:
    node: str  # the leaf's id
    label: str  # "PickAndPlace(Cup)"
    state: StepState
    robot: str = ""  # who holds, runs or did it ("" while waiting, or when nobody says)

    @property
    def obj(self) -> str:
        cut = self.label.find("(")
        return self.label[cut + 1:-1] if cut > 0 and self.label.endswith(")") else self.label

    def describe(self) -> str:
        """``"Cup: running on pr2"``."""
        who = f" {self.robot}" if self.robot and self.state in (StepState.HELD, StepState.RUNNING, StepState.DONE) else ""
        return f"{self.obj}: {self.state.text}{who}"


@dataclass(frozen=True)
class StepEvent:
    """The part of a robot's event that says something about a step (see robot/events.py's kinds)."""

    robot: str
    kind: str  # claim, start, done, lost, failed, interrupted, peer_done, world_done
    node: str
    time: float = 0.0


# what one event makes of its step, for the robot that sent it
_EVENT_STATE = {"claim": StepState.HELD, "start": StepState.RUNNING, "done": StepState.DONE,
                "world_done": StepState.DONE, "lost": StepState.WAITING, "failed": StepState.WAITING,
                "interrupted": StepState.WAITING}


def step_states(snapshots: Mapping[str, TreeSnapshot], events: Iterable[StepEvent] = ()) -> dict[str, StepStatus]:
    """Leaf id -> its status on the team, from each robot's latest snapshot and its events so far.

    Done wins over everything (anyone's view); then a robot running it (its own ``running``); then a
    robot holding it (its own claim, or the owner its tree state names). Events are applied in order on
    top of the leaves no snapshot yet shows taken or done: a claim is held from the moment it is sent.
    """
    leaves: dict[str, str] = {}
    for snap in snapshots.values():
        for leaf in snap.tree.leaves:
            leaves.setdefault(leaf.id, leaf.label)
    status: dict[str, StepStatus] = {i: StepStatus(i, label, StepState.WAITING) for i, label in leaves.items()}
    from_events = _states_from_events(events, leaves)
    for node_id, label in leaves.items():
        seen = _SeenInTrees.of(snapshots, node_id)
        if seen.done_by is not None:
            event = from_events.get(node_id)
            status[node_id] = StepStatus(node_id, label, StepState.DONE, seen.done_by or (
                event.robot if event and event.state is StepState.DONE else ""))
        elif seen.running_on is not None:
            status[node_id] = StepStatus(node_id, label, StepState.RUNNING, seen.running_on)
        elif node_id in from_events and from_events[node_id].state is not StepState.WAITING:
            status[node_id] = from_events[node_id]
        elif seen.held_by is not None:
            status[node_id] = StepStatus(node_id, label, StepState.HELD, seen.held_by)
        elif any(_goal_done(snapshots, ancestor) for ancestor in _ancestors(node_id)):
            status[node_id] = StepStatus(node_id, label, StepState.NOT_NEEDED)
    return status


def _states_from_events(events: Iterable[StepEvent], leaves: Mapping[str, str]) -> dict[str, StepStatus]:
    """Each leaf's status by its events alone, applied in order: done stays done, and one robot losing
    its claim does not free another robot's step."""
    from_events: dict[str, StepStatus] = {}
    for event in events:
        state = _EVENT_STATE.get(event.kind)
        if state is None or event.node not in leaves:
            continue
        current = from_events.get(event.node)
        if current is not None and current.state is StepState.DONE:
            continue
        if state is StepState.WAITING and current is not None and current.robot not in ("", event.robot):
            continue
        from_events[event.node] = StepStatus(event.node, leaves[event.node], state,
                                             "" if state is StepState.WAITING else event.robot)
    return from_events


@dataclass(frozen=True)
class _SeenInTrees:
    """What the robots' latest tree states say of one leaf (None: no robot says so)."""

    done_by: str | None = None  # "" when done on the team but nobody names the robot
    running_on: str | None = None
    held_by: str | None = None

    @classmethod
    def of(cls, snapshots: Mapping[str, TreeSnapshot], node_id: str) -> _SeenInTrees:
        """Robots in name order; a view of the leaf done here by its owner wins over a peer's report."""
        done_by = running_on = held_by = None
        for robot, snap in sorted(snapshots.items()):
            node = snap.tree.by_id.get(node_id)
            if node is None:
                continue
            n = node.state
            if n.done or n.peer_done:
                if done_by is None or (n.done and n.owner):
                    done_by = n.owner or (robot if n.done else "")
            if snap.running == node_id:
                running_on = robot
            if n.owner and (n.active or n.peer_active):
                held_by = n.owner
        return cls(done_by, running_on, held_by)


def _ancestors(node_id: str) -> list[str]:
    parts = node_id.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts))]


def _goal_done(snapshots: Mapping[str, TreeSnapshot], node_id: str) -> bool:
    return any((n := snap.tree.by_id.get(node_id)) is not None and (n.state.done or n.state.peer_done)
               for snap in snapshots.values())


def task_summary(statuses: Mapping[str, StepStatus]) -> str:
    """``"3 of 7 steps done; running: Cup (pr2), Meat (baxter)"``."""
    done = sum(1 for s in statuses.values() if s.state is StepState.DONE)
    running = [f"{s.obj} ({s.robot})" for s in statuses.values() if s.state is StepState.RUNNING]
    text = f"{done} of {len(statuses)} steps done"
    return text + (f"; running: {', '.join(running)}" if running else "")
