"""The vision node through a real ROS master: its own roscore on a free port, the node standalone with its
own sim world, ``rosservice call`` from the command line compared with the sim's ground truth, the
camera topics, the saved PNGs, and a second vision node fed only by those camera topics."""

from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from processes import stop

from multi_robot_task_tree.scenario import load_scenario
from multi_robot_task_tree.sim.world import World

pytestmark = pytest.mark.slow  # a roscore, the sim and vision nodes

ROOT = Path(__file__).resolve().parents[1]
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


@pytest.fixture
def ros(ros_master):
    return ros_master.env, ros_master.proxy, ros_master.started


def start(env, started, args, log: Path) -> subprocess.Popen:
    out = log.open("w")
    proc = subprocess.Popen([*NODE, *args], env=env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    started.append(proc)
    return proc


def wait_for_service(master, name: str, proc: subprocess.Popen, log: Path, timeout: float = 40.0) -> None:
    deadline = time.time() + timeout
    while time.time() < deadline:
        code, _, _ = master.lookupService("/test", name)
        if code == 1:
            return
        if proc.poll() is not None:
            break
        time.sleep(0.2)
    raise AssertionError(f"{name} never came up:\n{log.read_text()[-3000:]}")


def call(env, service: str, request: str) -> dict:
    out = subprocess.run(["rosservice", "call", service, request], env=env, capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    return yaml.safe_load(out.stdout)


def echo_once(env, topic: str, arrays: bool = True) -> dict:
    command = ["rostopic", "echo", "-n", "1", *([] if arrays else ["--noarr"]), topic]
    out = subprocess.run(command, env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return yaml.safe_load(out.stdout.split("\n---")[0])


def position(answer: dict) -> tuple[float, float, float]:
    p = answer["pose"]["pose"]["position"]
    return (p["x"], p["y"], p["z"])


def test_rosservice_call_finds_the_cup_where_the_sim_has_it(ros, tmp_path):
    env, master, started = ros
    scenario = tmp_path / "vision_node_test.yaml"
    scenario.write_text(SCENARIO)
    with World(load_scenario(str(scenario))) as world:  # the same settled world the node builds
        truth = {name: world.object_pose(name)[0] for name in world.object_names}

    log = tmp_path / "vision.log"
    node = start(env, started, ["--scenario", str(scenario), "--rate", "2", "--save", str(tmp_path / "png")], log)
    wait_for_service(master, "/vision/get_object_pose", node, log)

    cup = call(env, "/vision/get_object_pose", "object_name: Cup")
    assert cup["found"] is True and cup["reason"] == ""
    assert cup["pose"]["header"]["frame_id"] == "world"
    assert math.dist(position(cup), truth["Cup"]) < 0.01
    assert cup["confidence"] >= 0.5

    teapot = call(env, "/vision/get_object_pose", "object_name: Teapot")
    assert teapot["found"] is False and "unknown object 'Teapot'" in teapot["reason"]

    listed = call(env, "/vision/list_objects", "{}")
    names = [d["name"] for d in listed["detections"]]
    assert sorted(names) == sorted(truth)
    for d in listed["detections"]:
        assert math.dist(position(d), truth[d["name"]]) < 0.01

    info = echo_once(env, "/pr2/head_camera/rgb/camera_info", arrays=False)
    assert (info["width"], info["height"]) == (640, 480)
    poses = echo_once(env, "/vision/object_poses")
    assert sorted(poses["names"]) == sorted(truth)
    detections = echo_once(env, "/vision/detections", arrays=False)
    assert (detections["width"], detections["height"], detections["encoding"]) == (640, 480, "rgb8")
    assert sorted((tmp_path / "png").glob("detections_*.png"))

    # (b): a second vision node in its own namespace, fed only by the first one's camera topics
    log_b = tmp_path / "vision_b.log"
    node_b = start(env, started, ["--from-topics", "__ns:=/b", "__name:=vision_b"], log_b)
    wait_for_service(master, "/b/vision/get_object_pose", node_b, log_b)
    deadline = time.time() + 30
    while True:
        tea = call(env, "/b/vision/get_object_pose", "object_name: Tea")
        if tea["found"] or time.time() > deadline:
            break
        time.sleep(0.5)  # its first frames may come before the camera topics have arrived
    assert tea["found"] is True, tea["reason"]
    assert math.dist(position(tea), truth["Tea"]) < 0.01

    for proc in (node_b, node):
        stop(proc)
        assert proc.returncode == 0, (log_b if proc is node_b else log).read_text()[-2000:]


def test_the_node_refuses_a_bad_model_file_with_the_rebuild_command(ros, tmp_path):
    env, _, started = ros
    scenario = tmp_path / "s.yaml"
    scenario.write_text(SCENARIO)
    bad = tmp_path / "model.joblib"
    bad.write_bytes(b"garbage")
    log = tmp_path / "bad.log"
    proc = start(env, started, ["--scenario", str(scenario), "--model", str(bad)], log)
    assert proc.wait(60) == 2
    text = log.read_text()
    assert str(bad) in text and "train_vision --out" in text and "Traceback" not in text
