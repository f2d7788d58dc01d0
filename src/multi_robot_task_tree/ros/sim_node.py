"""The sim node: owns the one pybullet world, steps it, publishes what a robot's drivers would, and serves
PickAndPlace per robot over actionlib.

Parameters (private):
    ~scenario          scenario file (YAML)                                   required
    ~task              task file: its objects must all be in the scenario     optional
    ~gui               open the pybullet window (needs a display)             default false
    ~real_time_factor  simulated seconds per wall second; 0: as fast as it goes   default 1.0
    ~pose_hz           pose, joint-state and TF topics, per simulated second  default 20
    ~vision_rate       head-camera frames per second (at most, of the wall and of the simulated clock),
                       rendered only while someone subscribes to a camera topic (a TinyRenderer frame
                       costs about a quarter of a second)   default 2
Topics:
    /clock                               rosgraph_msgs/Clock (every 10 ms of simulated time)
    /<robot>/joint_states                sensor_msgs/JointState: every movable joint of the robot's URDF
                                         (robot_state_publisher turns it into the robot's TF frames)
    /<robot>/gripper_pose                geometry_msgs/PoseStamped, the working gripper's tool frame
    /sim/object_poses                    multi_robot_task_tree/ObjectPoses, ground truth (tests and analysis)
    /sim/object_holders                  multi_robot_task_tree/ObjectHolders, which gripper holds what (the
                                         robots' world checks, ros/sim_world.py), with the poses' stamp
    /tf, /tf_static                      world -> <robot>/base_footprint, table, place/<object> (static) and
                                         object/<object> (ros/frames.py names them)
    /sim/scene                           visualization_msgs/MarkerArray, latched: the table, for rviz
    /<robot>/head_camera/frustum         visualization_msgs/Marker, latched: the camera's view pyramid
    /<robot>/head_camera/rgb/image_raw   sensor_msgs/Image rgb8         } as a Kinect driver publishes
    /<robot>/head_camera/depth/image_raw sensor_msgs/Image 32FC1 metres } them, stamped in the optical
    /<robot>/head_camera/{rgb,depth}/camera_info  sensor_msgs/CameraInfo } frame <robot>/head_camera_optical_frame
Actions:
    /<robot>/pick_and_place      multi_robot_task_tree/PickAndPlace (feedback: the motion's phase); one goal
                                 at a time: a goal sent while another runs is rejected, with the reason

Physics runs in the node's main thread, and so does the camera (between two physics steps, so a frame
shows one instant); each action goal runs in a thread of its own and only starts, polls and cancels its
motion, which the world advances inside its own step.
"""

from __future__ import annotations

import math
import sys
import threading
import time

import actionlib
import rospy
import tf2_ros
from actionlib_msgs.msg import GoalStatus
from geometry_msgs.msg import PoseStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from ..errors import InputError
from ..msg import ObjectHolders, ObjectPoses, PickAndPlaceAction, PickAndPlaceFeedback, PickAndPlaceResult
from ..scenario import check_starts_apart, check_task_against_scenario, load_scenario
from ..sim import PickAndPlaceMotion, World, check_scenario_reach
from ..sim.robots import model_for
from ..sim.table import LEG_SIZE, TABLE_COLOUR, TABLE_THICKNESS
from ..table import TABLE
from ..tree.loader import load_task
from . import frames
from .cli import init_node, start_node
from .conversions import camera_info_msg, frustum_marker, image_msg, to_pose, to_transform
from .team import ACTION, GRIPPER_POSE, HEAD_CAMERA, JOINT_STATES, robot_topic

CLOCK_PERIOD_S = 0.01
POLL_S = 0.005  # how often a goal's thread looks at its motion (wall seconds)
# Wall seconds at least between two joint-state instants. After a stall (a camera frame, a busy machine)
# the sim catches up on its real-time factor; without a gap the catch-up would send a burst of joint
# states, and robot_state_publisher (queue of one) would drop some, leaving TF to interpolate.
MIN_STATE_GAP_S = 0.003
FRUSTUM_DEPTH_M = 1.4  # how far rviz draws the camera's view pyramid: past the far edge of the table


def yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


