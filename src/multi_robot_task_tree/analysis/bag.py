"""A run, reconstructed from its bag alone: executions, per-node timelines, the conversation, poses.

What the robot nodes publish is enough to judge a run without the task file or any log:

* ``/<robot>/task_tree/events`` (``TaskEvent``, as each happens) are the robots' own records of what
  they did and heard: claims, grants, denials, starts, ends, teammates' dones. The executions come
  from them, derived as everywhere else (``analysis/executions.py``), and they are the conversation
  the message sequence chart draws. A bag recorded before robots published events has none: its
  executions are then read from the tree states, as before, and the bag says so in a warning.
* ``/<robot>/task_tree/state`` (``TreeState``, once per update cycle) lists every node with its id,
  kind and label, so the tree is rebuilt from the first message, and gives each node's phase over
  time for the diagrams. (Without events, an *execution* is a maximal stretch of a robot's messages
  with ``running`` equal to one leaf id; it succeeded when the robot's own view later shows the leaf
  ``done`` with ``owner`` equal to the robot.)
* ``/<robot>/gripper_pose``, ``/sim/object_poses``, ``/vision/object_poses`` and
  ``/<robot>/pick_and_place/status`` are kept as time series for plots and cross-checks.
* ``/sim/object_holders`` says whose arm was at work on which object: the world's witness for a step
  whose robot died before its START was out (``analysis/executions.py``).

Times are simulated seconds from the run's start: the team's earliest BEGIN event (the run monitor's
time 0), or, in a bag without events, the first ``TreeState``. They come from ``header.stamp`` (the
time the robot computed the state or recorded the event); where the publisher left stamps at zero we
fall back to the bag's record times and say so.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace
from pathlib import Path

from multi_robot_task_tree.analysis import msgtypes
from multi_robot_task_tree.analysis.bagfile import BagFile, RawMessage, TopicSummary, open_bag
from multi_robot_task_tree.analysis.executions import arm_motions, executions_from_events
from multi_robot_task_tree.analysis.snapshot import NodePhase, TreeSnapshot, phase_of
from multi_robot_task_tree.analysis.timeline import (
    Execution,
    check_executions,
    makespan_of,
    summary,
)
from multi_robot_task_tree.errors import InputError
from multi_robot_task_tree.robot.events import Event, EventKind
from multi_robot_task_tree.tree.nodes import TaskTree

STATE_TOPIC = re.compile(r"^/(?P<robot>[A-Za-z0-9_]+)/task_tree/state$")
EVENTS_TOPIC = "/{robot}/task_tree/events"
GRIPPER_TOPIC = "/{robot}/gripper_pose"
STATUS_TOPIC = "/{robot}/pick_and_place/status"
OBJECT_POSE_TOPICS = {"sim": "/sim/object_poses", "vision": "/vision/object_poses"}
HOLDERS_TOPIC = "/sim/object_holders"
# what record_images adds: read only by the frames (analysis/frames.py), never held for the analysis
CAMERA_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CameraInfo", "tf2_msgs/msg/TFMessage")


def state_topic(robot: str) -> str:
    return f"/{robot}/task_tree/state"


@dataclass
class NodeTimeline:
    """One node on one robot over time: a sample per ``TreeState`` message."""

    robot: str
    node_id: str
    label: str
    kind: str
    times: list[float] = field(default_factory=list)
    levels: list[float] = field(default_factory=list)
    potentials: list[float] = field(default_factory=list)
    phases: list[NodePhase] = field(default_factory=list)

    def segments(self, until: float | None = None) -> list[tuple[float, float, NodePhase]]:
        """Runs of one phase as ``(start, end, phase)``; the last one lasts until ``until``."""
        out: list[tuple[float, float, NodePhase]] = []
        for t, phase in zip(self.times, self.phases, strict=True):
            if out and out[-1][2] is phase:
                continue
            if out:
                out[-1] = (out[-1][0], t, out[-1][2])
            out.append((t, t, phase))
        if out:
            last = self.times[-1] if until is None else max(until, self.times[-1])
            out[-1] = (out[-1][0], last, out[-1][2])
        return out


@dataclass
class BagRun:
    """Everything :func:`read_bag` recovered from one bag."""

    path: Path
    tree: TaskTree
    robots: list[str]
    t0: float  # absolute time (s) of the run's start; all other times are relative to it
    duration: float  # time of the last TreeState, relative
    executions: list[Execution]
    completed: bool  # the root was done on some robot's view
    completed_at: float | None
    timelines: dict[str, dict[str, NodeTimeline]]  # robot -> node id -> timeline
    state_messages: dict[str, int]  # robot -> TreeState messages it sent
    gripper: dict[str, list[tuple[float, float, float, float]]]  # robot -> (t, x, y, z)
    object_poses: dict[str, dict[str, list[tuple[float, float, float, float]]]]  # source -> obj -> (t,x,y,z)
    action_status: dict[str, list[tuple[float, str, int]]]  # robot -> (t, goal id, status code)
    topics: dict[str, TopicSummary]
    truncated: bool
    threshold: float  # the activation threshold the robots ran with (from their TreeState messages)
    warnings: list[str] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)  # every robot's, in time order, times relative to t0
    states: dict[str, list[tuple[float, TreeSnapshot]]] = field(default_factory=dict)  # robot -> (t, state)

    @property
    def name(self) -> str:
        return bag_stem(self.path)

    @property
    def makespan(self) -> float:
        return makespan_of(self.executions)

    def violations(self) -> list[str]:
        return check_executions(self.tree, self.executions, completed=self.completed)

    def summary(self) -> dict:
        return summary(self.executions, self.makespan, robots=self.robots)

    def to_json(self) -> dict:
        """``run_experiment``'s JSON (executions, makespan, violations) plus what the bag adds."""
        return {
            "bag": str(self.path),
            "robots": self.robots,
            "tree": self.tree.root.structure(),
            "executions": [e.to_dict() for e in sorted(self.executions, key=lambda e: e.start)],
            "makespan": self.makespan,
            "completed": self.completed,
            "completed_at": self.completed_at,
            "violations": self.violations(),
            "duration": self.duration,
            "state_messages": self.state_messages,
            "robot_time": self.summary()["robots"],
            "truncated": self.truncated,
            "warnings": self.warnings,
        }


