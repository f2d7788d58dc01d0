"""The robot node: one robot's task-tree controller as a rospy node in the robot's namespace.

Topics:
    ~state (= /<robot>/task_tree/state)    multi_robot_task_tree/TreeState, every cycle
    ~events (= /<robot>/task_tree/events)  multi_robot_task_tree/TaskEvent, each event as it happens
Uses:
    /<robot>/pick_and_place (action), /<robot>/gripper_pose (geometry_msgs/PoseStamped)

A thin adapter: it builds the robot (apps/assembly.py) from its private parameters (the robot's
parameter table, below and in docs/api.md; an unknown one is refused, naming it) with the ROS parts:
the /clock team clock, the PickAndPlace action executor, object poses from the sim or the vision
service. The decisions are the controller's (robot/controller.py).
"""

from __future__ import annotations

import dataclasses
import sys
import threading
import time

import rospy

from ..apps.assembly import Layout, build_robot, load_files
from ..apps.params import ROS, RobotConfig, text_table
from ..behaviours.kinematic_world import sim_reach
from ..behaviours.motion import MotionModel, PickAndPlaceSteps
from ..behaviours.world import SeenWorld
from ..errors import InputError
from ..msg import TaskEvent, TreeState
from ..peers.transport import TransportError
from ..robot.controller import Controller
from ..robot.events import Event
from ..srv import ListObjects
from . import conversions
from .action_executor import ActionExecutor
from .cli import init_node, start_node
from .run_keys import use_run_keys
from .sim_world import SimWorldClient

PROG = "robot_node"


class VisionPoseCache:
    """The latest position of each object as the vision node sees it, asked through its service.

    A background thread calls ``/vision/list_objects`` every ``period`` seconds (simulated time), so
    the update loop never waits for a camera frame; an object out of view keeps its last position.
    """

    def __init__(self, period_s: float, service: str = "/vision/list_objects"):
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

    def object_position(self, name: str) -> tuple[float, float, float] | None:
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


def tree_state_msg(controller: Controller, stamp: rospy.Time) -> TreeState:
    return conversions.tree_state_msg(
        controller.tree, robot=controller.robot, cycle=controller.cycle, busy=controller.busy,
        running=controller.running.id if controller.running is not None else "",
        threshold=controller.params.activation.threshold, stamp=stamp)


BEGIN_MARGIN_S = 1.0
"""Simulated seconds between a robot proposing the team's start and the start: time for every robot to
read the proposals (at a real-time factor of 8, an eighth of a wall second)."""
BEGIN_WAIT_S = 10.0
"""Wall seconds a robot waits for its teammates' proposals before it starts on its own."""


def agree_on_begin(controller: Controller) -> float:
    """The simulated time at which the team begins: the same for every robot, whatever the sim's pace.

    In kinematic mode every robot starts at the run's common ``t0``; here the sim's clock runs from
    launch, and robots form their team at wall times that differ by a few tens of milliseconds, which
    at a real-time factor of 4 is a fifth of a simulated second. So each robot, once its team has
    formed, proposes "now + margin" on the parameter server (``/<robot>/team_begin``: its incarnation
    and the time), and every robot begins at the latest proposal of its live teammates. A proposal
    counts only from the incarnation the robot has heard from, so a value an earlier run left on the
    same master is ignored; a teammate that proposes nothing within ``BEGIN_WAIT_S`` is not waited for.
    """
    mine = rospy.get_time() + BEGIN_MARGIN_S
    rospy.set_param(f"/{controller.robot}/team_begin", [str(controller.incarnation), mine])
    deadline = time.monotonic() + BEGIN_WAIT_S
    while True:
        proposals, missing = [mine], []
        for mate in controller.team.values():
            value = rospy.get_param(f"/{mate.name}/team_begin", None)
            if (isinstance(value, list) and len(value) == 2 and value[0] == str(mate.incarnation)
                    and isinstance(value[1], int | float)):
                proposals.append(float(value[1]))
            elif mate.alive:
                missing.append(mate.name)
        if not missing or time.monotonic() > deadline or rospy.is_shutdown():
            if missing:
                rospy.logwarn(f"{controller.robot}: no start proposal from {', '.join(missing)}; starting anyway")
            return max(proposals)
        controller.keep_alive(0.02)


def task_event_msg(event: Event) -> TaskEvent:
    """An event as its ROS message; the header's stamp is the event's time (the team clock)."""
    msg = TaskEvent(robot=event.robot, kind=event.kind.value, node=event.node, label=event.label,
                    peer=event.peer, claim=event.claim, reason=event.reason)
    msg.header.stamp = rospy.Time.from_sec(max(0.0, event.time))
    return msg


