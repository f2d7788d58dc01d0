"""The kinematic motion model, the shared kinematic world and the behaviour registry (no pybullet, no ROS).

The world is shared through a real file by real processes: a robot process that is killed mid-motion
(SIGKILL) must leave its motion to run to its end, as the sim's action server does.
"""

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from multi_robot_task_tree.behaviours.kinematic import KinematicExecutor
from multi_robot_task_tree.behaviours.kinematic_world import WORLD_FORMAT, KinematicWorld
from multi_robot_task_tree.behaviours.motion import PHASES, MotionModel, RobotTiming
from multi_robot_task_tree.behaviours.registry import REGISTRY, LeafChecks, behaviour_for, names, resolve
from multi_robot_task_tree.errors import InputError
from multi_robot_task_tree.scenario import load_scenario
from multi_robot_task_tree.tolerances import LIFTED_M, PLACE_TOLERANCE_M
from multi_robot_task_tree.tree.loader import BEHAVIOURS
from multi_robot_task_tree.tree.nodes import Behaviour

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SIMPLE_1 = os.path.join(ROOT, "config", "scenarios", "simple_1.yaml")


class Clock:
    def __init__(self, t=0.0):
        self.t = t

    def __call__(self):
        return self.t


@pytest.fixture
def scenario():
    return load_scenario(SIMPLE_1)


@pytest.fixture
def clock():
    return Clock()


@pytest.fixture
def world(scenario, clock):
    return KinematicWorld.in_memory(scenario, clock, reach={"pr2": ["Lettuce", "Right_Bread"],
                                                           "baxter": ["Left_Bread", "Meat"]})


def leaf(obj):
    return Behaviour("PickAndPlace", obj)


# -- the motion model -----------------------------------------------------------------------------------
def test_the_shipped_calibration_covers_both_robots_and_every_phase():
    model = MotionModel.load()
    assert set(model.robots) == {"pr2", "baxter"}
    for timing in model.robots.values():
        assert set(timing.phases) == set(PHASES)
        # the motion's fixed waits (grasp 0.35 s, pause, release) show up as fixed time, the lines per metre
        assert timing.phases["grasp"].fixed_s > 0.3
        assert all(timing.phases[p].per_m_s > 1.0 for p in ("approach", "carry", "retreat"))
    assert model.calibrated("pr2_2") and not model.calibrated("r0")


def test_a_plan_runs_the_phases_in_order_and_ends_at_home(scenario):
    model = MotionModel.load()
    baxter = scenario.robot("baxter")
    obj = scenario.objects["Left_Bread"]
    plan = model.plan("baxter", baxter.base, baxter.gripper_start, "Left_Bread", obj.position, obj.place,
                      baxter.gripper_start, now=10.0)
    assert [s.phase for s in plan.spans] == list(PHASES)
    assert plan.start == 10.0
    assert all(a.end == b.start for a, b in zip(plan.spans, plan.spans[1:], strict=False))
    assert plan.gripper_at(plan.end) == baxter.gripper_start  # retreat to where the pybullet arm parks
    assert plan.grasped_at == plan.spans[1].end and plan.released_at == plan.spans[4].end
    # the object lies still, then goes with the gripper, then rests at its place
    assert plan.object_at(plan.grasped_at - 0.01, obj.position) == obj.position
    carrying = plan.object_at((plan.spans[3].start + plan.spans[3].end) / 2, obj.position)
    assert math.dist(carrying, obj.position) > 0.01
    assert plan.object_at(plan.end, obj.position) == obj.place
    # durations are the calibrated ones: fixed + per metre of each phase's distance
    timing = model.robots["baxter"]
    approach = timing.phases["approach"].duration(math.dist(baxter.gripper_start, obj.position))
    assert plan.spans[0].end - plan.spans[0].start == pytest.approx(approach)


def test_a_robot_the_sim_does_not_have_moves_in_straight_lines_at_robot_speed():
    model = MotionModel(generic=RobotTiming.straight_lines(speed=0.2, grasp_s=0.5))
    plan = model.plan("r0", (0.7, 0, 0), (0.4, 0, 0.85), "O0", (0.0, 0.0, 0.65), (0.2, 0.0, 0.65), (0.4, 0, 0.85), 0.0)
    expected = (math.dist((0.4, 0, 0.85), (0, 0, 0.65)) + 0.2 + math.dist((0.2, 0, 0.65), (0.4, 0, 0.85))) / 0.2 + 1.0
    assert plan.end == pytest.approx(expected)
    with pytest.raises(ValueError, match="speed"):
        RobotTiming.straight_lines(speed=0.0)


