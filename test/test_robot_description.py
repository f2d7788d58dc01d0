"""The robot_description ROS gets: the URDF of urdf/ under a massless root, so KDL (robot_state_publisher)
takes it without a warning while pybullet keeps its inertial base."""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from multi_robot_task_tree.ros.robot_description import ROOT_LINK, with_massless_root

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("robot", ["pr2", "baxter"])
def test_the_description_roots_the_robot_in_a_massless_frame_and_keeps_every_link(robot):
    text = (ROOT / "urdf" / f"{robot}.urdf").read_text()
    before, after = ET.fromstring(text), ET.fromstring(with_massless_root(text))
    links = {link.get("name"): link for link in after.findall("link")}
    assert set(links) == {link.get("name") for link in before.findall("link")} | {ROOT_LINK}
    assert links[ROOT_LINK].find("inertial") is None
    joint = next(j for j in after.findall("joint") if j.find("parent").get("link") == ROOT_LINK)
    assert joint.get("type") == "fixed" and joint.find("child").get("link") == "base_link"
    assert joint.find("origin").get("xyz") == "0 0 0"
    assert links["base_link"].find("inertial") is not None  # pybullet's mass, kept


def test_a_root_without_inertia_stays_and_two_roots_are_refused():
    plain = '<robot name="r"><link name="a"/><joint name="j" type="fixed"><parent link="a"/><child link="b"/></joint><link name="b"/></robot>'
    assert with_massless_root(plain) == plain
    with pytest.raises(ValueError, match="2 root links"):
        with_massless_root('<robot name="r"><link name="a"/><link name="b"/></robot>')
    out = subprocess.run([sys.executable, str(ROOT / "scripts/robot_description"), "nowhere.urdf"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "nowhere.urdf" in out.stderr and "Traceback" not in out.stderr
