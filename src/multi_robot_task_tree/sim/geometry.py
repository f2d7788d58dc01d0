"""The sim's pose helpers: pybullet's own transforms (where they feed physics, or run every physics step),
the grasp orientation and the motion's time scaling.

The types (:data:`~multi_robot_task_tree.geometry.Point`, ``Quat``, ``Pose``) and the numpy pose arithmetic are the
package's (``multi_robot_task_tree.geometry``); quaternions are x, y, z, w there and here.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import pybullet as p

from multi_robot_task_tree.geometry import Point, Pose, Quat, as_point


def top_down_quat(yaw: float) -> Quat:
    """Tool orientation for a grasp from above: tool x axis pointing down, tool y axis (the direction the
    fingers close along) at angle ``yaw`` in the horizontal plane.

    pybullet's Euler convention is R = Rz(a) Ry(pitch) Rx(roll); pitch 90 deg turns x onto -z and leaves
    y horizontal, and Rz(a) then turns y to the angle a + 90 deg: so a = yaw - 90 deg.
    """
    q = p.getQuaternionFromEuler((0.0, math.pi / 2, yaw - math.pi / 2))
    return (q[0], q[1], q[2], q[3])


def quat_angle(a: Sequence[float], b: Sequence[float]) -> float:
    """Angle in radians of the rotation between two orientations."""
    dot = abs(sum(x * y for x, y in zip(a, b, strict=True)))
    return 2.0 * math.acos(min(1.0, dot))


def slerp(a: Sequence[float], b: Sequence[float], fraction: float) -> Quat:
    q = p.getQuaternionSlerp(a, b, fraction)
    return (q[0], q[1], q[2], q[3])


def lerp(a: Sequence[float], b: Sequence[float], fraction: float) -> Point:
    return as_point([x + (y - x) * fraction for x, y in zip(a, b, strict=True)])


def yaw_of(quat: Sequence[float]) -> float:
    return p.getEulerFromQuaternion(quat)[2]


def wrap_angle(angle: float) -> float:
    """Into (-pi, pi]."""
    return math.atan2(math.sin(angle), math.cos(angle))


def min_jerk(fraction: float) -> float:
    """Minimum-jerk time scaling: 0 -> 0, 1 -> 1, zero velocity and acceleration at both ends."""
    s = min(1.0, max(0.0, fraction))
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


def relative_pose(parent: Pose, child: Pose) -> Pose:
    """``child`` expressed in the frame of ``parent``."""
    inv_pos, inv_orn = p.invertTransform(parent[0], parent[1])
    pos, orn = p.multiplyTransforms(inv_pos, inv_orn, child[0], child[1])
    return as_point(pos), (orn[0], orn[1], orn[2], orn[3])


def absolute_pose(parent: Pose, local: Pose) -> Pose:
    """``local`` (given in ``parent``'s frame) in the frame ``parent`` is given in: the inverse of
    :func:`relative_pose`, as pybullet computes it.

    The same as :func:`multi_robot_task_tree.geometry.compose`, in one C call: a tenth of its time, which
    counts where it runs once per physics step (the held object's check in ``pick_and_place.py``).
    """
    pos, orn = p.multiplyTransforms(parent[0], parent[1], local[0], local[1])
    return as_point(pos), (orn[0], orn[1], orn[2], orn[3])
