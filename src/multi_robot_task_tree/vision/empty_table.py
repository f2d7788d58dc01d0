"""The depth background of the empty table, learned from the table's geometry.

A camera that knows where the table is knows what it sees when nothing stands on it: the table top and
the floor (``TableTop.empty_depth``). Those depths are the frames MOG2 learns its background from (the
same frame several times: depth does not change with the light), so the model follows the camera
wherever it is and needs no look at a cleared table.
"""

from __future__ import annotations

from multi_robot_task_tree.camera import CameraIntrinsics
from multi_robot_task_tree.geometry import Pose
from multi_robot_task_tree.vision.background import BackgroundSettings, DepthBackground
from multi_robot_task_tree.vision.table import TableTop


def learn_empty_table(table: TableTop, intrinsics: CameraIntrinsics, optical_pose: Pose, frames: int = 4,
                      settings: BackgroundSettings | None = None) -> DepthBackground:
    """A depth background learned from ``frames`` copies of the empty table seen from ``optical_pose``."""
    background = DepthBackground(settings)
    depth = table.empty_depth(intrinsics, optical_pose)
    background.learn(depth for _ in range(frames))
    return background
