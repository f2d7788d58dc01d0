"""The team as the ROS system lays it out (ros/team.py) and what the launch's team nodes make of it: the
robot launcher's per-robot arguments, the recorder's topics, rviz's configuration. Plain functions on
the shipped scenarios: no master, no processes."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from multi_robot_task_tree.errors import InputError
from multi_robot_task_tree.ros.recorder import record_command
from multi_robot_task_tree.ros.robot_launcher import robot_arguments
from multi_robot_task_tree.ros.rviz_config import team_config, write_config
from multi_robot_task_tree.ros.team import (
    camera_robot,
    parse_ports,
    run_topics,
    stand_in_urdf,
    team_endpoints,
    team_spec,
)
from multi_robot_task_tree.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
TEAM_4 = ["pr2", "pr2_2", "baxter", "baxter_2"]


def scenario(name: str):
    return load_scenario(str(ROOT / "config" / "scenarios" / f"{name}.yaml"))


def as_dict(arguments: list[str]) -> dict[str, str]:
    return dict(argument.split(":=", 1) for argument in arguments)


def test_ports_are_one_per_robot_or_counted_up_from_the_first():
    assert parse_ports("5601", 4) == [5601, 5602, 5603, 5604]
    assert parse_ports("7000, 7010,7005", 3) == [7000, 7010, 7005]
    for text, count, reason in [("5601,5602", 3, "2 ports for a team of 3"), ("5601,5601", 2, "distinct"),
                                ("70000", 1, "1..65535"), ("pr2", 2, "port number"), ("", 2, "port number")]:
        with pytest.raises(InputError) as err:
            parse_ports(text, count)
        assert err.value.path == "ports" and reason in err.value.reason


def test_the_endpoints_follow_the_scenarios_order():
    team = team_endpoints(scenario("team_4"), "127.0.0.1", "6000")
    assert team_spec(team) == ",".join(f"{robot}@127.0.0.1:{6000 + k}" for k, robot in enumerate(TEAM_4))
    with pytest.raises(InputError) as err:
        team_endpoints(scenario("team_4"), "no host!", 6000)
    assert err.value.path == "host"


def test_a_second_robot_of_a_kind_is_that_kind():
    assert stand_in_urdf("pr2_2") == stand_in_urdf("pr2") and stand_in_urdf("baxter_b").name == "baxter.urdf"
    with pytest.raises(InputError) as err:
        stand_in_urdf("nao", "team.yaml")
    assert str(err.value).startswith("team.yaml: robots.nao: unknown robot 'nao'")
    assert camera_robot(scenario("team_4")) == "pr2"
    assert camera_robot(scenario("around_4")) == "pr2"


def test_the_robot_launcher_starts_every_robot_of_the_scenario_with_its_endpoint_and_role():
    params = {"task": "/t.yaml", "scenario": "/s.yaml", "ports": "5601", "vision": True, "run_keys": "/run_keys",
              "min_subscribers": 2}
    launches = [as_dict(args) for args in robot_arguments(scenario("team_4"), params)]
    assert [launch["robot"] for launch in launches] == TEAM_4
    for k, launch in enumerate(launches):
        assert launch["team"].split(",")[k] == f"{TEAM_4[k]}@127.0.0.1:{5601 + k}"
        assert launch["run_keys"] == "/run_keys" and launch["team_file"] == "none"
        assert launch["min_subscribers"] == "2" and launch["loop_hz"] == "20" and launch["allocation"] == "lookahead"
        assert launch["self_filter"] == ",".join(TEAM_4)
    # the vision node on the first camera, which is the only robot that looks (without vision_all)
    assert [launch["vision_node"] for launch in launches] == ["true", "false", "false", "false"]
    assert [launch["object_source"] for launch in launches] == ["vision"] + ["ground_truth"] * 3
    everyone = [as_dict(args) for args in robot_arguments(scenario("team_4"), {**params, "vision_all": True})]
    assert {launch["object_source"] for launch in everyone} == {"vision"}
    blind = [as_dict(args) for args in robot_arguments(scenario("team_4"), {**params, "vision": False})]
    assert {launch["object_source"] for launch in blind} == {"ground_truth"}
    assert {launch["vision_node"] for launch in blind} == {"false"}


def test_vision_needs_a_robot_with_a_camera(tmp_path):
    text = (ROOT / "config/scenarios/simple_1.yaml").read_text().replace("pr2:", "baxter_b:")
    (tmp_path / "baxters.yaml").write_text(text)
    with pytest.raises(InputError) as err:
        robot_arguments(load_scenario(str(tmp_path / "baxters.yaml")), {"task": "t", "scenario": "s", "vision": True})
    assert "no robot of the team has a head camera" in err.value.reason


def test_the_recorder_keeps_every_robots_topics_and_what_a_replay_needs():
    command = record_command(str(ROOT / "config/scenarios/around_4.yaml"), "/runs/x.bag", images=False)
    assert command[:2] == ["-O", "/runs/x.bag"]
    topics = command[2:]
    for robot in ("pr2", "pr2_2", "baxter", "baxter_2"):
        for name in ("task_tree/state", "task_tree/events", "gripper_pose", "joint_states",
                     "pick_and_place/status", "pick_and_place/feedback"):
            assert f"/{robot}/{name}" in topics
    assert {"/clock", "/tf", "/tf_static", "/sim/scene", "/sim/object_holders", "/pr2/head_camera/frustum",
            "/pr2_2/head_camera/frustum"} <= set(topics)
    assert not any("image_raw" in topic for topic in topics)
    images = run_topics(TEAM_4, "pr2", images=True)
    assert "/pr2/head_camera/rgb/image_raw" in images and "/pr2_2/head_camera/rgb/image_raw" not in images
    assert len(images) == len(set(images))


def test_rviz_shows_every_robot_its_camera_and_the_frames_that_matter(tmp_path):
    team = scenario("team_4")
    path = write_config(team, tmp_path / "team_4.rviz")
    config = yaml.safe_load(path.read_text())
    displays = config["Visualization Manager"]["Displays"]
    models = [d for d in displays if d["Class"] == "rviz/RobotModel"]
    assert [(d["Name"], d["Robot Description"], d["TF Prefix"]) for d in models] == [
        (robot, f"{robot}/robot_description", robot) for robot in TEAM_4]
    views = {d["Marker Topic"] for d in displays if d["Class"] == "rviz/Marker"}
    assert views == {"/pr2/head_camera/frustum", "/pr2_2/head_camera/frustum"}
    frames = next(d for d in displays if d["Class"] == "rviz/TF")["Frames"]
    assert {"world", "table", "pr2_2/r_gripper_tool_frame", "baxter_2/right_gripper_tool",
            "pr2_2/head_camera_optical_frame", "object/Cup", "place/Cup"} <= set(frames)
    # what every run shows stays, in the template's order around the robots
    names = [d["Name"] for d in displays]
    assert names[0] == "Floor grid" and names[-1] == "Vision detections" and "Table" in names
    template = yaml.safe_load((ROOT / "config/rviz/team.rviz").read_text())
    assert team_config(scenario("tea_time_1"), template)["Visualization Manager"]["Global Options"] == \
        template["Visualization Manager"]["Global Options"]
