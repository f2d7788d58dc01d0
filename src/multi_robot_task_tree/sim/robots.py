"""The two robot stand-ins: which URDF, which joints make the right arm, where the grasp point is.

The world, the inverse kinematics and the reach check all need the same facts about a robot; they live
here once so that a new robot is one more entry in :data:`ROBOTS` (plus its URDF).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

from ..geometry import Point
from ..resources import package_file

URDF_DIR_ENV = "MRTT_URDF_DIR"


def urdf_dir() -> Path:
    """The package's ``urdf/`` directory (``$MRTT_URDF_DIR`` overrides)."""
    override = os.environ.get(URDF_DIR_ENV)
    if override:
        return Path(override)
    return package_file("urdf")


@dataclass(frozen=True)
class RobotModel:
    """Static description of one robot stand-in; joint and link names are those of its URDF."""

    name: str
    urdf: str
    arm_joints: tuple[str, ...]  # the right arm's 7 revolute joints, shoulder to wrist
    finger_joints: tuple[str, str]  # prismatic, 0 = closed, positive = open (each finger)
    tool_link: str  # grasp point, x axis along the approach direction
    rest_pose: tuple[float, ...]  # a comfortable elbow-up pose: IK null-space attractor
    finger_open: float = 0.05  # per finger, fully open: 10 cm between the fingers
    camera_link: str | None = None  # x along the optical axis, z up (pybullet renders from it)
    camera_optical_frame: str | None = None  # its child in the URDF: z forward, x right, y down (CameraInfo's)

    @property
    def urdf_path(self) -> Path:
        return urdf_dir() / self.urdf


PR2 = RobotModel(
    name="pr2",
    urdf="pr2.urdf",
    arm_joints=(
        "r_shoulder_pan_joint",
        "r_shoulder_lift_joint",
        "r_upper_arm_roll_joint",
        "r_elbow_flex_joint",
        "r_forearm_roll_joint",
        "r_wrist_flex_joint",
        "r_wrist_roll_joint",
    ),
    finger_joints=("r_gripper_l_finger_joint", "r_gripper_r_finger_joint"),
    tool_link="r_gripper_tool_frame",
    rest_pose=(0.0, -0.4, 0.0, 1.7, 0.0, 0.3, 0.0),
    camera_link="head_camera",
    camera_optical_frame="head_camera_optical_frame",
)

BAXTER = RobotModel(
    name="baxter",
    urdf="baxter.urdf",
    arm_joints=("right_s0", "right_s1", "right_e0", "right_e1", "right_w0", "right_w1", "right_w2"),
    finger_joints=("right_gripper_l_finger_joint", "right_gripper_r_finger_joint"),
    tool_link="right_gripper_tool",
    rest_pose=(0.35, -0.4, 0.0, 1.7, 0.0, 0.3, 0.0),
)

ROBOTS: dict[str, RobotModel] = {model.name: model for model in (PR2, BAXTER)}


def model_for(robot: str) -> RobotModel | None:
    """The stand-in for a robot name: ``pr2``, ``baxter``, or a second one of a kind (``pr2_2``, ``baxter_b``)."""
    if robot in ROBOTS:
        return ROBOTS[robot]
    kind, sep, _ = robot.partition("_")
    return ROBOTS.get(kind) if sep else None


def base_yaw(base: Point) -> float:
    """Robots face across the table, square to its edge: a base on the -x side faces +x, on +x faces -x.

    (A base beside the table, |y| > |x|, faces along y towards the centre line.)
    """
    x, y, _ = base
    if abs(x) >= abs(y):
        return 0.0 if x <= 0 else math.pi
    return math.pi / 2 if y < 0 else -math.pi / 2
