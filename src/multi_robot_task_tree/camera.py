"""The pinhole camera model: what a camera's images mean, whichever camera took them.

The sim's head Kinect (``sim/camera.py``) renders with these intrinsics, the ROS nodes send and read
them as ``sensor_msgs/CameraInfo``, and the vision pipeline (``vision/``) and the bag analysis take
pixels back to the world with them, so the model is written once, here. Pixel (u, v) is (column, row),
with pixel centres at integer coordinates (the ROS and OpenCV convention); depth is metres along the
optical axis; the optical frame has z forward, x right and y down, as CameraInfo assumes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from multi_robot_task_tree.geometry import Pose, rotation_matrix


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


def pixels_to_world(cols: np.ndarray, rows: np.ndarray, depth: np.ndarray, intrinsics: CameraIntrinsics,
                    optical_pose: Pose) -> np.ndarray:
    """(N, 3) world points of the pixels (column, row) at depth metres along the optical axis."""
    z = np.asarray(depth).astype(np.float64)
    optical = np.stack(((cols - intrinsics.cx) * z / intrinsics.fx, (rows - intrinsics.cy) * z / intrinsics.fy, z),
                       axis=1)
    return optical @ rotation_matrix(optical_pose[1]).T + np.asarray(optical_pose[0], dtype=np.float64)


def world_to_pixels(points: np.ndarray, intrinsics: CameraIntrinsics, optical_pose: Pose) -> np.ndarray:
    """(N, 2) pixel coordinates (column, row) of world points (the inverse of :func:`pixels_to_world`)."""
    optical = (np.asarray(points, dtype=np.float64) - np.asarray(optical_pose[0])) @ rotation_matrix(optical_pose[1])
    return np.stack((optical[:, 0] * intrinsics.fx / optical[:, 2] + intrinsics.cx,
                     optical[:, 1] * intrinsics.fy / optical[:, 2] + intrinsics.cy), axis=1)