def main(argv: list[str] | None = None) -> int:
    start_node(PROG, __doc__ + "\nParameters:\n" + text_table(ROS), argv)
    init_node("task_tree")
    namespace_robot = rospy.get_namespace().strip("/")
    try:
        use_run_keys()  # sets ~team_file from the run's key node, when that is where the keys come from
        config = RobotConfig.from_ros(rospy.get_param("~", {}), namespace_robot)
        tree, scenario = load_files(config)
    except InputError as err:
        print(f"{PROG} {namespace_robot}: error: {err}", file=sys.stderr)
        return 2
    robot = config.robot
    # Every robot's reach (the sim's IK): this robot leaves alone what it cannot reach, and the
    # look-ahead plans its teammates' work with theirs.
    reach = sim_reach(scenario) if config.check_reach else {}
    if reach.get(robot) is not None:
        rospy.loginfo(f"{robot}: can reach {', '.join(sorted(set(reach[robot]))) or 'nothing'}")
    poses, world = object_sources(config, scenario)
    executor = ActionExecutor(robot, f"/{robot}/gripper_pose")
    if not executor.wait_for_gripper():
        rospy.logfatal(f"{robot}: no gripper pose on /{robot}/gripper_pose")
        return 1
    try:
        assembled = assemble(config, tree, scenario, reach, executor, poses, world)
    except (InputError, TransportError) as err:
        print(f"{PROG} {robot}: error: {err}", file=sys.stderr)
        return 2
    controller = assembled.controller
    state_pub = rospy.Publisher("~state", TreeState, queue_size=10)
    # Events are few and each matters (the run monitor builds the executions from them): a deep queue.
    events_pub = rospy.Publisher("~events", TaskEvent, queue_size=1000)
    assembled.on_event(lambda event: publish_event(events_pub, event))
    rospy.loginfo(f"{robot}: task {tree.name} ({len(tree.nodes)} nodes), "
                  f"{'PLAIN' if config.plain else 'CURVE'} links")
    wait_for_listeners(controller, state_pub, events_pub, config.min_subscribers)
    if not controller.form_team(timeout_s=30.0):
        rospy.logwarn(f"{robot}: not every teammate answered within 30 s; starting anyway")
    begin_at = agree_on_begin(controller)
    while rospy.get_time() < begin_at and not rospy.is_shutdown():
        controller.keep_alive(0.01)

    def publish() -> None:
        state_pub.publish(tree_state_msg(controller, rospy.Time.now()))

    try:
        assembled.run(rospy.is_shutdown, after_step=publish, every_period=True)  # a state message every cycle
    finally:
        assembled.close("complete" if controller.complete else "stopped")
    return 0


def object_sources(config: RobotConfig, scenario) -> tuple[VisionPoseCache | SimWorldClient, SeenWorld | SimWorldClient]:
    """Where object positions come from, and the world this robot checks steps and teammates' dones
    against: the sim's ground truth (poses and who holds what), or what the vision service sees.
    Waits for the first answer, so the robot does not start blind (and says so if none comes)."""
    robot = config.robot
    places = {name: obj.place for name, obj in scenario.objects.items()}
    if config.object_source == "vision":
        poses = VisionPoseCache(config.vision_period)
        world: SeenWorld | SimWorldClient = SeenWorld(poses.object_position, places)
    else:
        poses = world = SimWorldClient(places)
    rospy.loginfo(f"{robot}: object poses from {config.object_source}")
    if isinstance(poses, VisionPoseCache) and not poses.wait_first_look():
        rospy.logwarn(f"{robot}: no answer from the vision service yet; starting without object poses")
    if isinstance(poses, SimWorldClient) and not poses.wait_ready():
        rospy.logwarn(f"{robot}: no object poses or holders from the sim yet; starting without them")
    return poses, world


def assemble(config: RobotConfig, tree, scenario, reach: dict, executor: ActionExecutor, poses, world):
    """The robot with its ROS parts: the /clock team clock, the action executor, the object sources;
    what it and its teammates may do narrowed to what their arms reach."""
    robot = config.robot
    reachable = None if reach.get(robot) is None else set(reach[robot])
    layout = Layout.from_scenario(scenario, robot)
    able = layout.team_can_do
    layout = dataclasses.replace(layout, team_can_do=lambda r, leaf: able(r, leaf) and (
        reach.get(r) is None or leaf.obj in reach[r]))
    return build_robot(
        config, tree=tree, layout=layout, executor=executor, world=poses, checks=world,
        team_clock=RosClock(), can_do=None if reachable is None else (lambda leaf: leaf.obj in reachable),
        steps=PickAndPlaceSteps.for_scenario(MotionModel.load(), scenario))


def publish_event(events_pub: rospy.Publisher, event: Event) -> None:
    try:
        events_pub.publish(task_event_msg(event))
    except rospy.ROSException:  # the node is shutting down: its topics are closed (the END, say)
        pass


def wait_for_listeners(controller: Controller, state_pub: rospy.Publisher, events_pub: rospy.Publisher,
                       wanted: int, timeout_s: float = 30.0) -> None:
    """Answer teammates (take nothing) until ``wanted`` nodes listen to both topics, so the record has
    the first steps; after ``timeout_s`` wall seconds, start anyway and say so."""
    deadline = time.monotonic() + timeout_s

    def listeners() -> int:
        return min(state_pub.get_num_connections(), events_pub.get_num_connections())

    while listeners() < wanted and time.monotonic() < deadline and not rospy.is_shutdown():
        controller.keep_alive(0.05)
    if listeners() < wanted:
        rospy.logwarn(f"{controller.robot}: only {listeners()} of {wanted} listeners on {state_pub.resolved_name} "
                      f"and {events_pub.resolved_name} after {timeout_s:g} s; starting anyway")


if __name__ == "__main__":
    sys.exit(main())
