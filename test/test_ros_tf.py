"""What a ROS user sees of the sim, through a real master: TF from /<robot>/joint_states and Debian's
robot_state_publisher, the frames the sim adds (table, objects, places, the robots' bases), the head
camera's optical frame against its CameraInfo, and the action server's one-goal-at-a-time policy against
stray goals (``rostopic pub`` and a second client)."""

from __future__ import annotations

import math

import pytest
from ros_session import ROOT, RosSession

pytestmark = pytest.mark.slow  # a roscore, the sim, robot_state_publisher

SCENARIO = ROOT / "config/scenarios/simple_1.yaml"

CLIENT = r'''
import json, math, subprocess, sys, threading, time
import actionlib, numpy as np, rospy, tf2_ros
from actionlib_msgs.msg import GoalStatus, GoalStatusArray
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import CameraInfo, Image
from tf2_msgs.msg import TFMessage
from multi_robot_task_tree.msg import ObjectPoses, PickAndPlaceAction, PickAndPlaceActionResult, PickAndPlaceGoal
from multi_robot_task_tree.ros.conversions import image_array

rospy.init_node("tf_check")
buffer = tf2_ros.Buffer(rospy.Duration(120))
listener = tf2_ros.TransformListener(buffer)
lock = threading.Lock()
grippers, objects, statuses, results = [], [], {}, {}
moving = threading.Event()

def on_gripper(msg, robot):
    with lock:
        if moving.is_set():
            grippers.append((robot, msg.header.stamp, msg.pose.position))
rospy.Subscriber("/pr2/gripper_pose", PoseStamped, on_gripper, "pr2")
rospy.Subscriber("/baxter/gripper_pose", PoseStamped, on_gripper, "baxter")

def on_objects(msg):
    with lock:
        if moving.is_set():
            objects.append((msg.header.stamp, dict(zip(msg.names, [p.position for p in msg.poses]))))
rospy.Subscriber("/sim/object_poses", ObjectPoses, on_objects)

published = {"pr2": set(), "baxter": set()}  # stamps at which robot_state_publisher sent each robot's arm
arm_link = {"pr2/r_gripper_palm_link": "pr2", "baxter/right_gripper_base": "baxter"}
def on_tf(msg):
    for t in msg.transforms:
        if t.child_frame_id in arm_link:
            published[arm_link[t.child_frame_id]].add(t.header.stamp)
rospy.Subscriber("/tf", TFMessage, on_tf)

def on_status(msg):
    for s in msg.status_list:
        statuses.setdefault(s.goal_id.id, set()).add((s.status, s.text))
rospy.Subscriber("/pr2/pick_and_place/status", GoalStatusArray, on_status)
rospy.Subscriber("/pr2/pick_and_place/result", PickAndPlaceActionResult,
                 lambda m: results.__setitem__(m.status.goal_id.id, (m.status.status, m.result.reason)))

def lookup(target, source, stamp):
    t = buffer.lookup_transform(target, source, stamp, rospy.Duration(5.0))
    v = t.transform.translation
    return (v.x, v.y, v.z)

def worst(samples):
    return max(samples) if samples else None

out = {"t": {}}
t0 = time.time()
mark = lambda what: out["t"].__setitem__(what, [round(time.time() - t0, 1), round(rospy.get_time(), 1)])
# the static frames, and the robot trees joined to world
for frame in ["table", "place/Lettuce", "object/Lettuce", "pr2/base_link", "baxter/base_link",
              "pr2/r_gripper_tool_frame", "baxter/right_gripper_tool", "pr2/head_camera_optical_frame"]:
    buffer.lookup_transform("world", frame, rospy.Time(0), rospy.Duration(30.0))
out["table"] = lookup("world", "table", rospy.Time(0))
out["place_Lettuce"] = lookup("world", "place/Lettuce", rospy.Time(0))
mark("frames")

# the camera: each object's TF position projected through CameraInfo lands on the object in the depth image
depth = rospy.wait_for_message("/pr2/head_camera/depth/image_raw", Image, timeout=60)
info = rospy.wait_for_message("/pr2/head_camera/depth/camera_info", CameraInfo, timeout=60)
image = image_array(depth, "depth")
fx, cx, fy, cy = info.K[0], info.K[2], info.K[4], info.K[5]
seen = {}
for name in ["Left_Bread", "Meat", "Lettuce", "Right_Bread"]:
    x, y, z = lookup(depth.header.frame_id, "object/" + name, depth.header.stamp)
    u, v = int(round(fx * x / z + cx)), int(round(fy * y / z + cy))
    seen[name] = [u, v, z, float(image[v, u]) if 0 <= u < info.width and 0 <= v < info.height else None]
out["camera_frame"] = depth.header.frame_id
mark("camera")
out["seen"] = seen

# the PR2 moves Lettuce; stray goals come while it does
client = actionlib.SimpleActionClient("/pr2/pick_and_place", PickAndPlaceAction)
stray = actionlib.SimpleActionClient("/pr2/pick_and_place", PickAndPlaceAction)
assert client.wait_for_server(rospy.Duration(60)) and stray.wait_for_server(rospy.Duration(60))
phases = []
goal = PickAndPlaceGoal(object_name="Lettuce")
goal.place_pose.position.x, goal.place_pose.position.y, goal.place_pose.position.z = -0.40, 0.05, 0.65
goal.place_pose.orientation.w = 1.0
moving.set()
client.send_goal(goal, feedback_cb=lambda f: phases.append(f.phase))
deadline = time.time() + 60
while "lift" not in phases and time.time() < deadline:
    time.sleep(0.02)
out["phase_at_stray"] = phases[-1] if phases else None
stray.send_goal(PickAndPlaceGoal(object_name="Right_Bread"))
pub = subprocess.run(["rostopic", "pub", "-1", "/pr2/pick_and_place/goal",
                      "multi_robot_task_tree/PickAndPlaceActionGoal",
                      "{goal_id: {id: stray_pub}, goal: {object_name: Right_Bread, place_pose: {orientation: {w: 1}}}}"],
                     capture_output=True, text=True, timeout=60)
out["pub_rc"] = pub.returncode
stray.wait_for_result(rospy.Duration(30))
out["stray_client"] = [stray.get_state(), stray.get_result().reason if stray.get_result() else None]
out["phases_after_stray"] = list(phases)
client.wait_for_result(rospy.Duration(120))
moving.clear()
mark("motion")
out["main"] = [client.get_state(), client.get_result().reason if client.get_result() else None, phases]
time.sleep(1.0)
out["stray_pub_status"] = sorted(statuses.get("stray_pub", []))
out["stray_pub_result"] = results.get("stray_pub")
final = rospy.wait_for_message("/sim/object_poses", ObjectPoses, timeout=30)
p = final.poses[final.names.index("Lettuce")].position
out["lettuce_final"] = (p.x, p.y, p.z)

# every gripper pose and every object pose sampled during the motion, against TF at its own stamp
with lock:
    grippers, objects = list(grippers), list(objects)
frame = {"pr2": "pr2/r_gripper_tool_frame", "baxter": "baxter/right_gripper_tool"}
errors = {"pr2": [], "baxter": []}
interpolated = {"pr2": [], "baxter": []}
for robot, stamp, pos in grippers:
    error = math.dist(lookup("world", frame[robot], stamp), (pos.x, pos.y, pos.z))
    # robot_state_publisher keeps one joint state in its queue: on a busy machine it drops some, and TF
    # then interpolates between the ones it kept; those lookups are counted apart
    (errors if stamp in published[robot] else interpolated)[robot].append(error)
out["interpolated"] = {r: [len(e), worst(e)] for r, e in interpolated.items()}
object_errors = {}
for stamp, poses in objects:
    for name, pos in poses.items():
        object_errors.setdefault(name, []).append(math.dist(lookup("world", "object/" + name, stamp),
                                                            (pos.x, pos.y, pos.z)))
pr2_path = [(p.x, p.y, p.z) for r, _, p in grippers if r == "pr2"]
out["gripper_samples"] = {r: len(e) for r, e in errors.items()}
out["gripper_error"] = {r: worst(e) for r, e in errors.items()}
out["gripper_travel"] = max(math.dist(a, pr2_path[0]) for a in pr2_path)
out["object_samples"] = sum(len(e) for e in object_errors.values())
out["object_error"] = {n: worst(e) for n, e in object_errors.items()}
mark("end")
print(json.dumps(out))
'''


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    ros = RosSession(tmp_path_factory.mktemp("ros_tf"))
    try:
        # a slow clock: the stray goals (rostopic starts in seconds on a busy machine) must come while the
        # step runs
        ros.start_sim(SCENARIO, real_time_factor=0.5, vision_rate=4)
        yield ros
    finally:
        ros.close()