def bag_stem(path: Path) -> str:
    """``runs/x.bag`` and ``runs/x.bag.active`` -> ``x``."""
    name = path.name
    for suffix in (".active", ".bag"):
        if name.endswith(suffix):
            name = name[: -len(suffix)]
    return name


def read_bag(path: str | Path) -> BagRun:
    """Read one bag into a :class:`BagRun`; InputError when it is not a bag or lacks tree states."""
    bag = open_bag(path, skip_types=CAMERA_TYPES)
    return analyse(bag)


def analyse(bag: BagFile) -> BagRun:
    """The run in an open bag: the tree states first (which robots, what tree, which clock), then the
    robots' events, the executions and timelines from them, and the side channels.

    Warnings keep the order in which the reading meets what it warns about.
    """
    reading = _Reading(bag)
    snapshots = reading.snapshots(reading.state_robots())
    robots = sorted(snapshots)
    reading.choose_clock(snapshots)
    events = reading.events(robots)
    reading.clock = replace(reading.clock, t0=_run_start(events, snapshots, reading.clock))
    events = [replace(e, time=e.time - reading.clock.t0) for e in events]
    tree, threshold = reading.one_tree(snapshots, robots)
    series: dict[str, list[tuple[float, TreeSnapshot]]] = {
        robot: sorted(((reading.clock.relative_to_stamp(raw, snap.stamp), snap) for raw, snap in items),
                      key=lambda x: x[0])
        for robot, items in snapshots.items()
    }
    executions, timelines, completed_at = reading.executions(events, series, tree)
    gripper, status, poses = reading.side_channels(robots)
    return BagRun(
        path=bag.path,
        tree=tree,
        robots=robots,
        t0=reading.clock.t0,
        duration=max(samples[-1][0] for samples in series.values()),
        executions=sorted(executions, key=lambda e: (e.start, e.robot)),
        completed=completed_at is not None,
        completed_at=completed_at,
        timelines=timelines,
        state_messages={robot: sum(1 for _ in bag.iter_topic(state_topic(robot))) for robot in robots},
        gripper=gripper,
        object_poses=poses,
        action_status=status,
        topics=reading.topics,
        truncated=bag.truncated,
        warnings=reading.warnings,
        threshold=threshold,
        events=events,
        states=series,
    )


