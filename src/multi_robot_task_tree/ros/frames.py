"""TF frame names, in one place: what the sim broadcasts and what rviz, the vision node and the markers use.

- ``world``: the scenario frame (table centre on the floor, z up); every pose topic is stamped in it.
- ``<robot>/<link>``: the links of each robot's URDF, as ``robot_state_publisher`` publishes them with
  ``tf_prefix`` = the robot's name (two robots share link names such as ``base_link``). The sim places
  each robot's root, ``<robot>/base_footprint`` (``ros/robot_description.py``), in ``world``.
- ``table``: the centre of the table top, z up.
- ``object/<name>``: each object's body frame (its centre); ``place/<name>``: where that object belongs.
"""

from __future__ import annotations

WORLD = "world"
TABLE = "table"
ROBOT_ROOT = "base_footprint"  # the root link of every robot_description (ros/robot_description.py)


def robot_frame(robot: str, link: str) -> str:
    """``pr2``, ``base_link`` -> ``pr2/base_link``: a robot's URDF link under its tf_prefix."""
    return f"{robot}/{link}"


def object_frame(name: str) -> str:
    return f"object/{name}"


def place_frame(name: str) -> str:
    return f"place/{name}"