@pytest.mark.parametrize("content, words", [
    ("not json", "not JSON"),
    ('{"format": "something else"}', "not a motion model"),
    ('{"format": "multi_robot_task_tree/motion-model/1", "robots": {"pr2": {"phases": {}}}}', "robots.pr2.phases.approach"),
    ('{"format": "multi_robot_task_tree/motion-model/1", "robots": {"pr2": {"phases": {"approach": {"fixed_s": "x"}}}}}',
     "must be numbers"),
])
def test_a_bad_motion_model_file_is_a_located_error_naming_the_command_that_rebuilds_it(tmp_path, content, words):
    path = tmp_path / "model.json"
    path.write_text(content)
    with pytest.raises(InputError, match=words) as err:
        MotionModel.load(path)
    assert err.value.file == str(path)


def test_a_missing_motion_model_says_how_to_make_it(tmp_path):
    with pytest.raises(InputError, match="bench/calibrate_motion"):
        MotionModel.load(tmp_path / "absent.json")


# -- the world and the executor --------------------------------------------------------------------------
def test_an_executor_moves_the_object_in_the_world_everyone_sees(world, clock, scenario):
    baxter, pr2 = KinematicExecutor("baxter", world), KinematicExecutor("pr2", world)
    place = scenario.objects["Left_Bread"].place
    baxter.start(leaf("Left_Bread"), place)
    plan = world.motion("baxter")
    clock.t = (plan.grasped_at + plan.released_at) / 2
    assert baxter.phase in ("lift", "carry", "place")
    assert world.held_by("Left_Bread") == "baxter" and not world.at_place("Left_Bread")
    assert pr2.object_position("Left_Bread") == world.object_position("Left_Bread")  # a teammate sees it move
    assert baxter.poll() is None
    clock.t = plan.end
    result = baxter.poll()
    assert result is not None and result.success
    assert world.at_place("Left_Bread") and world.held_by("Left_Bread") is None
    assert baxter.gripper_position() == scenario.robot("baxter").gripper_start


def test_the_world_refuses_what_the_sim_refuses(world, clock, scenario):
    baxter, pr2 = KinematicExecutor("baxter", world), KinematicExecutor("pr2", world)
    # out of the PR2's reach: refused on the spot, nothing runs
    assert pr2.start(leaf("Meat"), scenario.objects["Meat"].place) == "Meat or its place is out of reach of pr2"
    assert pr2.poll() is None and pr2.ends_at() is None
    baxter.start(leaf("Meat"), scenario.objects["Meat"].place)
    with pytest.raises(RuntimeError, match="already running"):
        baxter.start(leaf("Left_Bread"), scenario.objects["Left_Bread"].place)
    assert world.start_motion("baxter", "Left_Bread", (0.4, 0.05, 0.65)) == "baxter is already running a motion"
    clock.t = world.motion("baxter").grasped_at + 0.1
    assert world.start_motion("pr2", "Meat", (0.0, 0.0, 0.65)).startswith("Meat")
    assert world.start_motion("pr2", "Cup", (0.0, 0.0, 0.65)).startswith("unknown object 'Cup'")


def test_a_cancelled_motion_drops_the_object_below_the_gripper(world, clock, scenario):
    baxter = KinematicExecutor("baxter", world)
    baxter.start(leaf("Meat"), scenario.objects["Meat"].place)
    plan = world.motion("baxter")
    clock.t = (plan.spans[3].start + plan.spans[3].end) / 2  # carrying
    above = world.gripper_position("baxter")
    baxter.cancel("stopped")
    result = baxter.poll()
    assert result is not None and not result.success and result.reason == "stopped"
    dropped = world.object_position("Meat")
    assert dropped[:2] == pytest.approx(above[:2]) and dropped[2] == scenario.objects["Meat"].position[2]
    assert world.held_by("Meat") is None and not world.at_place("Meat")
    clock.t += 5.0
    assert world.gripper_position("baxter") == above  # the arm stayed where it stopped
    baxter.start(leaf("Meat"), scenario.objects["Meat"].place)  # and a new try starts from there
    assert world.motion("baxter").spans[0].origin == above
    assert world.motion("baxter").object_at(clock.t, dropped) == dropped


def test_pick_and_place_precondition_and_effect_against_the_world(world, clock, scenario):
    pick = behaviour_for("PickAndPlace")
    assert pick.precondition("Meat", world).ok and not pick.effect("Meat", world).ok
    world.start_motion("baxter", "Meat", scenario.objects["Meat"].place)
    plan = world.motion("baxter")
    clock.t = plan.grasped_at + 0.01
    assert pick.precondition("Meat", world).reason == "Meat is held by baxter"
    assert pick.effect("Meat", world).reason == "Meat is held by baxter"
    clock.t = plan.end
    assert pick.precondition("Meat", world).reason == "Meat is already at its place"
    assert pick.effect("Meat", world).ok
    assert pick.precondition("Cup", world).reason == "Cup is nowhere the world knows"


