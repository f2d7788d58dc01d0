"""The robot node: one robot's task-tree controller as a rospy node in the robot's namespace.

Parameters (private):
    ~task          task file (YAML)                                        required
    ~scenario      scenario file (YAML): place poses, abilities            required
    ~robot         this robot's name                                       default: the namespace
    ~team_file     team file from make_team_keys (endpoints, public keys)  required unless ~plain
    ~run_keys      without ~team_file: the node that makes this run's keys (ros/run_keys.py); wait for them
    ~key           this robot's secret key file               default: <team dir>/<robot>.key_secret
    ~plain         plain ZeroMQ links, no authentication (logged)          default false
    ~team          with ~plain: every robot's endpoint, name@host:port,...
    ~loop_hz       update-loop rate, cycles per second                     default 20
    ~lease         seconds of silence before a teammate is presumed gone   default 2.0
    ~object_source where object poses come from: "vision" (the /vision/list_objects service, as the
                   PR2 did in the paper) or "ground_truth" (the sim's /sim/object_poses)   default ground_truth
    ~vision_period seconds between two looks through the vision service                  default 0.5
    ~check_reach   leave to teammates what this arm cannot reach (pybullet IK)   default true
    ~min_subscribers  start work only once this many nodes listen to ~state (the run monitor, the
                   recorder), so the record of the run has its first steps             default 0
Topics:
    ~state (= /<robot>/task_tree/state)  multi_robot_task_tree/TreeState, every cycle
Uses:
    /<robot>/pick_and_place (action), /<robot>/gripper_pose (geometry_msgs/PoseStamped)

The node is a thin adapter: the decisions are :class:`~multi_robot_task_tree.robot.controller.Controller`'s.
"""

from __future__ import annotations

import sys
import threading
import time

import rospy

from ..apps.kinematic_robot import team_links
from ..behaviours.base import carry_work, inverse_horizontal_distance
from ..errors import InputError
from ..msg import NodeState, ObjectPoses, TreeState
from ..peers.transport import PeerTransport
from ..robot.controller import Controller, ControllerParams
from ..scenario import check_task_against_scenario, load_scenario
from ..srv import ListObjects
from ..tree.loader import load_task
from ..tree.nodes import Behaviour
from .action_executor import ActionExecutor
from .cli import init_node, start_node
from .run_keys import use_run_keys

PROG = "robot_node"


class ObjectPoseCache:
    """The latest known position of each object, from an ObjectPoses topic."""

    def __init__(self, topic: str):
        self._lock = threading.Lock()
        self._positions: dict[str, tuple[float, float, float]] = {}
        self._sub = rospy.Subscriber(topic, ObjectPoses, self._on_poses, queue_size=1)

    def _on_poses(self, msg: ObjectPoses) -> None:
        with self._lock:
            for name, pose in zip(msg.names, msg.poses, strict=False):
                self._positions[name] = (pose.position.x, pose.position.y, pose.position.z)

    def position(self, name: str) -> tuple[float, float, float] | None:
        with self._lock:
            return self._positions.get(name)


class VisionPoseCache:
    """The latest position of each object as the vision node sees it, asked through its service.

    A background thread calls ``/vision/list_objects`` every ``period`` seconds (simulated time), so
    the update loop never waits for a camera frame; an object out of view keeps its last position.
    """

    def __init__(self, period_s: float = 0.5, service: str = "/vision/list_objects"):
        self._lock = threading.Lock()
        self._positions: dict[str, tuple[float, float, float]] = {}
        self.period_s = period_s
        rospy.wait_for_service(service, timeout=60.0)
        self._call = rospy.ServiceProxy(service, ListObjects, persistent=True)
        self.looks = 0
        self.failures = 0
        threading.Thread(target=self._run, name="vision-poses", daemon=True).start()

    def _run(self) -> None:
        while not rospy.is_shutdown():
            try:
                answer = self._call()
            except (rospy.ServiceException, rospy.ROSException, OSError) as err:
                self.failures += 1
                rospy.logwarn_throttle(5.0, f"vision service: {err}")
            else:
                with self._lock:
                    for det in answer.detections:
                        p = det.pose.pose.position
                        self._positions[det.name] = (p.x, p.y, p.z)
                self.looks += 1
            try:
                rospy.sleep(self.period_s)
            except rospy.ROSInterruptException:
                return

    def position(self, name: str) -> tuple[float, float, float] | None:
        with self._lock:
            return self._positions.get(name)

    def wait_first_look(self, timeout_s: float = 60.0) -> bool:
        """Wait (wall time) for the first answer, so the robot does not start blind."""
        deadline = time.monotonic() + timeout_s
        while self.looks == 0 and not rospy.is_shutdown() and time.monotonic() < deadline:
            time.sleep(0.02)
        return self.looks > 0


class RosClock:
    """The team clock in pybullet mode: ROS time (``/clock`` under ``use_sim_time``).

    How much wall time a stretch of simulated time takes is estimated from the clock's recent pace, so
    the loop can sleep until its next tick; the estimate is capped, so a sim that speeds up costs at
    most an early wake-up.
    """

    MAX_WAIT_S = 0.05
    SAMPLE_S = 0.25

    def __init__(self) -> None:
        self._mark = (time.monotonic(), rospy.get_time())
        self._pace = 1.0  # simulated seconds per wall second, last measured

    def now(self) -> float:
        return rospy.get_time()

    def wall_for(self, team_s: float) -> float:
        wall, sim = time.monotonic(), rospy.get_time()
        if wall - self._mark[0] >= self.SAMPLE_S:
            self._pace = (sim - self._mark[1]) / (wall - self._mark[0])
            self._mark = (wall, sim)
        if self._pace <= 1e-6:  # paused, or not started: look again soon
            return min(self.MAX_WAIT_S, max(0.0, team_s))
        return min(self.MAX_WAIT_S, max(0.0, team_s) / self._pace)


