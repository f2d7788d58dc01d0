"""The run monitor takes the world's word for a step whose robot died before its START left the process.

A robot node killed just after its arm began may take its START with it (the journal has it, the
topic's send queue died with the process); the sim's arm finishes the goal and a teammate finds the
step done in the world. The monitor must then record the step as the dead robot's, from the sim's
``/sim/object_holders``, not report an unsatisfied task. The real kill test meets this case only
now and then; here a rospy process plays the robots and the sim on a real master, in exactly that
order, against the real run monitor node.
"""

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

pytest.importorskip("rospy")
pytestmark = pytest.mark.slow  # a roscore, the monitor node and a rospy process

REPO = Path(__file__).resolve().parents[1]
TASK, SCENARIO = REPO / "config/tasks/and.yaml", REPO / "config/scenarios/simple_3.yaml"

PLAYER = textwrap.dedent("""
    import sys, time
    import rospy
    from multi_robot_task_tree.msg import ObjectHolders, TaskEvent, TreeState
    from multi_robot_task_tree.ros.conversions import tree_state_msg
    from multi_robot_task_tree.tree.loader import load_task

    tree = load_task(sys.argv[1])
    leaf = {node.label: node for node in tree.leaves}
    rospy.init_node("player")
    events = {r: rospy.Publisher(f"/{r}/task_tree/events", TaskEvent, queue_size=100) for r in ("pr2", "baxter")}
    states = {r: rospy.Publisher(f"/{r}/task_tree/state", TreeState, queue_size=10) for r in ("pr2", "baxter")}
    holders = rospy.Publisher("/sim/object_holders", ObjectHolders, queue_size=10)
    deadline = time.monotonic() + 60
    while any(p.get_num_connections() == 0 for p in [*events.values(), *states.values()]):
        assert time.monotonic() < deadline, "the monitor never subscribed"
        time.sleep(0.05)
    soon = time.monotonic() + 10
    while holders.get_num_connections() == 0 and time.monotonic() < soon:  # (a monitor deaf to the sim)
        time.sleep(0.05)
    t0 = rospy.Time.now().to_sec()

    def event(dt, robot, kind, label="", claim=0, reason="", peer=""):
        msg = TaskEvent(robot=robot, kind=kind, label=label, node=leaf[label].id if label else "",
                        claim=claim, reason=reason, peer=peer)
        msg.header.stamp = rospy.Time.from_sec(t0 + dt)
        events[robot].publish(msg)

    def picking(dt, pairs):
        msg = ObjectHolders(picked_objects=list(pairs), picking_robots=list(pairs.values()))
        msg.header.stamp = rospy.Time.from_sec(t0 + dt)
        holders.publish(msg)

    event(0.0, "pr2", "begin")
    event(0.0, "baxter", "begin")
    picking(0.1, {"Right_Bread": "pr2"})  # the PR2's arm began; its node dies before its START is out
    time.sleep(0.5)
    events["pr2"].unregister()
    states["pr2"].unregister()
    # the Baxter presumes it gone after the lease (the monitor may also see its publishers vanish)
    event(0.7, "baxter", "peer_gone", reason="silent past its lease", peer="pr2")
    for i, label in enumerate(["PickAndPlace(Left_Bread)", "PickAndPlace(Meat)", "PickAndPlace(Lettuce)"]):
        event(1.0 + 2 * i, "baxter", "start", label, claim=11 + i)
        event(2.0 + 2 * i, "baxter", "done", label, claim=11 + i)
    picking(5.5, {"Right_Bread": "pr2"})
    event(5.8, "baxter", "world_done", "PickAndPlace(Right_Bread)", reason="Right_Bread is at its place")
    picking(6.0, {})  # the arm's retreat ended
    for node in tree.nodes:
        node.state.peer_done = True
    while not rospy.is_shutdown() and time.monotonic() < deadline + 60:
        states["baxter"].publish(tree_state_msg(tree, robot="baxter", cycle=1, busy=False, running="",
                                                threshold=0.1, stamp=rospy.Time.from_sec(t0 + 7.0)))
        time.sleep(0.1)
""")


@pytest.mark.timeout(200)
def test_a_step_whose_start_died_with_its_robot_is_the_robots_from_the_sims_record(ros_master, tmp_path):
    out = tmp_path / "run.json"
    monitor = ros_master.start(["rosrun", "multi_robot_task_tree", "run_monitor", "__name:=run_monitor",
                                "_robots:=pr2,baxter", f"_task:={TASK}", f"_scenario:={SCENARIO}", f"_json:={out}",
                                "_timeout:=90"], log=tmp_path / "monitor.log")
    player = subprocess.Popen([sys.executable, "-c", PLAYER, str(TASK)], env=ros_master.env,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        code = monitor.wait(timeout=150)
    finally:
        player.kill()
        said = player.communicate()[0]
    assert code == 0, (tmp_path / "monitor.log").read_text()[-3000:] + said[-2000:]
    run = json.loads(out.read_text())
    assert run["completed"] and run["violations"] == [], run
    (cut,) = [e for e in run["executions"] if e["robot"] == "pr2"]
    assert (cut["behavior"], cut.get("outcome", "done")) == ("PickAndPlace(Right_Bread)", "done"), run
    assert cut["start"] == pytest.approx(0.1, abs=1e-3) and cut["end"] == pytest.approx(6.0, abs=1e-3), run
    assert len(run["executions"]) == 4, run