Snapshots = dict[str, list[tuple[RawMessage, TreeSnapshot]]]
"""robot -> its TreeState messages, each with the record it came in."""
Track = list[tuple[float, float, float, float]]
"""(t, x, y, z) over time."""


@dataclass(frozen=True)
class _Clock:
    """How a bag's records are put on the run's clock.

    A message's time is its ``header.stamp`` (when the robot computed it) if every TreeState has one,
    else the bag's record time; ``t0`` is the run's start on that clock, 0 until it is known.
    """

    use_stamps: bool = True
    t0: float = 0.0

    def absolute(self, raw: RawMessage, stamp: float) -> float:
        return stamp if self.use_stamps and stamp > 0 else raw.time_ns * 1e-9

    def relative_to_stamp(self, raw: RawMessage, stamp: float) -> float:
        return self.absolute(raw, stamp) - self.t0

    def relative(self, raw: RawMessage, header: object) -> float:
        """A message with a ``std_msgs/Header``, in seconds from the run's start."""
        stamp = getattr(header, "stamp", None)
        sec = float(stamp.sec) + float(stamp.nanosec) * 1e-9 if stamp is not None else 0.0
        return self.relative_to_stamp(raw, sec)


def _run_start(events: list[Event], snapshots: Snapshots, clock: _Clock) -> float:
    """The team's earliest BEGIN (the run monitor's time 0), or without events the first TreeState."""
    begins = [e.time for e in events if e.kind is EventKind.BEGIN]
    if begins:
        return min(begins)
    return min(clock.absolute(raw, snap.stamp) for items in snapshots.values() for raw, snap in items)


