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
import xmlrpc.client
from pathlib import Path

import pytest
import yaml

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


def test_four_robots_around_the_table_work_at_once_and_place_every_object():
    """around_4, one robot on each side: the four sandwich steps of the AND, one per arm, all at once."""
    scenario = "config/scenarios/around_4.yaml"
    run = run_pybullet(str(ROOT / "config/tasks/and.yaml"), str(ROOT / scenario), real_time_factor=0.0,
                       loop_hz=50.0, timeout=180.0)
    assert run["completed"] and run["violations"] == [], run
    steps = [e for e in run["executions"] if e.get("outcome", "done") == "done"]
    assert sorted(e["robot"] for e in steps) == sorted(("pr2", "pr2_2", "baxter", "baxter_2")), steps
    assert max(e["start"] for e in steps) < min(e["end"] for e in steps), "the four arms work at the same time"
    check_physical_outcome(run, scenario)


def wait_for(predicate, timeout_s, what):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.2)
    raise AssertionError(f"timed out waiting for {what}")


TEAM_4 = ("pr2", "pr2_2", "baxter", "baxter_2")  # config/scenarios/team_4.yaml, in its order
TOOL_LINKS = {"pr2": "r_gripper_tool_frame", "baxter": "right_gripper_tool"}

# Each robot's gripper through TF (its robot_state_publisher's link frames on the sim's joint states, under
# the sim's world -> <robot>/base_footprint) against the sim's own /<robot>/gripper_pose, at one stamp.
GRIPPERS_THROUGH_TF = """
import json, sys, rospy, tf2_ros
from geometry_msgs.msg import PoseStamped
rospy.init_node("gripper_check")
buffer = tf2_ros.Buffer()
listener = tf2_ros.TransformListener(buffer)
out = {}
for robot, link in json.loads(sys.argv[1]).items():
    pose = rospy.wait_for_message(f"/{robot}/gripper_pose", PoseStamped, timeout=60)
    t = buffer.lookup_transform("world", f"{robot}/{link}", pose.header.stamp, rospy.Duration(20)).transform
    p = pose.pose.position
    out[robot] = [t.translation.x - p.x, t.translation.y - p.y, t.translation.z - p.z]
print(json.dumps(out))
"""


def test_command_line_clients_see_every_robot_of_a_team_of_four(tmp_path):
    """team_4 (two PR2s, two Baxters): each robot in its namespace with its nodes, topics, action and
    description, its arm in TF, the markers, all from the scenario alone."""
    master, *ports = free_ports(1 + len(TEAM_4))
    write_team(tmp_path, [Endpoint(robot, "127.0.0.1", port) for robot, port in zip(TEAM_4, ports, strict=True)])
    env = dict(os.environ, ROS_MASTER_URI=f"http://127.0.0.1:{master}")
    launch = subprocess.Popen(
        ["roslaunch", "-p", str(master), "multi_robot_task_tree", "team.launch", "task:=config/tasks/tea_time.yaml",
         "scenario:=config/scenarios/team_4.yaml", f"team_file:={tmp_path / TEAM_FILE}", "real_time_factor:=0.5",
         "timeout:=300", "markers:=true"],
        cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)

    def out(*cmd, timeout=60):
        return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout).stdout

    try:
        wait_for(lambda: {f"/{r}/task_tree" for r in TEAM_4} <= set(out("rosnode", "list").split()), 120,
                 "every robot's task-tree node")
        nodes = set(out("rosnode", "list").split())
        assert {"/sim", "/robot_launcher", "/run_monitor", "/task_markers"} <= nodes, nodes
        topics = set(out("rostopic", "list").split())
        for robot in TEAM_4:
            assert {f"/{robot}/task_tree", f"/{robot}/robot_state_publisher"} <= nodes, nodes
            assert {f"/{robot}/task_tree/{t}" for t in ("state", "events")} <= topics
            assert {f"/{robot}/gripper_pose", f"/{robot}/joint_states"} <= topics
            assert {f"/{robot}/pick_and_place/{part}" for part in ("goal", "cancel", "status", "feedback",
                                                                    "result")} <= topics
            code, _, urdf = xmlrpc.client.ServerProxy(env["ROS_MASTER_URI"]).getParam(
                "/test", f"/{robot}/robot_description")
            assert code == 1 and f'<robot name="{robot.partition("_")[0]}"' in urdf, robot  # pr2_2 is a PR2
            assert '<link name="base_footprint"' in urdf
        assert {"/clock", "/sim/object_poses", "/task_markers", "/pr2_2/head_camera/frustum"} <= topics
        state = out("rostopic", "echo", "-n", "1", "/baxter_2/task_tree/state")
        assert "robot: \"baxter_2\"" in state and "PickAndPlace(Cup)" in state
        info = out("rosnode", "info", "/pr2_2/task_tree")
        assert "/pr2_2/pick_and_place/goal" in info and "/pr2_2/task_tree/state" in info
        tools = {robot: TOOL_LINKS[robot.partition("_")[0]] for robot in TEAM_4}
        client = subprocess.run([sys.executable, "-c", GRIPPERS_THROUGH_TF, json.dumps(tools)], env=env,
                                capture_output=True, text=True, timeout=120)
        assert client.returncode == 0, client.stderr
        offsets = json.loads(client.stdout.strip().splitlines()[-1])
        for robot, offset in offsets.items():
            assert math.hypot(*offset) < 0.005, (robot, offset)  # the same gripper, by TF and by the sim
    finally:
        os.killpg(launch.pid, signal.SIGINT)
        launch.wait(timeout=60)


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


