"""A careless operator, for the fault campaign: action goals sent to a robot's PickAndPlace server mid-step.

While the robot's own goal is active on ``/<robot>/pick_and_place``, this sends ``--count`` goals of its
own (``--every-s`` apart), as a ``rostopic pub`` or a stray client would, and prints one JSON line: how
each ended (its terminal state and text). The robot's step must not be preempted by them.

    python -m multi_robot_task_tree.ros.stray_goal --robot pr2 --object Bread --count 3

It is a test tool; robots never run it. ROS_MASTER_URI says which master.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import actionlib
import rospy
from actionlib_msgs.msg import GoalStatus, GoalStatusArray
from geometry_msgs.msg import Pose

from ..msg import PickAndPlaceAction, PickAndPlaceGoal

STATE_NAMES = {getattr(GoalStatus, name): name for name in (
    "PENDING", "ACTIVE", "PREEMPTED", "SUCCEEDED", "ABORTED", "REJECTED", "PREEMPTING", "RECALLING",
    "RECALLED", "LOST")}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="stray_goal", description=__doc__.split("\n\n")[0])
    parser.add_argument("--robot", required=True)
    parser.add_argument("--object", required=True, help="the object the stray goals name")
    parser.add_argument("--count", type=int, default=3)
    parser.add_argument("--every-s", type=float, default=2.0, help="wall seconds between stray goals")
    parser.add_argument("--timeout-s", type=float, default=240.0, help="give up after this long")
    args = parser.parse_args(rospy.myargv(argv if argv is not None else sys.argv)[1:])
    rospy.init_node("stray_goal", anonymous=True, disable_signals=True)
    action = f"/{args.robot}/pick_and_place"
    active = {"robot": False}

    def on_status(msg: GoalStatusArray) -> None:
        active["robot"] = any(s.status == GoalStatus.ACTIVE and not s.goal_id.id.startswith("/stray_goal")
                              for s in msg.status_list)

    rospy.Subscriber(f"{action}/status", GoalStatusArray, on_status, queue_size=10)
    client = actionlib.SimpleActionClient(action, PickAndPlaceAction)
    deadline = time.monotonic() + args.timeout_s
    outcomes: list[dict] = []
    if client.wait_for_server(rospy.Duration(args.timeout_s)):
        while len(outcomes) < args.count and time.monotonic() < deadline and not rospy.is_shutdown():
            if not active["robot"]:  # only while the robot's own step runs
                time.sleep(0.05)
                continue
            goal = PickAndPlaceGoal(object_name=args.object, place_pose=Pose())
            goal.place_pose.orientation.w = 1.0
            client.send_goal(goal)
            client.wait_for_result(rospy.Duration(10.0))
            state = client.get_state()
            outcomes.append({"state": STATE_NAMES.get(state, str(state)), "text": client.get_goal_status_text()})
            time.sleep(args.every_s)
    print(json.dumps({"robot": args.robot, "sent": len(outcomes), "outcomes": outcomes}), flush=True)
    rospy.signal_shutdown("done")
    return 0


if __name__ == "__main__":
    sys.exit(main())
