"""The vision node through a real ROS master, as its own node: fed only by the camera topics the sim node
publishes and by TF (robot_state_publisher for the robots), compared with the sim's ground truth;
``rosservice call`` from the command line, the detection topics, the saved PNGs; a bad model file; and
the node's imports (a camera, not the simulator)."""

from __future__ import annotations

import math
import subprocess
import sys
import time

import pytest
import yaml
from ros_session import ROOT, RosSession

pytestmark = pytest.mark.slow  # a roscore, the sim, robot_state_publisher and the vision node

NODE = [sys.executable, str(ROOT / "scripts" / "vision_node")]
SCENARIO = """\
name: vision_node_test
description: four objects in clear view of the PR2's head camera, away from its arm
robots:
  pr2:    {base: [-0.75, 0.0, 0.0], gripper_start: [-0.45, -0.15, 0.85]}
  baxter: {base: [0.75, 0.0, 0.0],  gripper_start: [0.45, 0.15, 0.85]}
objects:
  Cup:         {position: [-0.15, 0.20, 0.65], place: [-0.15, 0.05, 0.65]}
  Tea:         {position: [0.10, 0.05, 0.65],  place: [0.10, -0.10, 0.65]}
  Left_Bread:  {position: [0.25, 0.30, 0.65],  place: [0.30, 0.10, 0.65]}
  Meat:        {position: [0.05, 0.35, 0.65],  place: [0.15, 0.15, 0.65]}
"""


def call(ros: RosSession, service: str, request: str) -> dict:
    out = ros.run("rosservice", "call", service, request)
    assert out.returncode == 0, out.stderr
    return yaml.safe_load(out.stdout)


def echo_once(ros: RosSession, topic: str, arrays: bool = True) -> dict:
    out = ros.run("rostopic", "echo", "-n", "1", *([] if arrays else ["--noarr"]), topic)
    assert out.returncode == 0, out.stderr
    return yaml.safe_load(out.stdout.split("\n---")[0])


def position(answer: dict) -> tuple[float, float, float]:
    p = answer["pose"]["pose"]["position"]
    return (p["x"], p["y"], p["z"])


def wait_for_service(ros: RosSession, name: str, proc, log: str, timeout: float = 60.0) -> None:
    deadline = time.time() + timeout
    while time.time() < deadline:
        code, _, _ = ros.master.lookupService("/test", name)
        if code == 1:
            return
        if proc.poll() is not None:
            break
        time.sleep(0.2)
    raise AssertionError(f"{name} never came up:\n{ros.log(log)}")


@pytest.mark.timeout(300)
def test_the_vision_node_finds_the_objects_from_the_camera_topics_alone(tmp_path):
    scenario = tmp_path / "vision_node_test.yaml"
    scenario.write_text(SCENARIO)
    ros = RosSession(tmp_path)
    try:
        ros.start_sim(scenario, real_time_factor=1, vision_rate=4, ready_topic="/sim/object_poses")
        truth_msg = echo_once(ros, "/sim/object_poses")
        truth = {name: (p["position"]["x"], p["position"]["y"], p["position"]["z"])
                 for name, p in zip(truth_msg["names"], truth_msg["poses"], strict=True)}
        node = ros.start([*NODE, "--save", str(tmp_path / "png")], "vision")
        wait_for_service(ros, "/vision/get_object_pose", node, "vision")

        nodes = ros.run("rosnode", "list").stdout.split()
        assert "/vision" in nodes and "/sim" in nodes, nodes
        deadline = time.time() + 60
        while True:  # its first frame comes once TF and the first images have arrived
            cup = call(ros, "/vision/get_object_pose", "object_name: Cup")
            if cup["found"] or time.time() > deadline:
                break
            time.sleep(0.5)
        assert cup["found"] is True and cup["reason"] == "", (cup, ros.log("vision"))
        assert cup["pose"]["header"]["frame_id"] == "world"
        assert math.dist(position(cup), truth["Cup"]) < 0.01
        assert cup["confidence"] >= 0.5

        teapot = call(ros, "/vision/get_object_pose", "object_name: Teapot")
        assert teapot["found"] is False and "unknown object 'Teapot'" in teapot["reason"]

        listed = call(ros, "/vision/list_objects", "{}")
        assert sorted(d["name"] for d in listed["detections"]) == sorted(truth)
        for d in listed["detections"]:
            assert math.dist(position(d), truth[d["name"]]) < 0.01, d

        poses = echo_once(ros, "/vision/object_poses")
        assert sorted(poses["names"]) == sorted(truth)
        detections = echo_once(ros, "/vision/detections", arrays=False)
        assert (detections["width"], detections["height"], detections["encoding"]) == (640, 480, "rgb8")
        assert detections["header"]["frame_id"] == "pr2/head_camera_optical_frame"
        assert sorted((tmp_path / "png").glob("detections_*.png"))
        info = ros.run("rosnode", "info", "/vision").stdout
        assert "/pr2/head_camera/rgb/image_raw" in info and "/pr2/head_camera/depth/image_raw" in info
    finally:
        ros.close()
    assert "Traceback" not in ros.log("vision"), ros.log("vision")


@pytest.mark.timeout(120)
def test_the_node_refuses_a_bad_model_file_with_the_rebuild_command(tmp_path):
    bad = tmp_path / "model.joblib"
    bad.write_bytes(b"garbage")
    ros = RosSession(tmp_path)
    try:
        proc = ros.start([*NODE, "--model", str(bad), "--robots", ""], "bad")
        assert proc.wait(60) == 2
    finally:
        ros.close()
    text = ros.log("bad")
    assert str(bad) in text and "train_vision --out" in text and "Traceback" not in text


def test_the_vision_node_imports_a_camera_not_the_simulator():
    check = ("import sys, multi_robot_task_tree.ros.vision_node; "
             "print([m for m in sys.modules if m == 'pybullet' or m.startswith('multi_robot_task_tree.sim')])")
    out = subprocess.run([sys.executable, "-c", check], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
