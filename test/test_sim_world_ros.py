"""The pybullet world over ROS: what a robot node's world check reads is what the sim has.

A real master on a free port, the real sim node, and a real rospy node (a child process) that asks
the sim world client while the Baxter's PickAndPlace runs through its action server: the object is
held by the Baxter during the motion and at its place, in no gripper, after it.
"""

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

pytest.importorskip("rospy")
pytestmark = pytest.mark.slow  # a roscore, the sim node and a rospy process

REPO = Path(__file__).resolve().parents[1]
SCENARIO = REPO / "config" / "scenarios" / "simple_1.yaml"

CHECKER = textwrap.dedent("""
    import json, sys, time
    import actionlib, rospy
    from multi_robot_task_tree.behaviours.registry import behaviour_for
    from multi_robot_task_tree.msg import PickAndPlaceAction, PickAndPlaceGoal
    from multi_robot_task_tree.ros.sim_world import SimWorldClient
    from multi_robot_task_tree.scenario import load_scenario

    scenario = load_scenario(sys.argv[1])
    rospy.init_node("world_checker")
    world = SimWorldClient({name: o.place for name, o in scenario.objects.items()})
    report = {"ready": world.wait_ready(60.0)}
    report["start"] = {name: [world.object_position(name), world.held_by(name), world.at_place(name)]
                       for name in scenario.objects}
    pick = behaviour_for("PickAndPlace")
    report["precondition_before"] = pick.precondition("Meat", world).reason
    client = actionlib.SimpleActionClient("/baxter/pick_and_place", PickAndPlaceAction)
    client.wait_for_server(rospy.Duration(60))
    goal = PickAndPlaceGoal()
    pick.fill_goal(goal, "Meat", scenario.objects["Meat"].place)
    client.send_goal(goal)
    holders = set()
    deadline = time.monotonic() + 120
    while client.simple_state != actionlib.SimpleGoalState.DONE and time.monotonic() < deadline:
        holders.add(world.held_by("Meat"))
        if world.held_by("Meat"):
            report["precondition_while_held"] = pick.precondition("Meat", world).reason
        time.sleep(0.01)
    report["result"] = client.get_result().success if client.get_result() else None
    time.sleep(0.5)  # the poses published after the motion's end
    report["holders_seen"] = sorted(str(h) for h in holders)
    report["end"] = [world.object_position("Meat"), world.held_by("Meat"), world.at_place("Meat")]
    report["effect_after"] = pick.effect("Meat", world).ok
    print("REPORT " + json.dumps(report), flush=True)
""")


@pytest.mark.timeout(300)
def test_a_robot_node_reads_who_holds_what_and_what_is_at_its_place_from_the_sim(ros_master, tmp_path):
    ros_master.start(["rosrun", "multi_robot_task_tree", "sim_node", f"_scenario:={SCENARIO}",
                      "_real_time_factor:=4.0"], log=tmp_path / "sim.log")
    checker = subprocess.run([sys.executable, "-c", CHECKER, str(SCENARIO)], env=ros_master.env, capture_output=True,
                             text=True, timeout=240)
    lines = [line for line in checker.stdout.splitlines() if line.startswith("REPORT ")]
    assert lines, f"checker failed:\n{checker.stderr[-3000:]}\nsim:\n{(tmp_path / 'sim.log').read_text()[-3000:]}"
    report = json.loads(lines[0][len("REPORT "):])
    assert report["ready"]
    for name, (position, holder, at_place) in report["start"].items():
        assert position is not None and holder is None and not at_place, name
    assert report["precondition_before"] == ""
    assert report["result"] is True
    assert "baxter" in report["holders_seen"]  # the world saw the Baxter hold the Meat during the motion
    assert report["precondition_while_held"] == "Meat is held by baxter"
    position, holder, at_place = report["end"]
    assert holder is None and at_place and report["effect_after"]
