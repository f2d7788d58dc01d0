"""PickAndPlace in the pybullet world: every object by each robot, the phases, the pause, the grasp, failures."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import pytest

from multi_robot_task_tree.objects import OBJECT_NAMES
from multi_robot_task_tree.scenario import ObjectSpec, RobotSpec, Scenario
from multi_robot_task_tree.sim.pick_and_place import MotionResult, Phase, PickAndPlaceMotion
from multi_robot_task_tree.sim.world import World

pytestmark = pytest.mark.slow  # pybullet physics

PHASES = [Phase.APPROACH, Phase.GRASP, Phase.LIFT, Phase.CARRY, Phase.PLACE, Phase.RETREAT]
# eight spots in two rows in front of a robot (x is mirrored for the Baxter); seven hold an object
SPOTS = [(x, y) for x in (0.40, 0.22) for y in (-0.30, -0.10, 0.10, 0.30)]
PR2_START, BAXTER_START = (-0.45, -0.15, 0.85), (0.45, 0.15, 0.85)


def scenario_near(robot: str) -> Scenario:
    """All seven objects within reach of ``robot``; the other robot stands on its side of the table."""
    sign = -1.0 if robot == "pr2" else 1.0
    objects = {
        name: ObjectSpec(name, (sign * x, y, 0.65), (sign * x, y, 0.65))
        for name, (x, y) in zip(OBJECT_NAMES, SPOTS, strict=False)
    }
    return Scenario(
        name=f"near_{robot}",
        robots=[RobotSpec("pr2", PR2_START, (-0.75, 0.0, 0.0)), RobotSpec("baxter", BAXTER_START, (0.75, 0.0, 0.0))],
        objects=objects,
    )


@dataclass
class Trace:
    """What happened during one motion, sampled every few physics steps."""

    phases: list[Phase] = field(default_factory=list)
    samples: list[tuple[float, Phase | None, tuple, tuple]] = field(default_factory=list)  # t, phase, tool, obj


def run_traced(world: World, motion: PickAndPlaceMotion, every: int = 4, timeout: float = 30.0) -> Trace:
    trace = Trace()
    deadline = world.sim_time + timeout
    while not motion.done and world.sim_time < deadline:
        world.step(every)
        if motion.phase is not None and (not trace.phases or trace.phases[-1] != motion.phase):
            trace.phases.append(motion.phase)
        trace.samples.append((world.sim_time, motion.phase, world.gripper_pose(motion.robot)[0],
                              world.object_pose(motion.object_name)[0]))
    assert motion.done, "motion did not finish"
    return trace


def horizontal(a, b) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


@pytest.mark.parametrize("robot", ["pr2", "baxter"])
def test_every_object_by_each_robot_ends_at_its_place_and_nothing_else_moves(robot):
    """Each object in turn goes to the free spot (then its own spot is the free one)."""
    scenario = scenario_near(robot)
    sign = -1.0 if robot == "pr2" else 1.0
    free = (sign * SPOTS[7][0], SPOTS[7][1])
    problems = []
    with World(scenario) as world:
        for name in OBJECT_NAMES:
            start = world.object_pose(name)[0]
            place = (free[0], free[1], 0.65)
            others = {other: world.object_pose(other)[0] for other in OBJECT_NAMES if other != name}
            motion = PickAndPlaceMotion(world, robot, name, place)
            trace = run_traced(world, motion)
            result = motion.result
            final = world.object_pose(name)[0]
            if not result.success:
                problems.append(f"{name}: {result.reason}")
            if trace.phases != PHASES:
                problems.append(f"{name}: phases {[p.value for p in trace.phases]}")
            if not 3.0 <= result.duration <= 12.0:
                problems.append(f"{name}: took {result.duration:.1f} s simulated")
            if horizontal(final, place) > 0.02 or abs(final[2] - world.rest_height(name)) > 0.005:
                problems.append(f"{name}: ended at {final}, place {place}")
            for other, pos in others.items():
                if math.dist(world.object_pose(other)[0], pos) > 0.003:
                    problems.append(f"{name}: {other} moved {100 * math.dist(world.object_pose(other)[0], pos):.1f} cm")
            if math.dist(world.gripper_pose(robot)[0], world.home_position(robot)) > 0.03:
                problems.append(f"{name}: gripper did not return home")
            free = (start[0], start[1])
    assert not problems, "\n".join(problems)


@pytest.fixture()
def pr2_world():
    with World(scenario_near("pr2")) as world:
        yield world


def test_the_grasp_holds_the_object_and_the_gripper_pauses_beside_the_place(pr2_world):
    world = pr2_world
    place = (-0.22, 0.30, 0.65)  # the free spot
    motion = PickAndPlaceMotion(world, "pr2", "Cup", place)
    trace = run_traced(world, motion, every=2)
    assert motion.result.success, motion.result.reason
    held = [(tool, obj) for _, phase, tool, obj in trace.samples if phase in (Phase.LIFT, Phase.CARRY)]
    offsets = [math.dist(tool, obj) for tool, obj in held]
    assert max(offsets) - min(offsets) < 0.005  # rigidly in the gripper
    assert max(obj[2] for _, obj in held) > world.rest_height("Cup") + 0.10  # lifted clear of the others
    # a pause during carry: the gripper still for at least 0.3 s, above and to the robot's right of the place
    carry = [(t, tool) for t, phase, tool, _ in trace.samples if phase is Phase.CARRY]
    still = [carry[k] for k in range(1, len(carry))
             if math.dist(carry[k][1], carry[k - 1][1]) / (carry[k][0] - carry[k - 1][0]) < 0.01]
    assert still and still[-1][0] - still[0][0] >= 0.3
    t_pause, tool = still[len(still) // 2]
    right = world.right_direction("pr2")
    to_the_right = (tool[0] - place[0]) * right[0] + (tool[1] - place[1]) * right[1]
    assert 0.03 < to_the_right < 0.10
    assert tool[2] > place[2] + 0.10
    # the arm moved through its joint motors: no jumps in the tool's path
    speeds = [math.dist(b[2], a[2]) / (b[0] - a[0]) for a, b in zip(trace.samples, trace.samples[1:], strict=False)]
    assert max(speeds) < 1.0


def test_unknown_object_fails_with_a_reason_and_nothing_moves(pr2_world):
    world = pr2_world
    motion = PickAndPlaceMotion(world, "pr2", "Teapot", (-0.3, 0.0, 0.65))
    assert motion.done and not motion.result.success
    assert motion.result.reason.startswith("unknown object 'Teapot'; objects here: Left_Bread")
    assert motion.step(0.5) == motion.result and not world.busy("pr2")


def test_place_out_of_reach_fails_with_a_reason(pr2_world):
    motion = PickAndPlaceMotion(pr2_world, "pr2", "Tea", (0.35, 0.30, 0.65))
    assert isinstance(motion.step(), MotionResult) and not motion.result.success
    assert motion.result.reason.startswith("place pose (0.350, 0.300, 0.650) is out of reach of pr2: ")
    assert motion.result.phase is None  # refused before moving


def test_an_object_dropped_on_the_way_is_a_failure(pr2_world):
    world = pr2_world
    motion = PickAndPlaceMotion(world, "pr2", "Lettuce", (-0.22, 0.30, 0.65))
    while motion.phase is not Phase.CARRY:
        motion.step(0.05)
    world.step(60)
    world.release("pr2")  # something knocks it out of the gripper
    result = motion.run()
    assert not result.success and result.phase is Phase.CARRY
    assert "Lettuce dropped" in result.reason
    world.run_for(1.5)
    assert world.object_bottom("Lettuce") == pytest.approx(0.62, abs=0.01)  # fell back onto the table


def test_one_robot_takes_over_an_object_the_other_dropped_half_way():
    with World(scenario_near("pr2")) as world:
        first = PickAndPlaceMotion(world, "pr2", "Right_Bread", (-0.22, 0.30, 0.65))
        while first.phase is not Phase.CARRY:
            first.step(0.05)
        first.step(0.8)  # on its way across
        first.cancel("the robot node gave up")
        assert first.result.reason == "the robot node gave up" and world.held_object("pr2") is None
        world.run_for(1.0)
        dropped = world.object_pose("Right_Bread")[0]
        assert world.object_velocity("Right_Bread") < 0.01
        place = (0.30, 0.10, 0.65)
        second = PickAndPlaceMotion(world, "baxter", "Right_Bread", place)
        result = second.run()
        assert result.success, f"from {dropped}: {result.reason}"
        assert horizontal(world.object_pose("Right_Bread")[0], place) < 0.02


def test_two_robots_work_at_once_in_one_world():
    scenario = scenario_near("pr2")
    scenario.objects["Tea"].position = (0.35, -0.25, 0.65)  # one object on the Baxter's side
    with World(scenario) as world:
        pr2 = PickAndPlaceMotion(world, "pr2", "Cup", (-0.22, 0.30, 0.65))
        baxter = PickAndPlaceMotion(world, "baxter", "Tea", (0.30, 0.0, 0.65))
        busy = PickAndPlaceMotion(world, "pr2", "Meat", (-0.3, 0.0, 0.65))
        assert busy.result.reason == "pr2 is already running a motion"
        while pr2.phase is not Phase.LIFT:
            world.step(6)
        taken = PickAndPlaceMotion(world, "baxter", "Cup", (0.3, 0.2, 0.65))
        assert taken.result.reason == "baxter is already running a motion"
        t0, wall = world.sim_time, time.perf_counter()
        while not (pr2.done and baxter.done):
            world.step(24)
        rate = (world.sim_time - t0) / (time.perf_counter() - wall)
        assert pr2.result.success and baxter.result.success, (pr2.result, baxter.result)
        assert rate > 2.0  # far faster than real time in DIRECT mode
        # held by someone else is refused
        again = PickAndPlaceMotion(world, "pr2", "Cup", (-0.22, -0.10, 0.65))
        while again.phase is not Phase.LIFT:
            world.step(6)
        stolen = PickAndPlaceMotion(world, "baxter", "Cup", (0.3, 0.2, 0.65))
        assert stolen.result.reason == "Cup is held by pr2"
        assert again.run().success


@pytest.mark.parametrize("robot", ["pr2", "baxter"])
def test_the_kinematic_model_predicts_each_phase_of_the_pybullet_motion(robot):
    """The calibration (config/motion/pick_and_place.json) still describes this motion: rerun
    bench/calibrate_motion when the motion changes and this fails."""
    from multi_robot_task_tree.behaviours.motion import MotionModel
    from multi_robot_task_tree.scenario import load_scenario

    scenario = load_scenario("config/scenarios/tea_time_1.yaml")
    obj = "Cup" if robot == "pr2" else "Meat"
    spec, target = scenario.robot(robot), scenario.objects[obj]
    plan = MotionModel.load().plan(robot, spec.base, spec.gripper_start, obj, target.position, target.place,
                                   spec.gripper_start, now=0.0)
    with World(scenario) as world:
        motion = PickAndPlaceMotion(world, robot, obj, target.place)
        starts, t0 = {}, world.sim_time
        while not motion.done:
            if motion.phase is not None and motion.phase not in starts:
                starts[motion.phase] = world.sim_time - t0
            world.step(1)
        assert motion.result.success, motion.result.reason
        end = motion.result.duration
    measured = [starts[phase] for phase in PHASES] + [end]
    for k, span in enumerate(plan.spans):
        assert span.end - span.start == pytest.approx(measured[k + 1] - measured[k], abs=0.25), span.phase
    assert plan.end == pytest.approx(end, abs=0.4)
