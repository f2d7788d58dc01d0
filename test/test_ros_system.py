"""The ROS system end to end: roslaunch on a master of its own, pybullet, actionlib, robot nodes.

Each run checks the task's rules on the timeline and the physical outcome: every object
whose behaviour ran lies at its place (within 2 cm), every other object where it started.
"""

import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from multi_robot_task_tree.experiment import run_pybullet
from multi_robot_task_tree.peers.team import TEAM_FILE, write_team
from multi_robot_task_tree.peers.transport import Endpoint, free_ports
from multi_robot_task_tree.scenario import load_scenario

pytestmark = pytest.mark.slow  # roslaunch, pybullet, robot nodes

ROOT = Path(__file__).resolve().parents[1]
TOLERANCE_M = 0.02


def horizontal(a, b):
    return math.hypot(a[0] - b[0], a[1] - b[1])


def check_physical_outcome(run, scenario_file):
    scenario = load_scenario(str(ROOT / scenario_file))
    moved = {e["object"] for e in run["executions"] if e.get("outcome", "done") == "done"}
    final = run["final_object_positions"]
    assert set(final) == set(scenario.objects)
    for name, spec in scenario.objects.items():
        target = spec.place if name in moved else spec.position
        error = horizontal(final[name], target)
        assert error <= TOLERANCE_M, f"{name} ended {error * 100:.1f} cm from its {'place' if name in moved else 'start'}"


@pytest.mark.parametrize("task, scenario, vision", [
    ("config/tasks/then.yaml", "config/scenarios/simple_1.yaml", False),
    ("config/tasks/and.yaml", "config/scenarios/simple_2.yaml", False),
    ("config/tasks/or.yaml", "config/scenarios/simple_3.yaml", False),
    ("config/tasks/tea_time.yaml", "config/scenarios/tea_time_2.yaml", True),  # the PR2 looks, as in make demo
])
def test_pybullet_run_keeps_the_tree_and_places_the_objects(task, scenario, vision):
    run = run_pybullet(str(ROOT / task), str(ROOT / scenario), real_time_factor=8.0, loop_hz=50.0, timeout=120.0, vision=vision)
    assert run["completed"], run
    assert run["violations"] == []
    check_physical_outcome(run, scenario)


def wait_for(predicate, timeout_s, what):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.2)
    raise AssertionError(f"timed out waiting for {what}")


def test_command_line_clients_see_nodes_topics_and_actions(tmp_path):
    master, pr2_port, baxter_port = free_ports(3)
    write_team(tmp_path, [Endpoint("pr2", "127.0.0.1", pr2_port), Endpoint("baxter", "127.0.0.1", baxter_port)])
    env = dict(os.environ, ROS_MASTER_URI=f"http://127.0.0.1:{master}")
    launch = subprocess.Popen(
        ["roslaunch", "-p", str(master), "multi_robot_task_tree", "two_robot_demo.launch",
         f"team_file:={tmp_path / TEAM_FILE}", "real_time_factor:=0.5", "timeout:=120"],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)

    def out(*cmd):
        return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=30).stdout

    try:
        wait_for(lambda: "/pr2/task_tree/state" in out("rostopic", "list"), 60, "the state topics")
        nodes = out("rosnode", "list").split()
        assert {"/sim", "/pr2/task_tree", "/baxter/task_tree", "/run_monitor"} <= set(nodes), nodes
        topics = set(out("rostopic", "list").split())
        for robot in ("pr2", "baxter"):
            assert {f"/{robot}/task_tree/state", f"/{robot}/gripper_pose"} <= topics
            assert {f"/{robot}/pick_and_place/{part}" for part in ("goal", "cancel", "status", "feedback",
                                                                    "result")} <= topics
        assert {"/clock", "/sim/object_poses"} <= topics
        assert "multi_robot_task_tree/TreeState" in out("rostopic", "type", "/pr2/task_tree/state")
        state = out("rostopic", "echo", "-n", "1", "/baxter/task_tree/state")
        assert "robot: \"baxter\"" in state and "PickAndPlace(Cup)" in state
        info = out("rosnode", "info", "/pr2/task_tree")
        assert "/pr2/pick_and_place/goal" in info and "/pr2/task_tree/state" in info
    finally:
        os.killpg(launch.pid, signal.SIGINT)
        launch.wait(timeout=30)


GOAL_FOR_UNKNOWN_OBJECT = """
import sys, actionlib, rospy
from multi_robot_task_tree.msg import PickAndPlaceAction, PickAndPlaceGoal
rospy.init_node("unknown_object_client")
client = actionlib.SimpleActionClient("/pr2/pick_and_place", PickAndPlaceAction)
assert client.wait_for_server(rospy.Duration(60))
client.send_goal(PickAndPlaceGoal(object_name="Unicorn"))
client.wait_for_result(rospy.Duration(30))
result = client.get_result()
print("STATE", client.get_state(), "SUCCESS", result.success, "REASON", result.reason)
"""