class PickAndPlaceServer:
    """``/<robot>/pick_and_place``: one goal at a time, its phase as feedback, cancelled by a cancel request.

    actionlib's SimpleActionServer would preempt the running goal for any newer one, so a stray
    ``rostopic pub .../goal`` (or a second client) would abort a step the team believes under way. This
    server keeps the goal it runs: a goal that arrives meanwhile is rejected at once, with a reason that
    names the running goal, and the running step goes on untouched. Cancel requests are honoured (the
    robot node cancels its own goal when it stops).
    """

    def __init__(self, world: World, robot: str):
        self.world = world
        self.robot = robot
        self._lock = threading.Lock()
        self._current = None  # the ServerGoalHandle being executed
        self._cancelled = threading.Event()
        self.rejected = 0
        self.server = actionlib.ActionServer(robot_topic(robot, ACTION), PickAndPlaceAction,
                                             goal_cb=self.on_goal, cancel_cb=self.on_cancel, auto_start=False)
        self.server.start()

    # actionlib calls both callbacks with its own lock held: they decide and hand over, never block
    def on_goal(self, handle) -> None:
        goal = handle.get_goal()
        with self._lock:
            if self._current is not None:
                running = self._current.get_goal()
                reason = (f"{self.robot} is busy with PickAndPlace({running.object_name}) "
                          f"(goal {self._current.get_goal_id().id}); one goal at a time, so this one is "
                          f"rejected and the running one goes on")
                self.rejected += 1
                rospy.logwarn(f"{self.robot}: rejected a PickAndPlace({goal.object_name}) goal "
                              f"({handle.get_goal_id().id}): {reason}")
                handle.set_rejected(PickAndPlaceResult(success=False, reason=reason), reason)
                return
            self._current = handle
            self._cancelled.clear()
            handle.set_accepted()
        threading.Thread(target=self._run, args=(handle,), name=f"{self.robot}_pick_and_place",
                         daemon=True).start()

    def on_cancel(self, handle) -> None:
        with self._lock:
            if self._current is not None and handle.get_goal_id().id == self._current.get_goal_id().id:
                self._cancelled.set()

    def _finish(self, handle, status: int, reason: str) -> None:
        # free the slot before the client hears the result: its next goal may follow at once. (Not under
        # our lock: set_* takes actionlib's, and the callbacks take ours inside actionlib's.)
        with self._lock:
            self._current = None
        result = PickAndPlaceResult(success=status == GoalStatus.SUCCEEDED, reason=reason)
        if status == GoalStatus.SUCCEEDED:
            handle.set_succeeded(result, reason)
        elif status == GoalStatus.PREEMPTED:
            handle.set_canceled(result, reason)
        else:
            handle.set_aborted(result, reason)

    def _run(self, handle) -> None:
        """Execute the goal; whatever goes wrong ends it (aborted, with the error), never leaves it hanging."""
        try:
            self._execute(handle)
        except Exception as err:  # noqa: BLE001 - reported to the client and the log, the node goes on
            rospy.logerr(f"{self.robot}: PickAndPlace goal {handle.get_goal_id().id} failed inside the sim: "
                         f"{type(err).__name__}: {err}")
            with self._lock:
                running = self._current is handle
            if running:
                self._finish(handle, GoalStatus.ABORTED, f"the sim failed: {type(err).__name__}: {err}")

    def _execute(self, handle) -> None:
        goal = handle.get_goal()
        if not self.world.has_object(goal.object_name):
            reason = (f"unknown object {goal.object_name!r}; the world has "
                      f"{', '.join(sorted(self.world.object_names))}")
            self._finish(handle, GoalStatus.ABORTED, reason)
            return
        place = (goal.place_pose.position.x, goal.place_pose.position.y, goal.place_pose.position.z)
        with self.world.lock:
            motion = PickAndPlaceMotion(self.world, self.robot, goal.object_name, place)
        phase = None
        cancelled = False
        while not motion.done and not rospy.is_shutdown():
            if self._cancelled.is_set() and not cancelled:
                motion.cancel("cancelled")
                cancelled = True
            if motion.phase is not None and motion.phase != phase:
                phase = motion.phase
                handle.publish_feedback(PickAndPlaceFeedback(phase=str(phase)))
            time.sleep(POLL_S)  # a cancelled motion ends at the next physics step
        result = motion.result
        if result is not None and result.success:
            self._finish(handle, GoalStatus.SUCCEEDED, "")
        elif cancelled:
            self._finish(handle, GoalStatus.PREEMPTED, "cancelled by its client")
        else:
            reason = result.reason if result is not None else "shut down"
            rospy.logwarn(f"{self.robot}: PickAndPlace({goal.object_name}) failed: {reason}")
            self._finish(handle, GoalStatus.ABORTED, reason)


