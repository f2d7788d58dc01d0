"""What the pipeline sees: one camera frame, with its intrinsics, the optical frame's world pose and the
table it looks at.

A frame can come from the sim in the same process (``vision/synthetic/rendering.py`` makes them from a
render), from ROS camera topics and TF (``ros/vision_node.py``), or from a bag. Robots are kept out of
it in one of two ways, both a robot self-filter: ``self_mask``, the pixels known to show a robot (a renderer's
segmentation, for training and evaluation), or ``on_robot``, a test of 3-D points against the robots'
bodies (their URDF shapes placed by TF: ``self_filter.py``), which is what a real camera has. Object
identities are never read from a renderer.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from multi_robot_task_tree.camera import CameraIntrinsics
from multi_robot_task_tree.geometry import Pose
from multi_robot_task_tree.vision.table import TableTop

BodyTest = Callable[[np.ndarray], np.ndarray]  # (N, 3) world points -> (N,) bool: on a robot's body


@dataclass
class Frame:
    """One RGB-D frame. ``depth`` is metres along the optical axis (z forward, x right, y down)."""

    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32
    intrinsics: CameraIntrinsics
    optical_pose: Pose  # world pose of the optical frame
    table: TableTop
    self_mask: np.ndarray | None = None  # (H, W) bool: robot pixels to ignore
    on_robot: BodyTest | None = None  # or: which points lie on a robot (tested where it matters)
    stamp: float = 0.0  # seconds (sim or wall clock, whatever the source uses)

    def check(self) -> None:
        """Refuse a frame whose planes do not agree, before any stage indexes into it."""
        h, w = self.intrinsics.height, self.intrinsics.width
        if self.rgb.shape != (h, w, 3) or self.rgb.dtype != np.uint8:
            raise ValueError(f"rgb must be ({h}, {w}, 3) uint8, got {self.rgb.shape} {self.rgb.dtype}")
        if self.depth.shape != (h, w):
            raise ValueError(f"depth must be ({h}, {w}), got {self.depth.shape}")
        if self.self_mask is not None and self.self_mask.shape != (h, w):
            raise ValueError(f"self_mask must be ({h}, {w}), got {self.self_mask.shape}")


RenderFn = Callable[[], Frame]
