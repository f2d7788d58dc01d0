"""Points, orientations and poses: the one vocabulary every part of the package speaks about space.

A :data:`Point` is ``(x, y, z)`` in metres, in the scenario's world frame unless a name says otherwise
(the table top's centre at the origin's x, y; docs/api.md, "scenario.py"). It is also what a 3-D
offset, extent or direction is written as. A :data:`Quat` is ``(x, y, z, w)``, the order ROS messages and
pybullet both use, and a :data:`Pose` is a point with an orientation. They are plain tuples, so that
they go into JSON, ROS messages and pybullet calls as they are, and come back from them equal.

The pose arithmetic here is numpy's, with no simulator: the vision pipeline and the analysis of bags
share it. (The sim keeps pybullet's own transforms where they feed physics or run every physics step:
``sim/geometry.py``.)
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import TypeAlias

import numpy as np

Point: TypeAlias = tuple[float, float, float]
Quat: TypeAlias = tuple[float, float, float, float]
Pose: TypeAlias = tuple[Point, Quat]

IDENTITY: Quat = (0.0, 0.0, 0.0, 1.0)


def as_point(values: Iterable[float]) -> Point:
    """Three numbers (a list from a file, a numpy row, pybullet's tuple) as a :data:`Point` of floats."""
    x, y, z = (float(v) for v in values)
    return (x, y, z)


def horizontal_distance(a: Sequence[float], b: Sequence[float]) -> float:
    """Distance in the table's plane (x, y), heights ignored: how far apart two things stand."""
    return math.hypot(a[0] - b[0], a[1] - b[1])


def rotation_matrix(q: Sequence[float]) -> np.ndarray:
    """3x3 rotation of a quaternion ``(x, y, z, w)`` (normalised first: poses read back from float32
    messages are a few ulps off unit length, which would skew the matrix)."""
    x, y, z, w = (float(v) for v in q)
    n = (x * x + y * y + z * z + w * w) ** 0.5
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def quat_multiply(a: Sequence[float], b: Sequence[float]) -> Quat:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


def compose(parent: Pose, local: Pose) -> Pose:
    """``local`` (given in ``parent``'s frame) in the frame ``parent`` is given in."""
    p = np.asarray(parent[0], float) + rotation_matrix(parent[1]) @ np.asarray(local[0], float)
    return as_point(p), quat_multiply(parent[1], local[1])


def invert(pose: Pose) -> Pose:
    x, y, z, w = pose[1]
    inverse_q = (-x, -y, -z, w)
    p = -(rotation_matrix(inverse_q) @ np.asarray(pose[0], float))
    return as_point(p), inverse_q


def to_frame(points: np.ndarray, pose: Pose) -> np.ndarray:
    """(N, 3) points given in the frame ``pose`` is given in, expressed in the frame ``pose`` places."""
    return (np.asarray(points, np.float64) - np.asarray(pose[0], np.float64)) @ rotation_matrix(pose[1])
