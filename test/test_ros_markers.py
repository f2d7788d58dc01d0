"""The task_markers node through a real master: a robot's tree state and a teammate's claim event in,
/task_markers out, each object in its step's state with the robot's name, in its TF frame."""

from __future__ import annotations

import pytest
from ros_session import ROOT, RosSession

from multi_robot_task_tree.analysis.step_states import STATE_COLOURS, StepState

pytestmark = pytest.mark.slow  # a roscore and the markers node

CLIENT = r'''
import json, sys, time
import rospy
from multi_robot_task_tree.msg import NodeState, TaskEvent, TreeState
from multi_robot_task_tree.tree.loader import load_task
from visualization_msgs.msg import MarkerArray

rospy.init_node("markers_check")
tree = load_task(sys.argv[1])
cup = tree.by_label["PickAndPlace(Cup)"].id
bread = tree.by_label["PickAndPlace(Left_Bread)"].id
state_pub = rospy.Publisher("/pr2/task_tree/state", TreeState, queue_size=10)
event_pub = rospy.Publisher("/baxter/task_tree/events", TaskEvent, queue_size=10)
got = []
rospy.Subscriber("/task_markers", MarkerArray, lambda m: got.append(m))
deadline = time.time() + 60
while (state_pub.get_num_connections() < 1 or event_pub.get_num_connections() < 1) and time.time() < deadline:
    time.sleep(0.05)
state = TreeState(robot="pr2", cycle=1, busy=True, running=cup)
state.header.stamp = rospy.Time.now()
state.nodes = [NodeState(id=n.id, label=n.label, kind=n.kind, active=n.id == cup, peer_active=n.id == cup,
                         owner="pr2" if n.id == cup else "") for n in tree.nodes]
claim = TaskEvent(robot="baxter", kind="claim", node=bread, label="PickAndPlace(Left_Bread)", claim=1)
claim.header.stamp = rospy.Time.now()
found = {}
while time.time() < deadline:
    state_pub.publish(state)
    event_pub.publish(claim)
    time.sleep(0.3)
    if got:
        labels = {m.text: m for m in got[-1].markers if m.ns == "labels"}
        if "Cup: running on pr2" in labels and "Left_Bread: held by baxter" in labels:
            break
last = got[-1]
out = {"labels": sorted(m.text for m in last.markers if m.ns == "labels"),
       "summary": [m.text for m in last.markers if m.ns == "task"],
       "colours": {m.header.frame_id: [m.color.r, m.color.g, m.color.b] for m in last.markers if m.ns == "objects"},
       "frames": sorted({m.header.frame_id for m in last.markers}),
       "locked": all(m.frame_locked for m in last.markers)}
print(json.dumps(out))
'''


@pytest.mark.timeout(200)
def test_each_object_is_drawn_in_its_steps_state_with_the_robots_name(tmp_path):
    ros = RosSession(tmp_path)
    try:
        node = ros.start(["rosrun", "multi_robot_task_tree", "task_markers", "_robots:=pr2,baxter"], "markers")
        ros.wait_for_topic("/task_markers", proc=node, name="markers")
        out = ros.run_client(CLIENT, str(ROOT / "config/tasks/tea_time.yaml"), timeout=150)
    finally:
        ros.close()
    assert "Cup: running on pr2" in out["labels"], out
    assert "Left_Bread: held by baxter" in out["labels"]  # from its claim event: no state says so yet
    assert "Tea: waiting" in out["labels"]
    assert out["summary"] == ["0 of 7 steps done; running: Cup (pr2)"]
    assert out["colours"]["object/Cup"] == pytest.approx(STATE_COLOURS[StepState.RUNNING][:3], abs=1e-6)
    assert out["colours"]["object/Left_Bread"] == pytest.approx(STATE_COLOURS[StepState.HELD][:3], abs=1e-6)
    assert out["colours"]["object/Tea"] == pytest.approx(STATE_COLOURS[StepState.WAITING][:3], abs=1e-6)
    assert {"object/Cup", "place/Cup", "table"} <= set(out["frames"]) and out["locked"]