def test_at_place_is_within_the_place_tolerance(world, scenario):
    place = scenario.objects["Lettuce"].place
    doc = world.store.read()
    for offset, expected in ((PLACE_TOLERANCE_M * 0.9, True), (PLACE_TOLERANCE_M * 1.1, False)):
        doc["objects"]["Lettuce"]["resting"] = [place[0] + offset, place[1], place[2]]
        assert world.at_place("Lettuce") is expected


# -- one world across processes ----------------------------------------------------------------------------
ROBOT_PROCESS = textwrap.dedent("""
    import sys, time
    from multi_robot_task_tree.behaviours.kinematic_world import KinematicWorld
    world = KinematicWorld.open(sys.argv[1])
    plan = world.start_motion("baxter", "Meat", (0.40, -0.05, 0.65))
    print(plan.end, flush=True)
    time.sleep(60)
""")


@pytest.mark.slow  # robot processes
def test_a_robot_killed_mid_motion_leaves_its_motion_to_end_and_the_object_at_its_place(tmp_path, scenario):
    path = tmp_path / "world.json"
    t0 = time.time()
    KinematicWorld.create(path, scenario, t0=t0, real_time_factor=20.0,
                          reach={"pr2": ["Lettuce", "Right_Bread"], "baxter": ["Left_Bread", "Meat"]})
    robot = subprocess.Popen([sys.executable, "-c", ROBOT_PROCESS, str(path)], stdout=subprocess.PIPE, text=True)
    try:
        end = float(robot.stdout.readline())
    finally:
        robot.send_signal(signal.SIGKILL)
        robot.wait()
    watcher = KinematicWorld.open(path)  # another process's view: the run's clock from the file
    assert watcher.busy("baxter") and not watcher.at_place("Meat")
    while watcher.now() < end:
        time.sleep(0.02)
    assert watcher.at_place("Meat") and watcher.held_by("Meat") is None
    assert watcher.gripper_position("baxter") == scenario.robot("baxter").gripper_start
    assert json.loads(path.read_text())["format"] == WORLD_FORMAT


@pytest.mark.slow  # robot processes
def test_two_processes_starting_on_one_object_get_one_motion(tmp_path, scenario):
    path = tmp_path / "world.json"
    KinematicWorld.create(path, scenario, t0=time.time(), real_time_factor=1.0)
    code = textwrap.dedent("""
        import sys
        from multi_robot_task_tree.behaviours.kinematic_world import KinematicWorld
        world = KinematicWorld.open(sys.argv[1])
        sys.stdin.readline()
        result = world.start_motion(sys.argv[2], "Lettuce", (-0.40, 0.05, 0.65))
        print("refused: " + result if isinstance(result, str) else "started", flush=True)
    """)
    procs = [subprocess.Popen([sys.executable, "-c", code, str(path), robot], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True) for robot in ("pr2", "baxter")]
    time.sleep(1.0)  # both have imported and opened the world
    for proc in procs:
        proc.stdin.write("go\n")
        proc.stdin.flush()
    answers = sorted(proc.communicate(timeout=30)[0].strip() for proc in procs)
    assert answers[1] == "started" and answers[0].startswith("refused: Lettuce is being picked by")
    world = KinematicWorld.open(path)
    assert sum(world.motion(robot) is not None for robot in ("pr2", "baxter")) == 1


def test_a_world_file_that_is_not_one_is_a_located_error(tmp_path):
    path = tmp_path / "world.json"
    path.write_text('{"format": "other"}')
    with pytest.raises(InputError, match="not a kinematic world"):
        KinematicWorld.open(path, clock=time.time)
    with pytest.raises(InputError, match="no kinematic world here"):
        KinematicWorld.open(tmp_path / "absent.json", clock=time.time)


# -- the registry ------------------------------------------------------------------------------------------
def test_the_registry_and_the_task_loader_know_the_same_behaviours():
    assert names() == frozenset(BEHAVIOURS)


def test_every_registered_behaviour_names_an_action_and_a_sim_motion_that_exist():
    pytest.importorskip("pybullet")
    for behaviour in REGISTRY.values():
        if behaviour.action_type:
            pytest.importorskip("rospy")
            for part in ("Action", "Goal", "Result", "Feedback"):
                assert behaviour.action_message(part).__name__ == behaviour.name + part
        if behaviour.sim_motion:
            assert callable(resolve(behaviour.sim_motion))