class HeadCameraPublisher:
    """A robot's head Kinect as its driver would publish it: RGB, depth and both CameraInfos, one stamp.

    Renders only while a camera topic has a subscriber, at most ``rate`` frames per second of either
    clock: per wall second, because a TinyRenderer frame holds the world for about a quarter of a
    second (a fast sim would otherwise spend itself rendering); per simulated second, because a sim
    slowed down (a busy machine) would otherwise render many frames per simulated second and slow
    itself down further.
    """

    def __init__(self, world: World, robot: str, rate: float):
        model = model_for(robot)
        assert model is not None and model.camera_optical_frame is not None
        self.world = world
        self.robot = robot
        self.period = 1.0 / rate if rate > 0 else math.inf
        self.frame_id = frames.robot_frame(robot, model.camera_optical_frame)
        ns = robot_topic(robot, HEAD_CAMERA)
        self.rgb_pub = rospy.Publisher(f"{ns}/rgb/image_raw", Image, queue_size=1)
        self.depth_pub = rospy.Publisher(f"{ns}/depth/image_raw", Image, queue_size=1)
        self.rgb_info_pub = rospy.Publisher(f"{ns}/rgb/camera_info", CameraInfo, queue_size=1)
        self.depth_info_pub = rospy.Publisher(f"{ns}/depth/camera_info", CameraInfo, queue_size=1)
        self._pubs = (self.rgb_pub, self.depth_pub, self.rgb_info_pub, self.depth_info_pub)
        self._next = 0.0  # wall clock
        self._next_sim = 0.0
        self.frames = 0
        # what the camera sees, for rviz: latched once, drawn in the optical frame (no rendering needed)
        self.frustum_pub = rospy.Publisher(f"{ns}/frustum", Marker, queue_size=1, latch=True)
        k = world.camera_intrinsics()
        self.frustum_pub.publish(frustum_marker(k.width, k.height, k.fx, k.fy, k.cx, k.cy, self.frame_id,
                                                FRUSTUM_DEPTH_M))

    def due(self) -> bool:
        return (time.monotonic() >= self._next and self.world.sim_time >= self._next_sim
                and any(pub.get_num_connections() for pub in self._pubs))

    def publish(self, stamp) -> None:
        frame = self.world.render_head_camera(robot=self.robot, segmentation=False)
        # the next frame a period after this one is done: the world is held while a frame renders, so a
        # period counted from the start would leave physics only what the rendering does not take
        self._next = time.monotonic() + self.period
        self._next_sim = self.world.sim_time + self.period
        k = frame.intrinsics
        self.rgb_pub.publish(image_msg(frame.rgb, "rgb8", stamp, self.frame_id))
        self.depth_pub.publish(image_msg(frame.depth, "32FC1", stamp, self.frame_id))
        info = camera_info_msg(k.width, k.height, k.fx, k.fy, k.cx, k.cy, stamp, self.frame_id)
        self.rgb_info_pub.publish(info)
        self.depth_info_pub.publish(info)
        self.frames += 1


