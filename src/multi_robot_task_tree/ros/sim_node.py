"""The sim node: owns the one pybullet world, steps it, and serves PickAndPlace per robot over actionlib.

Parameters (private):
    ~scenario     scenario file (YAML)                                   required
    ~task         task file: its objects must all be in the scenario     optional
    ~gui          open the pybullet window (needs a display)             default false
    ~real_time_factor  simulated seconds per wall second; 0: as fast as it goes   default 1.0
    ~pose_hz      gripper and object pose topics, per simulated second   default 20
    ~vision       serve the PR2 head camera's detections from this process (ros/vision_node.py:
                  /vision/get_object_pose, /vision/list_objects, /vision/detections)   default false
    ~vision_rate, ~vision_model, ~vision_save   passed to the vision service
Topics:
    /clock                       rosgraph_msgs/Clock (every 10 ms of simulated time)
    /<robot>/gripper_pose        geometry_msgs/PoseStamped, the working gripper's tool frame
    /sim/object_poses            multi_robot_task_tree/ObjectPoses, ground truth (tests and analysis)
    /sim/object_holders          multi_robot_task_tree/ObjectHolders, which gripper holds what (the robots'
                                 world checks, ros/sim_world.py)
Actions:
    /<robot>/pick_and_place      multi_robot_task_tree/PickAndPlace (feedback: the motion's phase)

Physics runs in the node's main thread; each action goal runs in actionlib's thread and only starts,
polls and cancels its motion, which the world advances inside its own step.
"""

from __future__ import annotations

import sys
import threading
import time

import actionlib
import rospy
from geometry_msgs.msg import PoseStamped
from rosgraph_msgs.msg import Clock

from ..errors import InputError
from ..msg import ObjectHolders, ObjectPoses, PickAndPlaceAction, PickAndPlaceFeedback, PickAndPlaceResult
from ..scenario import check_starts_apart, check_task_against_scenario, load_scenario
from ..sim import PickAndPlaceMotion, World, check_scenario_reach
from ..tree.loader import load_task
from .cli import init_node, start_node
from .conversions import to_pose

CLOCK_PERIOD_S = 0.01
FRAME = "world"



class PickAndPlaceServer:
    """``/<robot>/pick_and_place``: one goal at a time, its phase as feedback, preemptable."""

    def __init__(self, world: World, robot: str):
        self.world = world
        self.robot = robot
        self.server = actionlib.SimpleActionServer(f"/{robot}/pick_and_place", PickAndPlaceAction,
                                                   execute_cb=self.execute, auto_start=False)
        self.server.start()

    def execute(self, goal) -> None:
        if not self.world.has_object(goal.object_name):
            reason = (f"unknown object {goal.object_name!r}; the world has "
                      f"{', '.join(sorted(self.world.object_names))}")
            self.server.set_aborted(PickAndPlaceResult(success=False, reason=reason), reason)
            return
        place = (goal.place_pose.position.x, goal.place_pose.position.y, goal.place_pose.position.z)
        with self.world.lock:
            motion = PickAndPlaceMotion(self.world, self.robot, goal.object_name, place)
        phase = None
        while not motion.done and not rospy.is_shutdown():
            if self.server.is_preempt_requested():
                motion.cancel("preempted")
                break
            if motion.phase is not None and motion.phase != phase:
                phase = motion.phase
                self.server.publish_feedback(PickAndPlaceFeedback(phase=str(phase)))
            time.sleep(0.005)
        while not motion.done and not rospy.is_shutdown():
            time.sleep(0.005)  # a cancelled motion ends at the next physics step
        result = motion.result
        if result is not None and result.success:
            self.server.set_succeeded(PickAndPlaceResult(success=True, reason=""))
        elif self.server.is_preempt_requested():
            self.server.set_preempted(PickAndPlaceResult(success=False, reason="preempted"))
        else:
            reason = result.reason if result is not None else "shut down"
            rospy.logwarn(f"{self.robot}: PickAndPlace({goal.object_name}) failed: {reason}")
            self.server.set_aborted(PickAndPlaceResult(success=False, reason=reason), reason)


