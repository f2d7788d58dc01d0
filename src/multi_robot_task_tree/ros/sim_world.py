"""The pybullet sim as a robot node sees it: the :class:`~multi_robot_task_tree.behaviours.world.World`
of pybullet mode, over ROS.

Ground truth from the sim node: object positions from ``/sim/object_poses`` and which gripper holds
what from ``/sim/object_holders`` (both published together, 20 times per simulated second), places from
the scenario. Reading never blocks the robot's loop: it answers from the latest messages. Before the
first message the world knows nothing (``object_position`` is None), so a check fails rather than
guesses (:meth:`SimWorldClient.wait_ready`).
"""

from __future__ import annotations

import threading
import time

import rospy

from ..geometry import Point
from ..msg import ObjectHolders, ObjectPoses
from ..tolerances import within_place_tolerance


class SimWorldClient:
    """The sim's objects, as last published (implements behaviours.world.World)."""

    def __init__(self, places: dict[str, Point], poses_topic: str = "/sim/object_poses",
                 holders_topic: str = "/sim/object_holders"):
        self.places = dict(places)
        self._lock = threading.Lock()
        self._positions: dict[str, Point] = {}
        self._holders: dict[str, str] = {}
        self._pickers: dict[str, str] = {}
        self._heard_holders = False
        self._subs = [rospy.Subscriber(poses_topic, ObjectPoses, self._on_poses, queue_size=1),
                      rospy.Subscriber(holders_topic, ObjectHolders, self._on_holders, queue_size=1)]

    def _on_poses(self, msg: ObjectPoses) -> None:
        positions = {name: (pose.position.x, pose.position.y, pose.position.z)
                     for name, pose in zip(msg.names, msg.poses, strict=False)}
        with self._lock:
            self._positions.update(positions)

    def _on_holders(self, msg: ObjectHolders) -> None:
        holders = dict(zip(msg.objects, msg.robots, strict=False))
        pickers = dict(zip(msg.picked_objects, msg.picking_robots, strict=False))
        with self._lock:
            self._holders, self._pickers, self._heard_holders = holders, pickers, True

    def ready(self) -> bool:
        with self._lock:
            return bool(self._positions) and self._heard_holders

    def wait_ready(self, timeout_s: float = 30.0) -> bool:
        """Wait (wall time) for the sim's first poses and holders."""
        deadline = time.monotonic() + timeout_s
        while not self.ready() and not rospy.is_shutdown() and time.monotonic() < deadline:
            time.sleep(0.02)
        return self.ready()

    # -- behaviours.world.World ---------------------------------------------------------------------------
    def object_position(self, name: str) -> Point | None:
        with self._lock:
            return self._positions.get(name)

    def held_by(self, name: str) -> str | None:
        with self._lock:
            return self._holders.get(name)

    def picking(self, name: str) -> str | None:
        with self._lock:
            return self._pickers.get(name) or self._holders.get(name)

    def at_place(self, name: str) -> bool:
        position, place = self.object_position(name), self.places.get(name)
        if position is None or place is None or self.held_by(name) is not None:
            return False
        return within_place_tolerance(position, place)