class SimNode:
    def __init__(self, world: World, places: dict[str, tuple[float, float, float]], real_time_factor: float,
                 pose_hz: float, vision_rate: float):
        self.world = world
        self.real_time_factor = real_time_factor
        self.pose_period = 1.0 / pose_hz
        self.clock_pub = rospy.Publisher("/clock", Clock, queue_size=10)
        self.object_pub = rospy.Publisher("/sim/object_poses", ObjectPoses, queue_size=10)
        self.holder_pub = rospy.Publisher("/sim/object_holders", ObjectHolders, queue_size=10)
        self.gripper_pubs = {robot: rospy.Publisher(robot_topic(robot, GRIPPER_POSE), PoseStamped, queue_size=10)
                             for robot in world.robot_names}
        self.joint_pubs = {robot: rospy.Publisher(robot_topic(robot, JOINT_STATES), JointState, queue_size=10)
                           for robot in world.robot_names}
        self.tf = tf2_ros.TransformBroadcaster()
        self.tf_static = tf2_ros.StaticTransformBroadcaster()
        self.scene_pub = rospy.Publisher("/sim/scene", MarkerArray, queue_size=1, latch=True)
        self.scene_pub.publish(scene_markers())
        self.servers = [PickAndPlaceServer(world, robot) for robot in world.robot_names]
        self.cameras = [HeadCameraPublisher(world, robot, vision_rate) for robot in world.robot_names
                        if (m := model_for(robot)) is not None and m.camera_optical_frame is not None]
        self._next_clock = 0.0
        self._next_pose = 0.0
        self._last_state_wall = -math.inf
        self.stop = threading.Event()
        self.publish_static(places)

    def publish_static(self, places: dict[str, tuple[float, float, float]]) -> None:
        """The frames that never move, in one latched message (a second one would replace the first)."""
        stamp = rospy.Time.from_sec(self.world.sim_time)
        transforms = [to_transform(frames.WORLD, frames.TABLE, (0.0, 0.0, TABLE.top_z), (0, 0, 0, 1), stamp)]
        for robot in self.world.robot_names:
            base, yaw = self.world.base_pose(robot)
            transforms.append(to_transform(frames.WORLD, frames.robot_frame(robot, frames.ROBOT_ROOT), base,
                                           yaw_quat(yaw), stamp))
        for name, place in places.items():
            transforms.append(to_transform(frames.WORLD, frames.place_frame(name),
                                           self.world.place_target(name, place), (0, 0, 0, 1), stamp))
        self.tf_static.sendTransform(transforms)

    def publish_state(self, stamp) -> None:
        """Joint states, gripper and object poses, object frames: one consistent instant, one stamp."""
        with self.world.lock:
            joints = {robot: self.world.joint_states(robot) for robot in self.world.robot_names}
            grippers = {robot: self.world.gripper_pose(robot) for robot in self.world.robot_names}
            objects = self.world.object_poses()
            holders = {name: self.world.held_by(name) for name in objects}
            pickers = {name: self.world.picking(name) for name in objects}
        for robot, states in joints.items():
            msg = JointState(name=[n for n, _, _ in states], position=[q for _, q, _ in states],
                             velocity=[v for _, _, v in states])
            msg.header.stamp = stamp
            self.joint_pubs[robot].publish(msg)
        for robot, (position, orientation) in grippers.items():
            msg = PoseStamped(pose=to_pose(position, orientation))
            msg.header.stamp, msg.header.frame_id = stamp, frames.WORLD
            self.gripper_pubs[robot].publish(msg)
        poses = ObjectPoses(names=sorted(objects))
        poses.header.stamp, poses.header.frame_id = stamp, frames.WORLD
        poses.poses = [to_pose(*objects[name]) for name in poses.names]
        self.object_pub.publish(poses)
        held = sorted(name for name, robot in holders.items() if robot is not None)
        picked = sorted(name for name, robot in pickers.items() if robot is not None)
        holding = ObjectHolders(objects=held, robots=[holders[name] for name in held],
                                picked_objects=picked, picking_robots=[pickers[name] for name in picked])
        holding.header.stamp, holding.header.frame_id = stamp, frames.WORLD
        self.holder_pub.publish(holding)
        self.tf.sendTransform([to_transform(frames.WORLD, frames.object_frame(name), *objects[name], stamp)
                               for name in poses.names])

    def publish(self) -> None:
        now = self.world.sim_time
        stamp = rospy.Time.from_sec(now)
        if now >= self._next_clock:
            self._next_clock = now + CLOCK_PERIOD_S
            self.clock_pub.publish(Clock(clock=stamp))
        if now >= self._next_pose:
            self._next_pose = now + self.pose_period
            gap = time.monotonic() - self._last_state_wall
            if gap < MIN_STATE_GAP_S:
                time.sleep(MIN_STATE_GAP_S - gap)
            self._last_state_wall = time.monotonic()
            self.publish_state(stamp)
            # a frame is rendered only at an instant whose joint states and TF were just published, so the
            # optical frame and the robots' links are known at exactly the image's stamp (an extra joint
            # state in between would be dropped: robot_state_publisher skips one that follows the last
            # within its publish interval)
            for camera in self.cameras:
                if camera.due():
                    camera.publish(stamp)

    def spin(self) -> None:
        """Step physics so simulated time runs ``real_time_factor`` times faster than the wall clock."""
        wall0, sim0 = time.monotonic(), self.world.sim_time
        rtf = self.real_time_factor
        while not rospy.is_shutdown() and not self.stop.is_set():
            if rtf > 0:
                ahead = (self.world.sim_time - sim0) - (time.monotonic() - wall0) * rtf
                if ahead > 0:
                    time.sleep(min(ahead / rtf, 0.01))
                    continue
            with self.world.lock:
                self.world.step()
            self.publish()


