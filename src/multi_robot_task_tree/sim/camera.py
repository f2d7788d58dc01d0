"""The PR2's simulated head Kinect: a pinhole camera rendered by pybullet from the ``head_camera`` link.

Kinect v1 figures: 640x480, about 57 deg horizontal field of view (so about 44 deg vertical), depth in
metres along the optical axis. pybullet's projection takes the *vertical* field of view and gives square
pixels, so fx == fy. The principal point, with pixel centres at integer coordinates (the ROS/OpenCV
convention), is where TinyRenderer actually draws the optical axis: (W / 2, H / 2 - 1), half a pixel
right of and below the image's centre ((W - 1) / 2, (H - 1) / 2). (Measured: with it, the depth a ray
through each pixel meets the table top at agrees with the rendered depth to 0.002 mm, at any image size
and camera roll; with the image's centre it is off by up to a millimetre, which the depth background
would see.)

Frames: the ``head_camera`` link has x along the optical axis and z up (a ROS ``camera_link``); the
optical frame (z forward, x right, y down, as ``sensor_msgs/CameraInfo`` assumes) is that frame turned
by :data:`LINK_TO_OPTICAL`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet as p

from multi_robot_task_tree.camera import CameraIntrinsics, pixels_to_world
from multi_robot_task_tree.geometry import Point, Pose, as_point
from multi_robot_task_tree.sim.geometry import absolute_pose

# optical frame in the camera link frame: optical z = link x, optical x = -link y, optical y = -link z
LINK_TO_OPTICAL: Pose = ((0.0, 0.0, 0.0), (-0.5, 0.5, -0.5, 0.5))


@dataclass
class CameraFrame:
    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32, metres along the optical axis; `far` where nothing was hit
    segmentation: np.ndarray  # (H, W) int32 body unique id per pixel (low 24 bits), -1 for background
    link_pose: Pose  # the head_camera link's world pose when rendered
    intrinsics: CameraIntrinsics

    @property
    def optical_pose(self) -> Pose:
        return absolute_pose(self.link_pose, LINK_TO_OPTICAL)


class HeadCamera:
    """Renders RGB, depth and segmentation from a camera link pose in any pybullet client."""

    def __init__(self, width: int = 640, height: int = 480, hfov_deg: float = 57.0,
                 near: float = 0.1, far: float = 5.0):
        self.width = width
        self.height = height
        self.hfov = math.radians(hfov_deg)
        self.near = near
        self.far = far
        self.vfov = 2.0 * math.atan(math.tan(self.hfov / 2.0) * height / width)
        self.projection = p.computeProjectionMatrixFOV(
            fov=math.degrees(self.vfov), aspect=width / height, nearVal=near, farVal=far
        )

    @property
    def intrinsics(self) -> CameraIntrinsics:
        fx = (self.width / 2.0) / math.tan(self.hfov / 2.0)
        fy = (self.height / 2.0) / math.tan(self.vfov / 2.0)
        return CameraIntrinsics(self.width, self.height, fx, fy, self.width / 2.0, self.height / 2.0 - 1.0)

    @staticmethod
    def view_matrix(link_pose: Pose) -> list[float]:
        """Look along the link's x axis, with its z axis up."""
        eye, orn = link_pose
        rot = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
        forward, up = rot[:, 0], rot[:, 2]
        target = np.array(eye) + forward
        return list(p.computeViewMatrix(eye, target.tolist(), up.tolist()))

    def render(self, client: int, link_pose: Pose, renderer: int = p.ER_TINY_RENDERER,
               light_direction: Point | None = None, segmentation: bool = True) -> CameraFrame:
        """One frame. Without ``segmentation`` (about 15% faster) the mask is all -1."""
        kwargs: dict[str, object] = {}
        if light_direction is not None:
            kwargs["lightDirection"] = list(light_direction)
        if not segmentation:
            kwargs["flags"] = p.ER_NO_SEGMENTATION_MASK
        _, _, rgba, depth_buffer, seg = p.getCameraImage(
            self.width,
            self.height,
            viewMatrix=self.view_matrix(link_pose),
            projectionMatrix=self.projection,
            renderer=renderer,
            physicsClientId=client,
            **kwargs,
        )
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(self.height, self.width, 4)[:, :, :3].copy()
        buffer = np.asarray(depth_buffer, dtype=np.float32).reshape(self.height, self.width)
        depth = (self.far * self.near / (self.far - (self.far - self.near) * buffer)).astype(np.float32)
        if segmentation:
            mask = np.asarray(seg, dtype=np.int32).reshape(self.height, self.width)
        else:
            mask = np.full((self.height, self.width), -1, dtype=np.int32)
        return CameraFrame(rgb, depth, mask, link_pose, self.intrinsics)

    def pixel_to_world(self, frame: CameraFrame, u: float, v: float, depth: float) -> Point:
        """World point seen at pixel (u, v) (column, row) at ``depth`` metres along the optical axis."""
        return as_point(pixels_to_world(np.array([u]), np.array([v]), np.array([depth]), frame.intrinsics,
                                        frame.optical_pose)[0])