@pytest.fixture(scope="module")
def checked(session):
    return session.run_client(CLIENT, timeout=240)


@pytest.mark.timeout(400)
def test_tf_of_grippers_and_objects_agrees_with_the_pose_topics_within_5_mm(checked):
    # every gripper pose during the PR2's motion, looked up at its stamp where robot_state_publisher
    # published that instant (the few it dropped under load are interpolated by TF: reported, not judged)
    assert checked["gripper_samples"]["pr2"] > 20 and checked["gripper_samples"]["baxter"] > 20, checked
    assert checked["gripper_travel"] > 0.15  # the PR2's gripper moved: TF followed a moving arm
    for robot, error in checked["gripper_error"].items():
        assert error < 0.005, (robot, error, checked["interpolated"])
    assert checked["object_samples"] > 40
    assert set(checked["object_error"]) == {"Left_Bread", "Meat", "Lettuce", "Right_Bread"}
    for name, error in checked["object_error"].items():
        assert error < 0.005, (name, error)


@pytest.mark.timeout(400)
def test_the_sim_frames_sit_where_the_scenario_says(checked):
    assert checked["table"] == pytest.approx([0.0, 0.0, 0.62])
    x, y, _ = checked["place_Lettuce"]
    assert (x, y) == pytest.approx((-0.40, 0.05))


