"""The pybullet world: layout from a scenario, objects at rest stay put, the head camera, reach, bad input."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from multi_robot_task_tree.errors import InputError
from multi_robot_task_tree.geometry import compose
from multi_robot_task_tree.objects import OBJECT_NAMES, OBJECTS
from multi_robot_task_tree.scenario import ObjectSpec, RobotSpec, Scenario, load_scenario
from multi_robot_task_tree.sim.camera import HeadCamera
from multi_robot_task_tree.sim.reach import ReachChecker, check_scenario_reach, reach_table, reachable
from multi_robot_task_tree.sim.world import World
from multi_robot_task_tree.table import TABLE, Table
from multi_robot_task_tree.vision.table import TableTop

pytestmark = pytest.mark.slow  # pybullet worlds and IK

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = sorted((REPO / "config" / "scenarios").glob("*.yaml"))

# all seven objects spread over the table, clear of both arms' start poses
LAYOUT = {
    "Left_Bread": (0.30, 0.25),
    "Meat": (0.30, -0.05),
    "Lettuce": (-0.25, 0.25),
    "Right_Bread": (-0.10, 0.0),
    "Cup": (0.05, -0.30),
    "Tea": (0.15, 0.10),
    "Sugar": (-0.05, 0.30),
}


def two_robot_scenario(layout: dict[str, tuple[float, float]] | None = None, file: str | None = None) -> Scenario:
    layout = LAYOUT if layout is None else layout
    return Scenario(
        name="test",
        robots=[
            RobotSpec("pr2", gripper_start=(-0.45, -0.2, 0.9), base=(-0.75, 0.0, 0.0)),
            RobotSpec("baxter", gripper_start=(0.45, 0.2, 0.9), base=(0.75, 0.0, 0.0)),
        ],
        objects={name: ObjectSpec(name, (x, y, 0.65), (x, y, 0.65)) for name, (x, y) in layout.items()},
        file=file,
    )


@pytest.fixture(scope="module")
def world():
    with World(two_robot_scenario()) as w:
        yield w


def test_objects_start_on_the_table_at_their_scenario_positions(world):
    assert sorted(world.object_names) == sorted(OBJECT_NAMES)
    for name, (x, y) in LAYOUT.items():
        (px, py, pz), _ = world.object_pose(name)
        assert math.hypot(px - x, py - y) < 1e-3, name
        assert pz == pytest.approx(world.rest_height(name), abs=2e-3), name
        assert world.object_bottom(name) == pytest.approx(TABLE.top_z, abs=2e-3), name


def test_objects_at_rest_stay_put(world):
    before = world.object_poses()
    world.run_for(5.0)
    for name, (pos, orn) in world.object_poses().items():
        assert math.dist(pos, before[name][0]) < 2e-4, name
        assert abs(p.getEulerFromQuaternion(orn)[2] - p.getEulerFromQuaternion(before[name][1])[2]) < 1e-3
        assert world.object_velocity(name) < 1e-3, name


def test_gravity_and_contacts_are_real(world):
    """An object released in the air falls and comes to rest on the table, not through it."""
    body = world.object_body("Tea")
    pos, orn = world.object_pose("Tea")
    p.resetBasePositionAndOrientation(body, (pos[0], pos[1], pos[2] + 0.10), orn, physicsClientId=world.client)
    p.changeDynamics(body, -1, activationState=p.ACTIVATION_STATE_WAKE_UP, physicsClientId=world.client)
    world.step(12)
    assert world.object_pose("Tea")[0][2] < pos[2] + 0.10 - 1e-3
    world.run_for(1.5)
    assert world.object_pose("Tea")[0][2] == pytest.approx(pos[2], abs=2e-3)


def test_robots_face_each_other_with_grippers_at_their_start(world):
    assert world.base_pose("pr2") == ((-0.75, 0.0, 0.0), 0.0)
    assert world.base_pose("baxter")[1] == pytest.approx(math.pi)
    assert world.right_direction("pr2") == pytest.approx((0.0, -1.0, 0.0), abs=1e-9)
    assert world.right_direction("baxter") == pytest.approx((0.0, 1.0, 0.0), abs=1e-9)
    assert math.dist(world.gripper_pose("pr2")[0], (-0.45, -0.2, 0.9)) < 0.01
    assert math.dist(world.gripper_pose("baxter")[0], (0.45, 0.2, 0.9)) < 0.01
    before = {robot: world.gripper_pose(robot)[0] for robot in world.robot_names}
    world.run_for(1.0)  # the joint motors hold the arms against gravity
    for robot, pos in before.items():
        assert math.dist(world.gripper_pose(robot)[0], pos) < 2e-3, robot


def test_head_camera_looks_down_at_the_table(world):
    pos, orn = world.camera_link_pose()
    assert pos[2] > 1.3 and pos[0] < -0.5  # above the PR2, behind the table edge
    axis = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)[:, 0]
    assert axis[0] > 0.4 and axis[2] < -0.6  # forward and down
    camera = HeadCamera()
    k = camera.intrinsics
    assert (k.width, k.height) == (640, 480)
    assert math.degrees(2 * math.atan(k.width / 2 / k.fx)) == pytest.approx(57.0)
    assert k.fx == pytest.approx(k.fy)


def test_head_camera_frame_sees_every_object_where_it_is(world):
    frame = world.render_head_camera()
    assert frame.rgb.shape == (480, 640, 3) and frame.rgb.dtype == np.uint8
    assert frame.depth.shape == (480, 640)
    ids = frame.segmentation & ((1 << 24) - 1)
    optical = frame.optical_pose
    inv = p.invertTransform(*optical)
    k = frame.intrinsics
    for name in OBJECT_NAMES:
        pos, _ = world.object_pose(name)
        top = (pos[0], pos[1], pos[2] + OBJECTS[name].half_height)
        (x, y, z), _ = compose(inv, (top, (0, 0, 0, 1)))
        u, v = int(round(k.fx * x / z + k.cx)), int(round(k.fy * y / z + k.cy))
        assert 0 <= u < 640 and 0 <= v < 480, name
        assert ids[v, u] == world.object_body(name), name
        assert frame.depth[v, u] == pytest.approx(z, abs=0.01), name
        # and back: the pixel and its depth give the point in the world frame
        back = HeadCamera().pixel_to_world(frame, u, v, float(frame.depth[v, u]))
        assert math.dist(back, top) < 0.01, name
    # each object looks different: mean colours of their pixels are far apart
    means = {name: frame.rgb[ids == world.object_body(name)].mean(axis=0) for name in OBJECT_NAMES}
    names = list(means)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            assert np.linalg.norm(means[a] - means[b]) > 30, (a, b)


def test_reach_near_yes_far_side_no():
    assert reachable("pr2", (-0.30, -0.10, 0.65))
    assert reachable("baxter", (0.30, 0.10, 0.65))
    assert not reachable("pr2", (0.42, 0.35, 0.65))
    with ReachChecker() as checker:
        verdict = checker.check("baxter", (-0.40, -0.30, 0.65), "Cup")
        assert not verdict and "no top-down tool pose" in verdict.reason
        verdict = checker.check("pr2", (-0.30, 0.90, 0.65))
        assert not verdict and "not over the table" in verdict.reason
        verdict = checker.check("pr2", (-0.30, 0.0, 0.40))
        assert not verdict and "below the table top" in verdict.reason


@pytest.mark.parametrize("path", SCENARIOS, ids=[s.stem for s in SCENARIOS])
def test_shipped_scenarios_build_and_every_point_is_reachable_by_some_robot(path):
    scenario = load_scenario(str(path))
    check_scenario_reach(scenario)
    with World(scenario, settle_time=0.05) as w:
        assert sorted(w.robot_names) == sorted(scenario.robot_names)
        for name, spec in scenario.objects.items():
            (x, y, _), _ = w.object_pose(name)
            assert math.hypot(x - spec.position[0], y - spec.position[1]) < 2e-3, name


def test_place_out_of_reach_is_a_located_error():
    scenario = two_robot_scenario({"Cup": (-0.3, -0.2)}, file="config/scenarios/bad.yaml")
    scenario.objects["Cup"].place = (0.35, 0.30, 0.65)  # next to the Baxter ...
    scenario.robots[1].can_do = ["Tea"]  # ... which may not touch the Cup
    with pytest.raises(InputError) as err:
        check_scenario_reach(scenario)
    assert err.value.file == "config/scenarios/bad.yaml"
    assert err.value.path == "objects.Cup.place"
    assert err.value.reason.startswith("out of reach (pr2: no top-down tool pose at (0.350, 0.300")
    table = reach_table(scenario)
    assert table[("pr2", "Cup", "position")] and not table[("pr2", "Cup", "place")]
    assert ("baxter", "Cup", "place") not in table
    scenario.robots[1].can_do = None
    check_scenario_reach(scenario)  # the Baxter reaches it


def test_require_all_names_the_robot_that_cannot_reach():
    scenario = two_robot_scenario({"Cup": (-0.35, -0.2)}, file="s.yaml")
    check_scenario_reach(scenario)  # the PR2 reaches it
    with pytest.raises(InputError, match=r"s.yaml: objects.Cup.position: out of reach \(baxter: "):
        check_scenario_reach(scenario, require_all=True)


@pytest.mark.parametrize(
    ("change", "path", "words"),
    [
        (lambda s: setattr(s.robots[0], "name", "r2d2"), "robots.r2d2", "unknown robot 'r2d2'"),
        (lambda s: setattr(s.robots[0], "gripper_start", (0.4, 0.0, 0.9)), "robots.pr2.gripper_start",
         "out of reach of pr2"),
        (lambda s: s.objects.update(Teapot=ObjectSpec("Teapot", (0.0, 0.0, 0.65), (0.0, 0.0, 0.65))),
         "objects.Teapot", "unknown object 'Teapot'"),
        (lambda s: setattr(s.objects["Cup"], "position", (0.0, 0.9, 0.65)), "objects.Cup.position",
         "not on the table"),
    ],
    ids=["robot", "gripper_start", "object", "off_table"],
)
def test_bad_scenarios_are_located_errors(change, path, words):
    scenario = two_robot_scenario(file="config/scenarios/x.yaml")
    change(scenario)
    with pytest.raises(InputError) as err:
        World(scenario, settle_time=0.0)
    assert err.value.file == "config/scenarios/x.yaml"
    assert err.value.path == path
    assert words in err.value.reason


def test_the_world_builds_and_checks_the_scenarios_table():
    """A table of another size (the scenario's Table) reaches the body, the on-table check and the reach."""
    narrow = Table(length_x=0.6)
    scenario = two_robot_scenario({"Cup": (0.35, -0.1)}, file="config/scenarios/x.yaml")
    assert reach_table(scenario)[("baxter", "Cup", "position")]  # on today's table, where the Baxter reaches
    scenario.table = narrow
    verdict = reach_table(scenario)[("baxter", "Cup", "position")]
    assert not verdict and "|x| <= 0.28" in verdict.reason
    with pytest.raises(InputError) as err:
        World(scenario, settle_time=0.0)
    assert err.value.path == "objects.Cup.position" and "|x| <= 0.28" in err.value.reason
    scenario.objects["Cup"].position = (0.25, -0.1, 0.65)
    with World(scenario, settle_time=0.0) as world:
        assert world.table == narrow
        low, high = p.getAABB(world.table_body, -1, physicsClientId=world.client)
        assert (high[0] - low[0], high[1] - low[1]) == pytest.approx(narrow.size, abs=1e-3)
        assert high[2] == pytest.approx(narrow.top_z, abs=1e-3)
    assert TableTop.of(narrow).size == narrow.size and TableTop.of(narrow).top_z == narrow.top_z


def test_a_world_closes_and_another_opens():
    first = World(two_robot_scenario({"Tea": (0.0, 0.0)}), settle_time=0.0)
    client = first.client
    first.close()
    assert not p.isConnected(client)
    with World(two_robot_scenario({"Tea": (0.0, 0.0)}), settle_time=0.0) as second:
        assert second.object_names == ["Tea"]


def test_gui_without_a_display_is_a_clear_error_not_an_exit(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    with pytest.raises(RuntimeError, match="needs a display"):
        World(two_robot_scenario(), gui=True)


def test_place_error_takes_a_table_level_place_as_resting_on_the_table(world):
    (x, y, _), _ = world.object_pose("Lettuce")
    assert world.place_error("Lettuce", (x, y, 0.65)) < 1e-3  # scenario files write z = 0.65
    assert world.place_error("Lettuce", (x + 0.03, y, 0.65)) == pytest.approx(0.03, abs=1e-3)


def test_the_world_protocol_answers_from_the_physics():
    scenario = load_scenario(str(REPO / "config" / "scenarios" / "simple_1.yaml"))
    with World(scenario) as w:
        assert w.object_position("Cup") is None
        assert w.held_by("Meat") is None and not w.at_place("Meat")
        w.grasp("baxter", "Meat")
        assert w.held_by("Meat") == "baxter"
        w.release("baxter")
        place = scenario.objects["Meat"].place
        body = w.object_body("Meat")
        p.resetBasePositionAndOrientation(body, (place[0] + 0.015, place[1], w.rest_height("Meat")), (0, 0, 0, 1),
                                          physicsClientId=w.client)
        assert w.at_place("Meat")
        w.grasp("baxter", "Meat")
        assert not w.at_place("Meat")  # in a gripper is not at its place
        w.release("baxter")
        p.resetBasePositionAndOrientation(body, (place[0] + 0.025, place[1], w.rest_height("Meat")), (0, 0, 0, 1),
                                          physicsClientId=w.client)
        assert not w.at_place("Meat")


@pytest.mark.parametrize("base", [(-0.75, 0.0, 0.0), (0.75, 0.0, 0.0), (0.1, -0.9, 0.0), (-0.2, 0.9, 0.0)])
def test_the_kinematic_model_turns_right_as_the_sim_robots_do(base):
    from multi_robot_task_tree.behaviours.motion import right_of

    norm = math.hypot(base[0], base[1])
    start = (base[0] * (1 - 0.3 / norm), base[1] * (1 - 0.3 / norm), 0.9)  # 30 cm in front of the base
    scenario = Scenario(name="t", robots=[RobotSpec("pr2", start, base)], objects={})
    with World(scenario) as w:
        assert right_of(base) == pytest.approx(w.right_direction("pr2"))