class _Reading:
    """One pass over a bag, in named steps that share the bag, its topics, the clock and the warnings."""

    def __init__(self, bag: BagFile):
        self.bag = bag
        self.file = str(bag.path)
        self.topics = bag.topics()
        self.warnings = list(bag.warnings)
        self.clock = _Clock()

    def state_robots(self) -> list[str]:
        """The robots with a TreeState topic; InputError for one of another type, or for none."""
        topics = self.topics
        robots = sorted(m.group("robot") for t in topics if (m := STATE_TOPIC.match(t)))
        wrong_type = [r for r in robots if topics[state_topic(r)].msgtype != msgtypes.TREE_STATE]
        if wrong_type:
            raise InputError(
                self.file,
                state_topic(wrong_type[0]),
                f"has type {topics[state_topic(wrong_type[0])].msgtype}, expected {msgtypes.TREE_STATE}",
            )
        if not robots:
            raise InputError(
                self.file, "", f"no /<robot>/task_tree/state topic (TreeState); the bag has: "
                f"{self.bag.describe_topics()}"
            )
        return robots

    def snapshots(self, robots: list[str]) -> Snapshots:
        """Each robot's decodable TreeStates; a robot without any is left out, and said."""
        out: Snapshots = {}
        for robot in robots:
            items = self._robot_snapshots(robot)
            if items:
                out[robot] = items
            else:
                self.warnings.append(f"{self.file}: {state_topic(robot)}: no messages; robot {robot} left out")
        if not out:
            raise InputError(self.file, "", f"the TreeState topics hold no messages; the bag has: "
                             f"{self.bag.describe_topics()}")
        return out

    def _robot_snapshots(self, robot: str) -> list[tuple[RawMessage, TreeSnapshot]]:
        topic, items = state_topic(robot), []
        for raw in self.bag.iter_topic(topic):
            try:
                snap = TreeSnapshot.from_msg(self.bag.deserialize(raw), where=topic, name=bag_stem(self.bag.path),
                                             file=self.file)
            except InputError:
                raise
            except Exception as err:  # noqa: BLE001 - undecodable bytes: skip the message, say so
                self.warnings.append(f"{self.file}: {topic}: a message could not be decoded ({err}); skipped")
                continue
            if snap.robot and snap.robot != robot:
                self.warnings.append(f"{self.file}: {topic}: message names robot {snap.robot!r}, topic says {robot!r}")
            items.append((raw, snap))
        return items

    def choose_clock(self, snapshots: Snapshots) -> None:
        """Header stamps if every TreeState has one; else the record times, said."""
        use_stamps = all(snap.stamp > 0 for items in snapshots.values() for _, snap in items)
        if not use_stamps:
            self.warnings.append(f"{self.file}: some TreeState header stamps are zero; using the bag's record times")
        self.clock = _Clock(use_stamps)

    def events(self, robots: list[str]) -> list[Event]:
        return _events(self.bag, robots, self.topics, self.warnings, self.clock.absolute)

    def one_tree(self, snapshots: Snapshots, robots: list[str]) -> tuple[TaskTree, float]:
        """The tree every robot ran (InputError if they differ) and the first robot's threshold."""
        first = snapshots[robots[0]][0][1]
        for robot in robots[1:]:
            if snapshots[robot][0][1].structure() != first.structure():
                raise InputError(
                    self.file, state_topic(robot), f"its tree differs from {robots[0]}'s: the robots ran different tasks"
                )
        thresholds = sorted({snap.threshold for items in snapshots.values() for _, snap in items})
        if len(thresholds) > 1:
            self.warnings.append(f"{self.file}: the robots ran with different activation thresholds {thresholds}; "
                                 f"each robot's nodes are judged with its own")
        return first.tree, first.threshold

    def executions(self, events: list[Event], series: dict[str, list[tuple[float, TreeSnapshot]]],
                   tree: TaskTree) -> tuple[list[Execution], dict[str, dict[str, NodeTimeline]], float | None]:
        """The executions (from the events, else from the states), each robot's node timelines, and
        when the root was first seen done."""
        executions: list[Execution] = []
        if events:
            motions = arm_motions(_picking(self.bag, self.topics, self.warnings, self.clock.relative))
            executions = executions_from_events(events, run_start=0.0, motions=motions)
        else:
            self.warnings.append(f"{self.file}: no /<robot>/task_tree/events: executions are read from the tree "
                                 f"states (a bag recorded before the robots published their events)")
        timelines: dict[str, dict[str, NodeTimeline]] = {}
        completed_at: float | None = None
        for robot, samples in series.items():
            if not events:
                executions += executions_from_samples(robot, samples, tree)
            timelines[robot] = _timelines(robot, samples, tree)
            done_at = next((t for t, snap in samples if snap.tree.root.state.done or snap.tree.root.state.peer_done),
                           None)
            if done_at is not None:
                completed_at = done_at if completed_at is None else min(completed_at, done_at)
        return executions, timelines, completed_at

    def side_channels(self, robots: list[str]) -> tuple[dict[str, Track], dict[str, list[tuple[float, str, int]]],
                                                         dict[str, dict[str, Track]]]:
        """Gripper poses and action status per robot, object poses per source; unrecorded topics said."""
        gripper, status = {}, {}
        missing = []
        for robot in robots:
            topic = GRIPPER_TOPIC.format(robot=robot)
            if topic not in self.topics:
                missing.append(topic)
            gripper[robot] = [(self.clock.relative(raw, m.header), m.pose.position.x, m.pose.position.y,
                               m.pose.position.z) for raw, m in _decoded(self.bag, topic, self.warnings)]
            topic = STATUS_TOPIC.format(robot=robot)
            if topic not in self.topics:
                missing.append(topic)
            status[robot] = [(self.clock.relative(raw, m.header), s.goal_id.id, int(s.status))
                             for raw, m in _decoded(self.bag, topic, self.warnings) for s in m.status_list]
        poses = {}
        for source, topic in OBJECT_POSE_TOPICS.items():
            if topic not in self.topics:
                missing.append(topic)
            poses[source] = self._object_poses(topic)
        if missing:
            self.warnings.append(f"{self.file}: topics not recorded: {', '.join(missing)}")
        return gripper, status, poses

    def _object_poses(self, topic: str) -> dict[str, Track]:
        per_object: dict[str, Track] = {}
        for raw, m in _decoded(self.bag, topic, self.warnings):
            t = self.clock.relative(raw, m.header)
            for name, pose in zip(m.names, m.poses, strict=False):
                per_object.setdefault(name, []).append((t, pose.position.x, pose.position.y, pose.position.z))
        return per_object