@pytest.mark.timeout(400)
def test_the_camera_optical_frame_and_camera_info_put_each_object_on_its_pixels(checked):
    assert checked["camera_frame"] == "pr2/head_camera_optical_frame"
    for name, (u, v, z, depth) in checked["seen"].items():
        assert depth is not None, (name, u, v)
        # the pixel under the object's centre shows the object's surface: in front of the centre, by no
        # more than the object's size, never the table behind it
        assert 0.0 <= z - depth < 0.08, (name, z, depth)


@pytest.mark.timeout(400)
def test_stray_goals_are_rejected_with_a_reason_and_the_running_step_goes_on(checked):
    assert checked["phase_at_stray"] == "lift" and checked["pub_rc"] == 0
    state, reason = checked["stray_client"]
    assert state == 5, checked["stray_client"]  # REJECTED
    assert "busy with PickAndPlace(Lettuce)" in reason and "rejected" in reason
    assert any(status == 5 and "busy" in text for status, text in checked["stray_pub_status"]), checked
    assert checked["stray_pub_result"][0] == 5 and "busy" in checked["stray_pub_result"][1]
    state, reason, phases = checked["main"]
    assert state == 3 and reason == "", checked["main"]  # SUCCEEDED
    assert phases[-1] == "retreat" and "place" in phases
    assert math.hypot(checked["lettuce_final"][0] + 0.40, checked["lettuce_final"][1] - 0.05) < 0.02