def scene_markers() -> MarkerArray:
    """The table (top and legs) for rviz, in the ``table`` frame: what no URDF describes."""
    array = MarkerArray()
    half_x, half_y = TABLE.size[0] / 2, TABLE.size[1] / 2
    leg = TABLE.top_z - TABLE_THICKNESS
    boxes = [((0.0, 0.0, -TABLE_THICKNESS / 2), (TABLE.size[0], TABLE.size[1], TABLE_THICKNESS))]
    boxes += [((sx * (half_x - LEG_SIZE), sy * (half_y - LEG_SIZE), -TABLE_THICKNESS - leg / 2),
               (LEG_SIZE, LEG_SIZE, leg)) for sx in (-1, 1) for sy in (-1, 1)]
    for k, (centre, size) in enumerate(boxes):
        m = Marker()
        m.header.frame_id = frames.TABLE
        m.ns, m.id, m.type, m.action = "table", k, Marker.CUBE, Marker.ADD
        m.pose.position.x, m.pose.position.y, m.pose.position.z = centre
        m.pose.orientation.w = 1.0
        m.scale.x, m.scale.y, m.scale.z = size
        m.color = ColorRGBA(*TABLE_COLOUR)
        m.frame_locked = True
        array.markers.append(m)
    return array


def show_table(world: World) -> None:
    """In the pybullet window (its side panels are off): from the PR2's right, the table filling the view."""
    import pybullet as p

    p.resetDebugVisualizerCamera(cameraDistance=1.2, cameraYaw=0.0, cameraPitch=-52.0,
                                 cameraTargetPosition=(0.0, 0.0, TABLE.top_z), physicsClientId=world.client)


def main(argv: list[str] | None = None) -> int:
    start_node("sim_node", __doc__, argv)
    init_node("sim")
    try:
        scenario_file = rospy.get_param("~scenario")
    except KeyError:
        print("sim_node: error: missing required parameter ~scenario", file=sys.stderr)
        return 2
    real_time_factor = float(rospy.get_param("~real_time_factor", 1.0))
    if real_time_factor < 0:
        print(f"sim_node: error: ~real_time_factor: must be >= 0 (0: as fast as it goes), got "
              f"{real_time_factor:g}", file=sys.stderr)
        return 2
    gui = bool(rospy.get_param("~gui", False))
    try:
        scenario = load_scenario(scenario_file)
        task_file = rospy.get_param("~task", "")
        if task_file:
            check_task_against_scenario(load_task(task_file), scenario)
        check_starts_apart(scenario)
        check_scenario_reach(scenario)
        world = World(scenario, gui=gui)
    except InputError as err:
        print(f"sim_node: error: {err}", file=sys.stderr)
        return 2
    if gui:
        show_table(world)
    places = {name: tuple(spec.place) for name, spec in scenario.objects.items()}
    node = SimNode(world, places, real_time_factor, float(rospy.get_param("~pose_hz", 20.0)),
                   float(rospy.get_param("~vision_rate", 2.0)))
    rospy.loginfo(f"sim: {scenario.name} with {', '.join(world.robot_names)}; "
                  f"{len(world.object_names)} objects; real-time factor {real_time_factor:g}")
    try:
        node.spin()
    finally:
        world.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