class SimNode:
    def __init__(self, world: World, rate: float, pose_hz: float):
        self.world = world
        self.rate = rate
        self.pose_period = 1.0 / pose_hz
        self.clock_pub = rospy.Publisher("/clock", Clock, queue_size=10)
        self.object_pub = rospy.Publisher("/sim/object_poses", ObjectPoses, queue_size=10)
        self.holder_pub = rospy.Publisher("/sim/object_holders", ObjectHolders, queue_size=10)
        self.gripper_pubs = {robot: rospy.Publisher(f"/{robot}/gripper_pose", PoseStamped, queue_size=10)
                             for robot in world.robot_names}
        self.servers = [PickAndPlaceServer(world, robot) for robot in world.robot_names]
        self._next_clock = 0.0
        self._next_pose = 0.0
        self.stop = threading.Event()

    def publish(self) -> None:
        now = self.world.sim_time
        stamp = rospy.Time.from_sec(now)
        if now >= self._next_clock:
            self._next_clock = now + CLOCK_PERIOD_S
            self.clock_pub.publish(Clock(clock=stamp))
        if now >= self._next_pose:
            self._next_pose = now + self.pose_period
            with self.world.lock:
                grippers = {robot: self.world.gripper_pose(robot) for robot in self.world.robot_names}
                objects = self.world.object_poses()
                holders = {name: self.world.held_by(name) for name in objects}
            for robot, (position, orientation) in grippers.items():
                msg = PoseStamped(pose=to_pose(position, orientation))
                msg.header.stamp, msg.header.frame_id = stamp, FRAME
                self.gripper_pubs[robot].publish(msg)
            poses = ObjectPoses(names=sorted(objects))
            poses.header.stamp, poses.header.frame_id = stamp, FRAME
            poses.poses = [to_pose(*objects[name]) for name in poses.names]
            self.object_pub.publish(poses)
            held = sorted(name for name, robot in holders.items() if robot is not None)
            holding = ObjectHolders(objects=held, robots=[holders[name] for name in held])
            holding.header.stamp, holding.header.frame_id = stamp, FRAME
            self.holder_pub.publish(holding)

    def spin(self) -> None:
        """Step physics so simulated time runs ``rate`` times faster than the wall clock."""
        wall0, sim0 = time.monotonic(), self.world.sim_time
        while not rospy.is_shutdown() and not self.stop.is_set():
            if self.rate > 0:
                ahead = (self.world.sim_time - sim0) - (time.monotonic() - wall0) * self.rate
                if ahead > 0:
                    time.sleep(min(ahead / self.rate, 0.01))
                    continue
            with self.world.lock:
                self.world.step()
            self.publish()


def main(argv: list[str] | None = None) -> int:
    start_node("sim_node", __doc__, argv)
    init_node("sim")
    try:
        scenario_file = rospy.get_param("~scenario")
    except KeyError:
        print("sim_node: error: missing required parameter ~scenario", file=sys.stderr)
        return 2
    rate = float(rospy.get_param("~real_time_factor", 1.0))
    if rate < 0:
        print(f"sim_node: error: ~real_time_factor: must be >= 0 (0: as fast as it goes), got {rate:g}",
              file=sys.stderr)
        return 2
    try:
        scenario = load_scenario(scenario_file)
        task_file = rospy.get_param("~task", "")
        if task_file:
            check_task_against_scenario(load_task(task_file), scenario)
        check_starts_apart(scenario)
        check_scenario_reach(scenario)
        world = World(scenario, gui=bool(rospy.get_param("~gui", False)))
    except InputError as err:
        print(f"sim_node: error: {err}", file=sys.stderr)
        return 2
    node = SimNode(world, rate, float(rospy.get_param("~pose_hz", 20.0)))
    rospy.loginfo(f"sim: {scenario.name} with {', '.join(world.robot_names)}; "
                  f"{len(world.object_names)} objects; real-time factor {rate:g}")
    vision = None
    if rospy.get_param("~vision", False):
        from ..vision.frames import world_render_fn
        from .vision_node import attach_vision

        try:
            vision = attach_vision(world_render_fn(world))
        except InputError as err:
            rospy.logfatal(f"sim: vision: {err}")
            print(f"sim_node: error: {err}", file=sys.stderr)
            world.close()
            return 2
    try:
        node.spin()
    finally:
        if vision is not None:
            vision.shutdown()
        world.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
