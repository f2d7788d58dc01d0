"""The team as the ROS system lays it out, read from the scenario: one place for what every node of a
launch must agree on.

The scenario lists the team, in an order that is the team's order everywhere. From it, for any number
of robots: each robot's namespace and its stand-in's URDF (``pr2_2`` is a PR2: ``sim/robots.py``), its
ZeroMQ port, which robot's head camera the vision node reads, and the topics a recorded run keeps.
Plain Python (no rospy): the robot launcher, the key node, the recorder, rviz's configuration and
``run_experiment`` all call it, so a team of three or sixteen is laid out the same way by each.

Per-robot names, to subscribe to any teammate (``robot_topic(robot, JOINT_STATES)`` is
``/pr2_2/joint_states``): every movable joint of its URDF, its working gripper's pose in ``world``,
its task tree's state and events.
"""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError
from ..peers.transport import Endpoint
from ..scenario import Scenario
from ..sim.robots import ROBOTS, model_for

FIRST_PORT = 5601  # the first robot's ZeroMQ port by default; each next robot one up

JOINT_STATES = "joint_states"  # sensor_msgs/JointState, from the sim
GRIPPER_POSE = "gripper_pose"  # geometry_msgs/PoseStamped, world frame, from the sim
TREE_STATE = "task_tree/state"  # multi_robot_task_tree/TreeState, from the robot node
TREE_EVENTS = "task_tree/events"  # multi_robot_task_tree/TaskEvent, from the robot node
ACTION = "pick_and_place"  # the sim's action server for this robot
HEAD_CAMERA = "head_camera"  # a robot with a camera: its Kinect's topics under /<robot>/head_camera

SIM_TOPICS = ("/sim/object_poses", "/sim/object_holders", "/sim/scene")
VISION_TOPICS = ("/vision/object_poses",)
IMAGE_TOPICS = ("rgb/image_raw", "depth/image_raw", "rgb/camera_info")  # under the camera's namespace


def robot_topic(robot: str, name: str) -> str:
    """``pr2_2``, ``joint_states`` -> ``/pr2_2/joint_states``: a name in the robot's namespace."""
    return f"/{robot}/{name}"


def stand_in_urdf(robot: str, file: str | None = None) -> Path:
    """The URDF of the robot's stand-in (``pr2``, ``pr2_2``, ``pr2_left``: ``urdf/pr2.urdf``)."""
    model = model_for(robot)
    if model is None:
        raise InputError(file, f"robots.{robot}",
                         f"unknown robot {robot!r}; the sim has {', '.join(ROBOTS)} (a second one: e.g. 'pr2_2')")
    return model.urdf_path


def has_camera(robot: str) -> bool:
    """The robot's stand-in has a head camera (the sim renders it; rviz draws its view)."""
    model = model_for(robot)
    return model is not None and model.camera_optical_frame is not None


def camera_robot(scenario: Scenario) -> str | None:
    """The first robot of the team whose stand-in has a head camera: the one the vision node reads."""
    return next((name for name in scenario.robot_names if has_camera(name)), None)


def parse_ports(text: str, count: int, path: str = "ports") -> list[int]:
    """One ZeroMQ port per robot, in the team's order: ``5601`` (the first; each next one up) or
    ``5601,5702,5650`` (one per robot)."""
    parts = [part.strip() for part in str(text).split(",") if part.strip()]
    if not parts or not all(part.isdigit() for part in parts):
        raise InputError(None, path, f"must be a port number or one per robot, comma-separated, got {text!r}")
    ports = [int(part) for part in parts]
    if len(ports) == 1:
        ports = [ports[0] + k for k in range(count)]
    if len(ports) != count:
        raise InputError(None, path, f"{len(ports)} ports for a team of {count} robots: give one per robot "
                                     f"or only the first")
    if len(set(ports)) != len(ports) or not all(1 <= port <= 65535 for port in ports):
        raise InputError(None, path, f"ports must be distinct and in 1..65535, got {text!r}")
    return ports


def team_endpoints(scenario: Scenario, host: str, ports: str | int = FIRST_PORT) -> list[Endpoint]:
    """Where each robot of the scenario listens, in the team's order (a plain team or the run's keys)."""
    numbers = parse_ports(str(ports), len(scenario.robots))
    try:
        return [Endpoint(name, host, port) for name, port in zip(scenario.robot_names, numbers, strict=True)]
    except InputError as err:
        raise InputError(None, "host", err.reason) from None


def team_spec(endpoints: list[Endpoint]) -> str:
    """``pr2@127.0.0.1:5601,baxter@127.0.0.1:5602``: the robot node's ``~team`` (``apps.assembly.parse_endpoints``)."""
    return ",".join(str(endpoint) for endpoint in endpoints)


def run_topics(robots: list[str], camera: str | None = None, images: bool = False) -> list[str]:
    """What a recorded run keeps, for any team: the clock, every robot's tree state and events, its
    gripper pose, joint states and action status and feedback, the sim's object poses and holders, the
    vision node's poses, and TF (the links' frames from robot_state_publisher, the objects' from the sim,
    the static ones) with the scene's markers (the table, the cameras' views), so that ``rosbag play``
    alone shows the run in rviz, arms moving. ``images``: also the head camera of ``camera`` and the
    vision node's annotated image (about 2 MB a frame)."""
    topics = ["/clock"]
    for name in (TREE_STATE, TREE_EVENTS, GRIPPER_POSE, JOINT_STATES, f"{ACTION}/status", f"{ACTION}/feedback"):
        topics += [robot_topic(robot, name) for robot in robots]
    topics += [*SIM_TOPICS, *VISION_TOPICS, "/tf", "/tf_static"]
    topics += [f"{robot_topic(robot, HEAD_CAMERA)}/frustum" for robot in robots if has_camera(robot)]
    if images and camera is not None:
        topics += [f"{robot_topic(camera, HEAD_CAMERA)}/{name}" for name in IMAGE_TOPICS]
        topics.append("/vision/detections")
    return topics