def test_goal_for_unknown_object_is_aborted_with_the_reason(ros_master):
    env = ros_master.env
    subprocess.run(["rosparam", "set", "/use_sim_time", "true"], env=env, check=True)
    ros_master.start(["rosrun", "multi_robot_task_tree", "sim_node",
                      f"_scenario:={ROOT / 'config/scenarios/simple_1.yaml'}"],
                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    client = subprocess.run([sys.executable, "-c", GOAL_FOR_UNKNOWN_OBJECT], env=env, capture_output=True,
                            text=True, timeout=120)
    assert "STATE 4 SUCCESS False" in client.stdout, client.stdout + client.stderr  # 4: ABORTED
    assert "unknown object 'Unicorn'" in client.stdout and "Left_Bread" in client.stdout


def bad_scenario(tmp_path, edit):
    text = (ROOT / "config/scenarios/simple_1.yaml").read_text()
    path = tmp_path / "bad.yaml"
    path.write_text(edit(text))
    return path


@pytest.mark.parametrize("edit, expected", [
    (lambda t: t.replace("baxter:", "nao:"), "robots"),
    (lambda t: t.replace("Meat:", "Ham:"), "objects"),
])
def test_bad_scenario_is_refused_before_launch_naming_file_and_field(tmp_path, edit, expected):
    path = bad_scenario(tmp_path, edit)
    result = subprocess.run([sys.executable, str(ROOT / "scripts/run_experiment"), "--sim", "pybullet",
                             "--task", str(ROOT / "config/tasks/then.yaml"), "--scenario", str(path)],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stderr
    assert str(path) in result.stderr and expected in result.stderr and "Traceback" not in result.stderr


def test_place_out_of_reach_is_refused_naming_the_field(tmp_path):
    # Meat's place moved to the far corner on the PR2's left: on the table, out of both arms' reach.
    path = bad_scenario(tmp_path, lambda t: t.replace("place: [0.40, -0.05, 0.65]", "place: [0.0, 0.62, 0.65]"))
    assert "0.62, 0.65" in path.read_text()
    result = subprocess.run([sys.executable, str(ROOT / "scripts/run_experiment"), "--sim", "pybullet",
                             "--task", str(ROOT / "config/tasks/then.yaml"), "--scenario", str(path)],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stderr
    assert "objects.Meat.place" in result.stderr and "reach" in result.stderr


def test_teammate_that_never_answers_warns_and_the_robot_goes_on(tmp_path):
    ports = free_ports(2)
    write_team(tmp_path, [Endpoint("pr2", "127.0.0.1", ports[0]), Endpoint("baxter", "127.0.0.1", ports[1])])
    with tempfile.NamedTemporaryFile(suffix=".json") as out:
        result = subprocess.run(
            [sys.executable, "-m", "multi_robot_task_tree.apps.kinematic_robot", "--task",
             str(ROOT / "config/tasks/and.yaml"), "--scenario", str(ROOT / "config/scenarios/simple_1.yaml"),
             "--robot", "pr2", "--team-file", str(tmp_path / TEAM_FILE), "--real-time-factor", "20", "--out", out.name,
             "--timeout", "60"], capture_output=True, text=True, timeout=90)
        assert result.returncode == 0, result.stderr
        assert "baxter silent" in result.stderr and "presumed gone" in result.stderr
        assert "Traceback" not in result.stderr


def test_recorded_bag_reads_with_rosbag_and_analyses_to_the_same_run(tmp_path):
    bag = tmp_path / "run.bag"
    run = run_pybullet(str(ROOT / "config/tasks/tea_time.yaml"), str(ROOT / "config/scenarios/tea_time_1.yaml"),
                       real_time_factor=8.0, loop_hz=50.0, timeout=120.0, record=True, bag=str(bag))
    assert run["completed"] and Path(run["bag"]) == bag and bag.exists()
    info = subprocess.run(["rosbag", "info", str(bag)], capture_output=True, text=True, timeout=60).stdout
    for topic in ("/pr2/task_tree/state", "/baxter/task_tree/state", "/pr2/gripper_pose", "/sim/object_poses",
                  "/pr2/pick_and_place/status"):
        assert topic in info, info
    echo = subprocess.run(["rostopic", "echo", "-b", str(bag), "-n", "1", "/baxter/task_tree/state"],
                          capture_output=True, text=True, timeout=60).stdout
    assert "PickAndPlace(Cup)" in echo
    out = tmp_path / "analysis"
    result = subprocess.run([sys.executable, str(ROOT / "scripts/analyze_bag"), str(bag), "--out", str(out)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    analysed = json.loads((out / "run.json").read_text())
    assert analysed["violations"] == [] and analysed["completed"]

    def work(executions):
        return sorted((e["robot"], e["behavior"], round(e["end"] - e["start"], 1)) for e in executions)

    live, replayed = work(run["executions"]), work(analysed["executions"])
    assert [w[:2] for w in live] == [w[:2] for w in replayed]
    # The same state messages, seen live and from the bag: a message or two may fall either side.
    assert all(abs(a[2] - b[2]) <= 0.5 for a, b in zip(live, replayed, strict=True)), (live, replayed)
    assert (out / "run_timing.png").stat().st_size > 10_000
