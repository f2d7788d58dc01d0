"""Our message types for the ``rosbags`` library, so bags are read without ROS.

``rosbags`` knows the standard ROS 1 Noetic types (``std_msgs``, ``geometry_msgs``, ``actionlib_msgs``)
but not ours. We register ours from the ``.msg`` text: from the package's ``msg/`` folder when it sits
next to this module (a checkout or catkin workspace), otherwise from the copy embedded below, so the
analysis also works from a bare venv with only this Python package. A test keeps the copy equal to the
files.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from ..resources import find_package_dir

PACKAGE = "multi_robot_task_tree"
MESSAGE_NAMES = ("NodeState", "TreeState", "ObjectPoses", "ObjectHolders", "Detection", "TaskEvent")

# Field lines of msg/*.msg (comments dropped); used only where the .msg files cannot be found.
EMBEDDED_MSGS: dict[str, str] = {
    "NodeState": """\
string id
string label
string kind
float64 activation_level
float64 activation_potential
bool active
bool done
bool peer_active
bool peer_done
string owner
""",
    "TreeState": """\
std_msgs/Header header
string robot
uint64 cycle
bool busy
string running
float64 threshold
NodeState[] nodes
""",
    "ObjectPoses": """\
std_msgs/Header header
string[] names
geometry_msgs/Pose[] poses
""",
    "ObjectHolders": """\
std_msgs/Header header
string[] objects
string[] robots
string[] picked_objects
string[] picking_robots
""",
    "Detection": """\
string name
geometry_msgs/PoseStamped pose
float64 confidence
""",
    "TaskEvent": """\
std_msgs/Header header
string robot
string kind
string node
string label
string peer
uint64 claim
string reason
""",
}

TREE_STATE = f"{PACKAGE}/msg/TreeState"
TASK_EVENT = f"{PACKAGE}/msg/TaskEvent"
NODE_STATE = f"{PACKAGE}/msg/NodeState"
OBJECT_POSES = f"{PACKAGE}/msg/ObjectPoses"
OBJECT_HOLDERS = f"{PACKAGE}/msg/ObjectHolders"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
GOAL_STATUS_ARRAY = "actionlib_msgs/msg/GoalStatusArray"


def msg_dir() -> Path | None:
    """The package's ``msg/`` folder, where the package's files can be found (see resources.py)."""
    package = find_package_dir()
    candidate = package / "msg" if package is not None else None
    if candidate is not None and all((candidate / f"{name}.msg").is_file() for name in MESSAGE_NAMES):
        return candidate
    return None


def message_texts() -> dict[str, str]:
    """Message name -> ``.msg`` text, from the files when present, else the embedded copy."""
    folder = msg_dir()
    if folder is None:
        return dict(EMBEDDED_MSGS)
    return {name: (folder / f"{name}.msg").read_text() for name in MESSAGE_NAMES}


def our_types(texts: dict[str, str] | None = None) -> dict:
    """``rosbags`` type definitions for our messages."""
    typs: dict = {}
    for name, text in (texts or message_texts()).items():
        typs.update(get_types_from_msg(text, f"{PACKAGE}/msg/{name}"))
    return typs


# Standard ROS types that rosbags' Noetic store lacks and our bags carry (TF, with record_images:=true).
MISSING_STANDARD = {"tf2_msgs/msg/TFMessage": "geometry_msgs/TransformStamped[] transforms\n"}


@cache
def typestore() -> Typestore:
    """ROS 1 Noetic's standard types plus ours (shared, read-only use)."""
    store = get_typestore(Stores.ROS1_NOETIC)
    store.register(our_types())
    for name, text in MISSING_STANDARD.items():
        if name not in store.types:
            store.register(get_types_from_msg(text, name))
    return store
