"""Plain tuples to ROS messages and back: the few conversions every adapter needs."""

from __future__ import annotations

from collections.abc import Sequence

import rospy
from geometry_msgs.msg import Pose

from ..msg import NodeState, TreeState
from ..tree.nodes import TaskTree, state_fields


def to_pose(position: Sequence[float], orientation: Sequence[float]) -> Pose:
    """``(x, y, z)`` and a quaternion ``(x, y, z, w)`` -> ``geometry_msgs/Pose`` (numpy floats accepted)."""
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in position)
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = (float(v) for v in orientation)
    return pose


def tree_state_msg(tree: TaskTree, *, robot: str, cycle: int, busy: bool, running: str, threshold: float,
                   stamp: rospy.Time) -> TreeState:
    """One robot's tree as a ``TreeState``: each node's id, label, kind and its ``NodeState`` field for
    field (the way back, for rospy and bag messages alike, is ``analysis.snapshot.TreeSnapshot.from_msg``)."""
    msg = TreeState(robot=robot, cycle=cycle, busy=busy, running=running, threshold=threshold)
    msg.header.stamp = stamp
    msg.nodes = [NodeState(id=node.id, label=node.label, kind=node.kind, **state_fields(node.state))
                 for node in tree.nodes]
    return msg
