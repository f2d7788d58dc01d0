"""The table the objects stand on, as the vision node is told it, and the depth the empty scene shows.

The pipeline needs two facts about the scene besides the camera: where the table top is (regions are
only what stands on it; a region's height above it is a feature) and what the camera sees when nothing
is on it (the depth background). Both come from a :class:`TableTop`: the pose of the top's centre (z up;
the ROS node looks up the ``table`` TF frame) and its size (a parameter). The empty scene's depth is
then geometry, not a rendering: the table top inside its rectangle, the floor plane everywhere else.
(Whatever else the camera sees, the far robot or the table's legs, differs from it and is dropped by
the on-table test of every region.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from multi_robot_task_tree.camera import CameraIntrinsics
from multi_robot_task_tree.geometry import IDENTITY, Pose, rotation_matrix, to_frame
from multi_robot_task_tree.table import Table

NO_RETURN_M = 0.0  # depth where no surface is hit (a Kinect's "no reading")


@dataclass(frozen=True)
class TableTop:
    pose: Pose  # the top's centre in the world frame, z up
    size: tuple[float, float]  # full extents along the top's x and y (m)
    floor_z: float = 0.0  # the floor's height in the world frame

    @classmethod
    def of(cls, table: Table) -> TableTop:
        """A scenario's table (level, centred on the world's origin), as the pipeline is told it."""
        return cls(((0.0, 0.0, table.top_z), IDENTITY), table.size)

    @property
    def top_z(self) -> float:
        return float(self.pose[0][2])

    def local(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) world points in the table's frame: x, y on the top, z = height above it."""
        return to_frame(points, self.pose)

    def over_top(self, points: np.ndarray, margin: float, min_height: float, max_height: float) -> np.ndarray:
        """Which world points lie over the top (``margin`` beyond its edge counts), between the heights."""
        local = self.local(points)
        half_x, half_y = self.size[0] / 2 + margin, self.size[1] / 2 + margin
        return ((np.abs(local[:, 0]) <= half_x) & (np.abs(local[:, 1]) <= half_y)
                & (local[:, 2] >= min_height) & (local[:, 2] <= max_height))

    def empty_depth(self, intrinsics: CameraIntrinsics, optical_pose: Pose) -> np.ndarray:
        """(H, W) float32 depth (m along the optical axis) of the empty table and floor from this camera."""
        k = intrinsics
        v, u = np.mgrid[0:k.height, 0:k.width].astype(np.float64)
        rays = np.stack(((u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u)), axis=-1) @ rotation_matrix(
            optical_pose[1]).T  # world direction of each pixel's ray, scaled to unit optical depth
        origin = np.asarray(optical_pose[0], np.float64)
        depth = np.full((k.height, k.width), NO_RETURN_M, dtype=np.float64)
        normal = rotation_matrix(self.pose[1])[:, 2]
        along = rays @ normal
        with np.errstate(divide="ignore", invalid="ignore"):
            to_top = (np.asarray(self.pose[0]) - origin) @ normal / along
            to_floor = (self.floor_z - origin[2]) / rays[..., 2]
        floor = np.isfinite(to_floor) & (to_floor > 0)
        depth[floor] = to_floor[floor]
        hits = np.isfinite(to_top) & (to_top > 0)
        points = origin + rays[hits] * to_top[hits][:, None]
        local = self.local(points)
        inside = (np.abs(local[:, 0]) <= self.size[0] / 2) & (np.abs(local[:, 1]) <= self.size[1] / 2)
        rows, cols = np.nonzero(hits)
        depth[rows[inside], cols[inside]] = to_top[hits][inside]
        return depth.astype(np.float32)