AROUND_3 = ("pr2", "pr2_2", "baxter")  # config/scenarios/around_3.yaml: at each end and beside the table

# The bag played back with nothing of the run up: how far each robot's gripper moves in TF (its links'
# frames from the bag) until the bag's clock reaches its end.
ARMS_IN_A_REPLAY = """
import json, math, sys, time, rospy, tf2_ros
from rosgraph_msgs.msg import Clock
tools, end = json.loads(sys.argv[1]), float(sys.argv[2])
rospy.init_node("replay_check")
buffer = tf2_ros.Buffer(rospy.Duration(120))
listener = tf2_ros.TransformListener(buffer)
clock = [0.0]
rospy.Subscriber("/clock", Clock, lambda msg: clock.__setitem__(0, msg.clock.to_sec()))
seen = {robot: [] for robot in tools}
deadline = time.monotonic() + 120
while clock[0] < end - 0.5 and time.monotonic() < deadline:
    for robot, link in tools.items():
        try:
            t = buffer.lookup_transform("world", f"{robot}/{link}", rospy.Time(0)).transform.translation
        except tf2_ros.TransformException:
            continue
        seen[robot].append((t.x, t.y, t.z))
    time.sleep(0.05)
moved = {r: max((math.dist(p, q) for p in ps for q in ps[::5]), default=0.0) for r, ps in seen.items()}
print(json.dumps({"moved": moved, "samples": {r: len(ps) for r, ps in seen.items()}, "clock": clock[0]}))
"""


def test_three_robots_around_the_table_record_a_bag_that_analyses_and_replays_their_arms(tmp_path, ros_master):
    """around_3 in pybullet: the run completes with no violation and every object where it belongs; its
    bag holds every robot's joint states and TF, analyses to the same run, and replays (rosbag play
    and the robots' descriptions, nothing else) with each arm moving as it moved."""
    bag = tmp_path / "run.bag"
    scenario = "config/scenarios/around_3.yaml"
    run = run_pybullet(str(ROOT / "config/tasks/tea_time.yaml"), str(ROOT / scenario), real_time_factor=0.0,
                       loop_hz=50.0, timeout=180.0, record=True, bag=str(bag))
    assert run["completed"] and run["violations"] == [], run
    assert run["robots"] == list(AROUND_3) and {e["robot"] for e in run["executions"]} == set(AROUND_3)
    check_physical_outcome(run, scenario)
    assert Path(run["bag"]) == bag and bag.exists()
    info = yaml.safe_load(subprocess.run(["rosbag", "info", "--yaml", str(bag)], capture_output=True, text=True,
                                         timeout=60).stdout)
    counts = {t["topic"]: t["messages"] for t in info["topics"]}
    for robot in AROUND_3:
        for topic in ("task_tree/state", "task_tree/events", "gripper_pose", "joint_states", "pick_and_place/status"):
            assert counts.get(f"/{robot}/{topic}", 0) > 0, (robot, topic, sorted(counts))
    assert counts["/tf"] > 100 and counts["/tf_static"] >= 1 + len(AROUND_3), counts  # the sim's and each robot's
    assert counts["/sim/scene"] == 1 and counts["/sim/object_poses"] > 0
    echo = subprocess.run(["rostopic", "echo", "-b", str(bag), "-n", "1", "/pr2_2/joint_states"],
                          capture_output=True, text=True, timeout=60).stdout
    assert "r_shoulder_pan_joint" in echo  # pr2_2 is a PR2
    check_analysis_matches(run, bag, tmp_path / "analysis")

    tools = {robot: TOOL_LINKS[robot.partition("_")[0]] for robot in AROUND_3}
    client = ros_master.start([sys.executable, "-c", ARMS_IN_A_REPLAY, json.dumps(tools), str(info["end"])],
                              stdout=subprocess.PIPE, text=True)
    ros_master.start(["roslaunch", "multi_robot_task_tree", "replay.launch", f"bag:={bag}",
                      f"scenario:={ROOT / scenario}", "rate:=4", "rviz:=false", "markers:=false"],
                     log=tmp_path / "replay.log")
    replayed = json.loads(client.communicate(timeout=150)[0].strip().splitlines()[-1])
    for robot in AROUND_3:
        assert replayed["moved"][robot] > 0.15, (robot, replayed)  # each arm reached over the table and back
    proxy = ros_master.proxy
    for robot in AROUND_3:
        code, _, urdf = proxy.getParam("/test", f"/{robot}/robot_description")
        assert code == 1 and "base_footprint" in urdf, robot


def check_analysis_matches(run, bag, out):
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