def _events(bag: BagFile, robots: list[str], topics: dict[str, TopicSummary], warnings: list[str],
            when) -> list[Event]:
    """Every robot's events from its events topic, absolute times (by the same rule as the states), in
    time order; a bad record is skipped and said."""
    out: list[Event] = []
    for robot in robots:
        topic = EVENTS_TOPIC.format(robot=robot)
        if topic not in topics:
            continue
        for raw, m in _decoded(bag, topic, warnings):
            stamp = m.header.stamp
            seconds = when(raw, float(stamp.sec) + float(stamp.nanosec) * 1e-9)
            data = {"time": seconds, "robot": m.robot, "kind": m.kind,
                    "node": m.node, "label": m.label, "peer": m.peer, "claim": int(m.claim), "reason": m.reason}
            try:
                out.append(Event.from_dict(data, path=topic, file=str(bag.path)))
            except InputError as err:
                warnings.append(f"{err}; skipped")
    out.sort(key=lambda e: e.time)
    return out


def _picking(bag: BagFile, topics: dict[str, TopicSummary], warnings: list[str],
             rel) -> list[tuple[float, dict[str, str]]]:
    """The sim's picking list over time (``(t, {object: robot})``, times by ``rel``, as the other side
    channels'); none if not recorded (a bag from before it was)."""
    if HOLDERS_TOPIC not in topics:
        return []
    samples = []
    for raw, m in _decoded(bag, HOLDERS_TOPIC, warnings):
        samples.append((rel(raw, m.header), dict(zip(m.picked_objects, m.picking_robots, strict=False))))
    samples.sort(key=lambda sample: sample[0])
    return samples


def _decoded(bag: BagFile, topic: str, warnings: list[str]) -> list[tuple[RawMessage, object]]:
    out = []
    for raw in bag.iter_topic(topic):
        try:
            out.append((raw, bag.deserialize(raw)))
        except Exception as err:  # noqa: BLE001 - undecodable bytes: skip the message, say so
            warnings.append(f"{bag.path}: {topic}: a message could not be decoded ({err}); skipped")
    return out


def _runs_leaf(robot: str, snap: TreeSnapshot, leaf_id: str, use_running: bool) -> bool:
    if use_running:
        return snap.running == leaf_id
    node = snap.tree.by_id.get(leaf_id)
    return node is not None and node.state.active and node.state.owner == robot


def executions_from_samples(robot: str, samples: list[tuple[float, TreeSnapshot]], tree: TaskTree) -> list[Execution]:
    """Maximal stretches of samples in which the robot executes one leaf."""
    use_running = any(snap.running for _, snap in samples)
    out: list[Execution] = []
    for leaf in tree.leaves:
        start: float | None = None
        for i, (t, snap) in enumerate(samples):
            on = _runs_leaf(robot, snap, leaf.id, use_running)
            if on and start is None:
                start = t
            elif not on and start is not None:
                done = _succeeded(robot, samples, i, leaf.id)
                out.append(Execution(robot, leaf.label, leaf.obj, start, t, "done" if done else "failed"))
                start = None
        if start is not None:
            out.append(Execution(robot, leaf.label, leaf.obj, start, None, "running"))
    return out


def _succeeded(robot: str, samples: list[tuple[float, TreeSnapshot]], after: int, leaf_id: str) -> bool:
    """The robot's own view shows the leaf done by itself, before it starts on the leaf again."""
    for _, snap in samples[after:]:
        node = snap.tree.by_id.get(leaf_id)
        if node is not None and node.state.done and node.state.owner in (robot, ""):
            return True
        if snap.running == leaf_id:
            return False
    return False


def _timelines(robot: str, samples: list[tuple[float, TreeSnapshot]], tree: TaskTree) -> dict[str, NodeTimeline]:
    lines = {n.id: NodeTimeline(robot, n.id, n.label, n.kind) for n in tree.nodes}
    use_running = any(snap.running for _, snap in samples)
    for t, snap in samples:
        running_here = {
            leaf.id for leaf in tree.leaves if _runs_leaf(robot, snap, leaf.id, use_running)
        }
        for n in snap.tree.nodes:
            line = lines.get(n.id)
            if line is None:
                continue
            here = any(r == n.id or r.startswith(n.id + ".") for r in running_here)
            phase = phase_of(n.state, here, snap.threshold)
            line.times.append(t)
            line.levels.append(n.state.activation_level)
            line.potentials.append(n.state.activation_potential)
            line.phases.append(phase)
    return lines