def reachable_objects(robot: str, scenario) -> set[str]:
    """Objects whose position and place this robot's arm reaches (IK on the robot model)."""
    from ..sim.reach import reach_table  # pybullet only where the check is wanted

    table = reach_table(scenario)
    return {obj for obj in scenario.objects
            if all(table.get((robot, obj, field)) is not None and table[(robot, obj, field)].ok
                   for field in ("position", "place"))}


def tree_state_msg(controller: Controller, stamp: rospy.Time) -> TreeState:
    msg = TreeState()
    msg.header.stamp = stamp
    msg.robot = controller.robot
    msg.cycle = controller.cycle
    msg.busy = controller.busy
    msg.running = controller.running.id if controller.running is not None else ""
    for node in controller.tree.nodes:
        s = node.state
        msg.nodes.append(NodeState(
            id=node.id, label=node.label, kind=node.kind,
            activation_level=s.activation_level, activation_potential=s.activation_potential,
            active=s.active, done=s.done, peer_active=s.peer_active, peer_done=s.peer_done,
            owner=s.owner or ""))
    return msg


def main(argv: list[str] | None = None) -> int:
    start_node(PROG, __doc__, argv)
    init_node("task_tree")
    robot = rospy.get_param("~robot", rospy.get_namespace().strip("/"))
    try:
        task_file = rospy.get_param("~task")
        scenario_file = rospy.get_param("~scenario")
    except KeyError as err:
        print(f"{PROG} {robot}: error: missing required parameter {err}", file=sys.stderr)
        return 2
    try:
        tree = load_task(task_file)
        scenario = load_scenario(scenario_file)
        check_task_against_scenario(tree, scenario)
        scenario.robot(robot)
        use_run_keys()
        team_file = rospy.get_param("~team_file", "") or None
        if not team_file and not rospy.get_param("~plain", False):
            raise InputError(None, "team_file", "authenticated links need a team file from make_team_keys "
                                                "(team_file:=FILE), or plain:=true with the team's endpoints")
        team, curve = team_links(robot, team_file, rospy.get_param("~team", "") or None,
                                 rospy.get_param("~key", "") or None, bool(rospy.get_param("~plain", False)))
        me = next((e for e in team if e.robot == robot), None)
        if me is None:
            raise InputError(team_file, "robots", f"robot {robot!r} has no endpoint in the team")
        params = ControllerParams(loop_hz=float(rospy.get_param("~loop_hz", 20.0)),
                                  lease_s=float(rospy.get_param("~lease", ControllerParams.lease_s)))
    except (InputError, ValueError) as err:
        print(f"{PROG} {robot}: error: {err}", file=sys.stderr)
        return 2

    reachable = reachable_objects(robot, scenario) if rospy.get_param("~check_reach", True) else None
    if reachable is not None:
        rospy.loginfo(f"{robot}: can reach {', '.join(sorted(reachable)) or 'nothing'}")
    source = rospy.get_param("~object_source", "ground_truth")
    if source == "vision":
        poses = VisionPoseCache(float(rospy.get_param("~vision_period", 0.5)))
    elif source == "ground_truth":
        poses = ObjectPoseCache("/sim/object_poses")
    else:
        rospy.logfatal(f"{robot}: ~object_source must be 'vision' or 'ground_truth', not {source!r}")
        return 2
    rospy.loginfo(f"{robot}: object poses from {source}")
    if isinstance(poses, VisionPoseCache) and not poses.wait_first_look():
        rospy.logwarn(f"{robot}: no answer from the vision service yet; starting without object poses")
    executor = ActionExecutor(robot, f"/{robot}/gripper_pose")
    if not executor.wait_for_gripper():
        rospy.logfatal(f"{robot}: no gripper pose on /{robot}/gripper_pose")
        return 1
    link = PeerTransport(me, [e for e in team if e.robot != robot], curve=curve)

    def potential(leaf: Behaviour, gripper) -> float:
        position = poses.position(leaf.obj)
        return 0.0 if position is None else inverse_horizontal_distance(gripper, position)

    controller = Controller(
        robot, tree, [e.robot for e in team], link, executor, potential,
        place_of=lambda leaf: scenario.objects[leaf.obj].place, params=params,
        can_do=lambda leaf: scenario.can_do(robot, leaf.label, leaf.obj) and (
            reachable is None or leaf.obj in reachable),
        work=lambda leaf: carry_work(scenario.objects[leaf.obj].position, scenario.objects[leaf.obj].place),
        team_clock=RosClock())
    state_pub = rospy.Publisher("~state", TreeState, queue_size=10)
    rospy.loginfo(f"{robot}: task {tree.name} ({len(tree.nodes)} nodes), team "
                  f"{', '.join(str(e) for e in team)}, {'CURVE' if curve else 'PLAIN'} links")

    wanted = int(rospy.get_param("~min_subscribers", 0))
    deadline = time.monotonic() + 30.0
    while state_pub.get_num_connections() < wanted and time.monotonic() < deadline and not rospy.is_shutdown():
        controller.keep_alive(0.05)
    if state_pub.get_num_connections() < wanted:
        rospy.logwarn(f"{robot}: only {state_pub.get_num_connections()} of {wanted} listeners on "
                      f"{state_pub.resolved_name} after 30 s; starting anyway")
    if not controller.form_team(timeout_s=30.0):
        rospy.logwarn(f"{robot}: not every teammate answered within 30 s; starting anyway")

    def publish() -> None:
        state_pub.publish(tree_state_msg(controller, rospy.Time.now()))

    try:
        controller.run(rospy.is_shutdown, after_step=publish)
    finally:
        executor.cancel()
        link.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
