"""The task in rviz: markers for the objects, their places and where each step stands (a thin adapter).

Each object is drawn as its shape (from the object catalogue) in its TF frame ``object/<name>``,
coloured by its step's state (``analysis/step_states.py``): waiting, held by a robot, running, done (or
not needed: an OR's other branch), with a label naming the object, the state and the robot; each place
is a disc in ``place/<name>`` in the same colour; above the table a line sums up the task. Markers are
frame-locked, so rviz keeps them on their objects as TF moves.

Subscribes: /<robot>/task_tree/state (TreeState) and /<robot>/task_tree/events (TaskEvent: a claim shows
as held before any tree state says so) for each robot of ~robots; /sim/object_poses (only the names:
objects without a step are drawn too).
Publishes:  /task_markers (visualization_msgs/MarkerArray), at most ~rate times per wall second, when
something changed (and once a second regardless, for an rviz that joins late).
Parameters: ~scenario (the team; or ~robots, comma-separated), ~rate (default 4).
"""

from __future__ import annotations

import sys
import threading
import time

import rospy
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from ..analysis.snapshot import TreeSnapshot
from ..analysis.step_states import STATE_COLOURS, StepEvent, StepStatus, step_states, task_summary
from ..errors import InputError
from ..msg import ObjectPoses, TaskEvent, TreeState
from ..objects import OBJECTS, ObjectShape
from ..scenario import load_scenario
from . import frames
from .cli import init_node, start_node
from .team import TREE_EVENTS, TREE_STATE, robot_topic

NO_STEP = (0.75, 0.55, 0.85, 1.0)  # an object the task has no step for
PLACE_ALPHA = 0.45
LABEL_COLOUR = (1.0, 1.0, 1.0, 1.0)
LABEL_STEP = 0.04  # m between the three label heights


def _colour(rgba) -> ColorRGBA:
    return ColorRGBA(*rgba)


def _marker(ns: str, marker_id: int, frame: str, kind: int, stamp) -> Marker:
    m = Marker()
    m.header.frame_id, m.header.stamp = frame, stamp
    m.ns, m.id, m.type, m.action = ns, marker_id, kind, Marker.ADD
    m.pose.orientation.w = 1.0
    m.frame_locked = True
    return m


def object_markers(index: int, name: str, shape: ObjectShape, status: StepStatus | None, stamp) -> list[Marker]:
    """The object's parts in its state's colour, its label above it, its place's disc."""
    rgba = STATE_COLOURS[status.state] if status is not None else NO_STEP
    out = []
    for k, part in enumerate(shape.parts):
        kind = Marker.CUBE if part.geom == "box" else Marker.CYLINDER
        m = _marker("objects", 10 * index + k, frames.object_frame(name), kind, stamp)
        m.pose.position.x, m.pose.position.y, m.pose.position.z = part.offset
        m.scale.x, m.scale.y, m.scale.z = part.extents()
        m.color = _colour(rgba)
        out.append(m)
    label = _marker("labels", index, frames.object_frame(name), Marker.TEXT_VIEW_FACING, stamp)
    # neighbours stand 9 cm apart: labels at three heights, so that theirs do not print over each other
    label.pose.position.z = shape.half_height + 0.05 + LABEL_STEP * (index % 3)
    label.scale.z = 0.035
    label.color = _colour(LABEL_COLOUR)
    label.text = status.describe() if status is not None else f"{name}: no step"
    out.append(label)
    if status is not None:
        place = _marker("places", index, frames.place_frame(name), Marker.CYLINDER, stamp)
        x, y, _ = shape.size
        place.pose.position.z = -shape.half_height + 0.002  # the place frame is at the centre's height
        place.scale.x = place.scale.y = max(x, y) + 0.02
        place.scale.z = 0.003
        place.color = _colour((*rgba[:3], PLACE_ALPHA))
        out.append(place)
    return out


def task_markers(objects: list[str], statuses: dict[str, StepStatus], stamp) -> MarkerArray:
    by_object = {s.obj: s for s in statuses.values()}
    names = sorted(set(objects) | set(by_object))
    array = MarkerArray()
    for index, name in enumerate(names):
        shape = OBJECTS.get(name)
        if shape is not None:
            array.markers += object_markers(index, name, shape, by_object.get(name), stamp)
    summary = _marker("task", 0, frames.TABLE, Marker.TEXT_VIEW_FACING, stamp)
    summary.pose.position.z = 1.0  # over the robots' heads, clear of the arms
    summary.scale.z = 0.045
    summary.color = _colour(LABEL_COLOUR)
    summary.text = task_summary(statuses) if statuses else "no task state yet"
    array.markers.append(summary)
    return array


class TaskMarkers:
    def __init__(self, robots: list[str], rate: float):
        self._lock = threading.Lock()
        self.snapshots: dict[str, TreeSnapshot] = {}
        self.events: list[StepEvent] = []
        self.objects: set[str] = set()
        self.period = 1.0 / rate
        self.pub = rospy.Publisher("/task_markers", MarkerArray, queue_size=1, latch=True)
        self._subs = [rospy.Subscriber(robot_topic(robot, TREE_STATE), TreeState, self._on_state, robot,
                                      queue_size=1)
                      for robot in robots]
        self._subs += [rospy.Subscriber(robot_topic(robot, TREE_EVENTS), TaskEvent, self._on_event, queue_size=100)
                       for robot in robots]
        self._subs.append(rospy.Subscriber("/sim/object_poses", ObjectPoses, self._on_objects, queue_size=1))

    def _on_event(self, msg: TaskEvent) -> None:
        with self._lock:
            self.events.append(StepEvent(msg.robot, msg.kind, msg.node, msg.header.stamp.to_sec()))

    def _on_state(self, msg: TreeState, robot: str) -> None:
        try:
            snap = TreeSnapshot.from_msg(msg, where=robot_topic(robot, TREE_STATE))
        except InputError as err:
            rospy.logwarn_throttle(10.0, f"task_markers: {err}")
            return
        with self._lock:
            self.snapshots[robot] = snap

    def _on_objects(self, msg: ObjectPoses) -> None:
        with self._lock:
            self.objects.update(msg.names)

    def spin(self) -> None:
        shown, last = None, 0.0
        while not rospy.is_shutdown():
            with self._lock:
                snapshots, objects = dict(self.snapshots), sorted(self.objects)
                events = sorted(self.events, key=lambda e: e.time)
            statuses = step_states(snapshots, events)
            key = (tuple(objects), tuple(sorted((s.node, s.state, s.robot) for s in statuses.values())))
            if key != shown or time.monotonic() - last > 1.0:
                self.pub.publish(task_markers(objects, statuses, rospy.Time.now()))
                shown, last = key, time.monotonic()
            time.sleep(self.period)


def main(argv: list[str] | None = None) -> int:
    start_node("task_markers", __doc__, argv)
    init_node("task_markers")
    robots = [r.strip() for r in str(rospy.get_param("~robots", "")).split(",") if r.strip()]
    rate = float(rospy.get_param("~rate", 4.0))
    try:
        if not robots and rospy.has_param("~scenario"):
            robots = load_scenario(str(rospy.get_param("~scenario"))).robot_names
    except InputError as err:
        print(f"task_markers: error: {err}", file=sys.stderr)
        return 2
    if not robots or rate <= 0:
        print("task_markers: error: ~scenario or ~robots must name at least one robot and ~rate be > 0",
              file=sys.stderr)
        return 2
    TaskMarkers(robots, rate).spin()
    return 0