def test_a_pick_and_place_goal_carries_the_object_and_its_place():
    pytest.importorskip("rospy")
    goal = behaviour_for("PickAndPlace").action_message("Goal")()
    behaviour_for("PickAndPlace").fill_goal(goal, "Cup", (0.1, -0.2, 0.65))
    assert goal.object_name == "Cup"
    assert (goal.place_pose.position.x, goal.place_pose.position.y, goal.place_pose.position.z) == (0.1, -0.2, 0.65)


def test_an_unregistered_behaviour_is_named_with_the_registered_ones():
    with pytest.raises(KeyError, match="no registered behaviour 'Pour'; registered: PickAndPlace"):
        behaviour_for("Pour")


def test_a_planner_asks_the_motion_model_how_long_a_step_takes_and_where_it_ends(scenario):
    from multi_robot_task_tree.behaviours.motion import PickAndPlaceSteps

    model = MotionModel.load()
    steps = PickAndPlaceSteps.for_scenario(model, scenario)
    baxter, meat = scenario.robot("baxter"), scenario.objects["Meat"]
    plan = model.plan("baxter", baxter.base, (0.3, 0.0, 0.9), "Meat", meat.position, meat.place, baxter.gripper_start, 0)
    assert steps.duration("baxter", (0.3, 0.0, 0.9), leaf("Meat")) == pytest.approx(plan.end)
    assert steps.end_position("baxter", leaf("Meat")) == baxter.gripper_start


def test_a_world_known_by_looking_calls_an_object_seen_off_the_table_held():
    from multi_robot_task_tree.behaviours.world import SOMEONE, SeenWorld

    seen = {"Cup": (0.10, 0.20, 0.66)}
    world = SeenWorld(seen.get, {"Cup": (0.10, 0.21, 0.65), "Tea": (0.0, 0.0, 0.65)})
    pick = behaviour_for("PickAndPlace")
    assert world.at_place("Cup") and pick.effect("Cup", world).ok
    assert pick.precondition("Tea", world).reason == "Tea is nowhere the world knows"  # never seen
    seen["Cup"] = (0.10, 0.21, 0.65 + LIFTED_M + 0.01)
    assert world.held_by("Cup") == SOMEONE and not world.at_place("Cup")
    assert pick.precondition("Cup", world).reason == f"Cup is held by {SOMEONE}"


def test_the_executor_says_when_its_behaviour_ends(world, clock, scenario):
    baxter = KinematicExecutor("baxter", world)
    assert baxter.ends_at() is None
    baxter.start(leaf("Meat"), scenario.objects["Meat"].place)
    assert baxter.ends_at() == world.motion("baxter").end
    clock.t = baxter.ends_at()
    assert baxter.poll().success and baxter.ends_at() is None
    pr2 = KinematicExecutor("pr2", world)
    assert pr2.start(leaf("Meat"), scenario.objects["Meat"].place)  # out of its reach: refused, never running
    assert pr2.ends_at() is None


def test_leaf_checks_ask_the_leafs_behaviour_against_the_world(world, clock, scenario):
    checks = LeafChecks(world)
    assert checks.may_start(leaf("Meat")) and not checks.is_done(leaf("Meat"))
    world.start_motion("baxter", "Meat", scenario.objects["Meat"].place)
    clock.t = world.motion("baxter").end
    assert not checks.may_start(leaf("Meat")) and checks.is_done(leaf("Meat"))
    assert checks.may_start(leaf("Meat")).reason == "Meat is already at its place"


def test_an_object_another_arm_reaches_for_may_not_be_started_on(world, clock, scenario):
    """A robot taking over a step (its owner wrongly presumed gone) must not reach for an object whose
    pick-and-place another arm has begun: the precondition says so before the claim, not the motion after."""
    baxter = KinematicExecutor("baxter", world)
    baxter.start(leaf("Left_Bread"), scenario.objects["Left_Bread"].place)
    plan = world.motion("baxter")
    checks = LeafChecks(world)
    clock.t = plan.grasped_at / 2  # still reaching: in no gripper yet
    assert world.held_by("Left_Bread") is None and world.picking("Left_Bread") == "baxter"
    refused = checks.may_start(leaf("Left_Bread"))
    assert not refused and refused.reason == "Left_Bread is being picked by baxter"
    clock.t = (plan.grasped_at + plan.released_at) / 2
    assert checks.may_start(leaf("Left_Bread")).reason == "Left_Bread is held by baxter"
    clock.t = plan.released_at + 0.01  # let go, retreating: at its place, but the step is not done yet
    assert world.at_place("Left_Bread") and world.picking("Left_Bread") == "baxter"
    assert checks.is_done(leaf("Left_Bread")).reason == "Left_Bread is at its place and baxter's arm is still at work on it"
    clock.t = plan.end
    assert world.picking("Left_Bread") is None and checks.is_done(leaf("Left_Bread"))
