"""The camera as the pipeline knows it: pinhole intrinsics (CameraInfo's K) and poses as plain tuples.

Nothing here knows where the images come from: the sim's head Kinect, a bag, a real driver. Poses are
``((x, y, z), (qx, qy, qz, qw))``, quaternions in ROS and pybullet order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]
Pose = tuple[Vec3, Quat]


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics, pixel (u, v) = (column, row) with pixel centres at integer coordinates."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @property
    def matrix(self) -> np.ndarray:
        """The 3x3 K matrix (row-major), as in CameraInfo.K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


def rotation_matrix(q) -> np.ndarray:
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


def quat_multiply(a, b) -> Quat:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


def compose(parent: Pose, local: Pose) -> Pose:
    """``local`` (given in ``parent``'s frame) in the frame ``parent`` is given in."""
    p = np.asarray(parent[0], float) + rotation_matrix(parent[1]) @ np.asarray(local[0], float)
    return (float(p[0]), float(p[1]), float(p[2])), quat_multiply(parent[1], local[1])


def invert(pose: Pose) -> Pose:
    x, y, z, w = pose[1]
    inverse_q = (-x, -y, -z, w)
    p = -(rotation_matrix(inverse_q) @ np.asarray(pose[0], float))
    return (float(p[0]), float(p[1]), float(p[2])), inverse_q


def to_frame(points: np.ndarray, pose: Pose) -> np.ndarray:
    """(N, 3) points given in the frame ``pose`` is given in, expressed in the frame ``pose`` places."""
    return (np.asarray(points, np.float64) - np.asarray(pose[0], np.float64)) @ rotation_matrix(pose[1])
