"""A robot's ``robot_description`` for ROS: its URDF from ``urdf/``, under a root frame KDL accepts.

robot_state_publisher builds its tree with KDL, which cannot give the root link an inertia and warns at
every start when it has one; pybullet, which loads the same files, needs every link to have one (it warns
and makes up a mass when one has none). So the files keep their inertial base, and the description ROS
gets adds a massless root, ``base_footprint``, fixed to the base under it, as ROS robots have: the sim
places ``<robot>/base_footprint`` in ``world``.

    rosrun multi_robot_task_tree robot_description URDF            # the description, on standard output
    rosrun multi_robot_task_tree robot_description --robot pr2_2   # of the robot's stand-in (urdf/pr2.urdf)
(``launch/robot.launch`` sets ``/<robot>/robot_description`` with it, as xacro would).
"""

from __future__ import annotations

import argparse
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

from ..errors import EXIT_BAD_INPUT, InputError
from .team import stand_in_urdf

ROOT_LINK = "base_footprint"


def with_massless_root(urdf: str) -> str:
    """The URDF with ``base_footprint`` as its root, fixed to the old root at its origin (as it was if the
    old root already has no inertia)."""
    robot = ET.fromstring(urdf)
    links = {link.get("name") for link in robot.findall("link")}
    children = {child.get("link") for child in robot.iter("child")}
    roots = [name for name in links if name not in children]
    if len(roots) != 1:
        raise ValueError(f"the URDF has {len(roots)} root links ({', '.join(sorted(roots)) or 'none'}), not one")
    root = next(link for link in robot.findall("link") if link.get("name") == roots[0])
    if root.find("inertial") is None:
        return urdf
    position = list(robot).index(root)
    joint = ET.Element("joint", name=f"{ROOT_LINK}_joint", type="fixed")
    ET.SubElement(joint, "parent", link=ROOT_LINK)
    ET.SubElement(joint, "child", link=roots[0])
    ET.SubElement(joint, "origin", xyz="0 0 0", rpy="0 0 0")
    robot.insert(position, joint)
    robot.insert(position, ET.Element("link", name=ROOT_LINK))
    return ET.tostring(robot, encoding="unicode")


def main(argv: list[str] | None = None) -> int:
    doc = __doc__.strip().split("\n\n")
    parser = argparse.ArgumentParser(prog="robot_description", description=doc[0], epilog="\n\n".join(doc[1:]),
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("urdf", type=Path, nargs="?", help="the robot's URDF file (urdf/<robot>.urdf)")
    source.add_argument("--robot", help="a robot's name: its stand-in's URDF (pr2, pr2_2: urdf/pr2.urdf)")
    args = parser.parse_args(argv)
    try:
        urdf = args.urdf if args.robot is None else stand_in_urdf(args.robot)
    except InputError as err:
        print(f"robot_description: error: --robot: {err.reason}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        print(with_massless_root(urdf.read_text()))
    except (OSError, ET.ParseError, ValueError) as err:
        print(f"robot_description: error: {urdf}: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return 0
