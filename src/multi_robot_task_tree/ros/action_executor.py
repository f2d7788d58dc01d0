"""Behaviours through actionlib: the controller's behaviour executor when a simulator (or a robot) runs.

The controller starts a behaviour and polls it each cycle; this adapter turns that into a goal on the
robot's action server for the leaf's behaviour (``/<robot>/<action_name>``, e.g.
``/pr2/pick_and_place``; the registry in ``behaviours/registry.py`` names the action and fills its
goal) and the goal's terminal state into a
:class:`~multi_robot_task_tree.behaviours.base.BehaviourResult`. The gripper position comes from the
``gripper_pose`` topic the sim publishes.
"""

from __future__ import annotations

import threading

import actionlib
import rospy
from actionlib_msgs.msg import GoalStatus
from geometry_msgs.msg import PoseStamped

from ..behaviours.base import BehaviourResult, Point
from ..behaviours.registry import REGISTRY, behaviour_for
from ..tree.nodes import Behaviour

TERMINAL = {GoalStatus.SUCCEEDED: "succeeded", GoalStatus.ABORTED: "aborted", GoalStatus.REJECTED: "rejected",
            GoalStatus.PREEMPTED: "preempted", GoalStatus.RECALLED: "recalled", GoalStatus.LOST: "lost"}


class ActionExecutor:
    """Runs a robot's leaves as goals of its action servers, one per registered behaviour with an action."""

    def __init__(self, robot: str, gripper_topic: str, server_timeout_s: float = 30.0):
        self.clients = {name: actionlib.SimpleActionClient(f"/{robot}/{b.action_name}", b.action_message("Action"))
                        for name, b in REGISTRY.items() if b.action_name}
        self.client: actionlib.SimpleActionClient | None = None  # the running leaf's
        self._lock = threading.Lock()
        self._gripper: Point | None = None
        self._sub = rospy.Subscriber(gripper_topic, PoseStamped, self._on_gripper, queue_size=1)
        self._running = False
        self._cancelled = False  # this robot asked for the running goal to be cancelled
        self.last_phase = ""
        for name, client in self.clients.items():
            if not client.wait_for_server(rospy.Duration(server_timeout_s)):
                raise RuntimeError(f"action server /{robot}/{REGISTRY[name].action_name} did not come up in "
                                   f"{server_timeout_s:g} s")

    def _on_gripper(self, msg: PoseStamped) -> None:
        p = msg.pose.position
        with self._lock:
            self._gripper = (p.x, p.y, p.z)

    def _on_feedback(self, feedback) -> None:
        self.last_phase = feedback.phase

    def wait_for_gripper(self, timeout_s: float = 30.0) -> bool:
        deadline = rospy.Time.now() + rospy.Duration(timeout_s)
        while self._gripper is None and not rospy.is_shutdown() and rospy.Time.now() < deadline:
            rospy.sleep(0.05)
        return self._gripper is not None

    def start(self, leaf: Behaviour, place: Point) -> None:
        behaviour = behaviour_for(leaf)
        if behaviour.name not in self.clients:
            raise RuntimeError(f"{behaviour.name} has no ROS action to run it with")
        goal = behaviour.action_message("Goal")()
        behaviour.fill_goal(goal, leaf.obj, place)
        self.client = self.clients[behaviour.name]
        self._running, self._cancelled = True, False
        self.client.send_goal(goal, feedback_cb=self._on_feedback)

    def poll(self) -> BehaviourResult | None:
        if not self._running:
            return None
        # The goal's status can read SUCCEEDED before its result has arrived; DONE means both are in.
        if self.client.simple_state != actionlib.SimpleGoalState.DONE:
            return None
        state = self.client.get_state()
        self._running = False
        result = self.client.get_result()
        if state == GoalStatus.SUCCEEDED and result is not None and result.success:
            return BehaviourResult(True)
        reason = result.reason if result is not None and result.reason else f"goal {TERMINAL[state]}"
        if state in (GoalStatus.PREEMPTED, GoalStatus.RECALLED) and not self._cancelled:
            # Cancelled, but not by this robot (a stray client, a cancel-all on the topic): the step
            # did not fail, and must not count against the robot's attempts at it.
            return BehaviourResult(False, f"{reason} (cancelled by another client)", counts_as_attempt=False)
        return BehaviourResult(False, reason)

    def gripper_position(self) -> Point:
        with self._lock:
            if self._gripper is None:
                raise RuntimeError("no gripper pose received yet")
            return self._gripper

    def cancel(self) -> None:
        if self._running and self.client is not None:
            self._cancelled = True
            self.client.cancel_goal()  # our own goal only: another client's goals are not ours to cancel
