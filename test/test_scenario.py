"""Scenarios: the shipped layouts match their descriptions (docs/task_files.md); every bad field is
located."""

from __future__ import annotations

import copy
import math
from pathlib import Path

import pytest

from multi_robot_task_tree.errors import InputError
from multi_robot_task_tree.scenario import (
    MAX_ROBOTS,
    ObjectSpec,
    RobotSpec,
    Scenario,
    check_task_against_scenario,
    load_scenario,
    parse_scenario,
)
from multi_robot_task_tree.sim.robots import base_yaw
from multi_robot_task_tree.sim.table import ON_TABLE_INSET
from multi_robot_task_tree.table import TABLE, Table
from multi_robot_task_tree.tree.loader import load_task, parse_task

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = REPO / "config" / "scenarios"
TASKS = REPO / "config" / "tasks"
TEA = {"Cup", "Sugar", "Tea"}
SANDWICH = {"Left_Bread", "Meat", "Lettuce", "Right_Bread"}
REACH = 0.55  # the pybullet arms reach this far horizontally from their base (with a little slack below)
MIN_GAP = 0.08  # objects, and the spots they are put down on, at least this far apart


def scenario(name: str) -> Scenario:
    return load_scenario(str(SCENARIOS / f"{name}.yaml"))


def nearest_robot(scn: Scenario, point) -> str:
    return min(scn.robots, key=lambda robot: math.dist(robot.base[:2], point[:2])).name


def nearest_by_object(scn: Scenario) -> dict[str, str]:
    return {name: nearest_robot(scn, obj.position) for name, obj in scn.objects.items()}


# ---- the shipped scenario files -----------------------------------------------------------------------

ALL = sorted(path.stem for path in SCENARIOS.glob("*.yaml"))


def test_all_expected_scenarios_ship():
    expected = {f"simple_{i}" for i in (1, 2, 3)} | {f"tea_time_{i}" for i in (1, 2, 3)}
    assert expected | {"team_4", "capabilities_demo"} <= set(ALL)


CENTRE_ROW = {"simple_3"}  # objects halfway between the robots by design: no robot is nearest
SIM_HALF_X = TABLE.length_x / 2 - ON_TABLE_INSET  # how far along x the sim puts objects: inside its table's edge


@pytest.mark.parametrize("name", ALL)
def test_every_shipped_scenario_loads_and_fits_the_arms(name):
    scn = scenario(name)
    assert scn.name == name and scn.description
    text = (SCENARIOS / f"{name}.yaml").read_text()
    assert text.startswith("# "), "each file starts with a comment describing its layout"
    points = [
        (f"{o.name}.{kind}", p)
        for o in scn.objects.values()
        for kind, p in (("position", o.position), ("place", o.place))
    ]
    for i, (first, p) in enumerate(points):
        assert abs(p[0]) <= SIM_HALF_X, f"{first} is off the pybullet table"
        for second, q in points[i + 1 :]:
            assert math.dist(p[:2], q[:2]) >= MIN_GAP - 1e-9, f"{first} and {second} are too close"
    for obj in scn.objects.values():
        assert 0.62 <= obj.position[2] <= 0.70 and 0.62 <= obj.place[2] <= 0.70
        if name in CENTRE_ROW:
            continue
        robot = scn.robot(nearest_robot(scn, obj.position))
        # the robot nearest an object can reach both where it is and where it goes
        assert math.dist(robot.base[:2], obj.position[:2]) <= REACH, obj.name
        assert math.dist(robot.base[:2], obj.place[:2]) <= REACH, obj.name
        # the robot nearest by base is also nearest by gripper start, so potentials agree with the layout
        by_gripper = min(scn.robots, key=lambda r: math.dist(r.gripper_start[:2], obj.position[:2]))
        assert by_gripper.name == robot.name, obj.name
    for robot in scn.robots:
        # each gripper starts above the table, in front of its own robot
        assert robot.gripper_start[2] > 0.62
        # (along the way it faces, sim/robots.py base_yaw: x at the table's ends, y beside it)
        yaw = base_yaw(robot.base)
        facing = (math.cos(yaw), math.sin(yaw))
        ahead = sum((g - b) * f for g, b, f in zip(robot.gripper_start[:2], robot.base[:2], facing, strict=True))
        assert 0 < ahead < -sum(b * f for b, f in zip(robot.base[:2], facing, strict=True)), robot.name


@pytest.mark.parametrize("name", ["simple_1", "simple_2", "simple_3"])
def test_simple_scenarios_run_the_simple_tasks(name):
    scn = scenario(name)
    assert scn.robot_names == ["pr2", "baxter"]
    assert set(scn.objects) == SANDWICH
    for task in ("then", "and", "or", "sandwich"):
        check_task_against_scenario(load_task(str(TASKS / f"{task}.yaml")), scn)


def test_simple_1_and_2_put_each_pair_of_objects_near_its_robot():
    assert nearest_by_object(scenario("simple_1")) == {
        "Left_Bread": "baxter",
        "Meat": "baxter",
        "Lettuce": "pr2",
        "Right_Bread": "pr2",
    }
    assert nearest_by_object(scenario("simple_2")) == {
        "Left_Bread": "pr2",
        "Meat": "pr2",
        "Lettuce": "baxter",
        "Right_Bread": "baxter",
    }


@pytest.mark.parametrize("name", ["simple_1", "simple_2"])
def test_simple_places_lie_between_and_in_front_of_each_robots_pair(name):
    scn = scenario(name)
    for robot in scn.robots:
        mine = [obj for obj in scn.objects.values() if nearest_robot(scn, obj.position) == robot.name]
        assert len(mine) == 2
        low, high = sorted(obj.position[1] for obj in mine)
        for obj in mine:
            assert low < obj.place[1] < high  # between the two objects (across the robot's view)
            # in front of them: nearer the robot than either object
            assert all(abs(obj.place[0] - robot.base[0]) < abs(o.position[0] - robot.base[0]) for o in mine)


def test_simple_3_is_one_row_on_the_centre_line_with_places_behind_each_robots_right_pair():
    scn = scenario("simple_3")
    assert {obj.position[0] for obj in scn.objects.values()} == {0.0}  # halfway between the robots
    pr2, baxter = scn.robot("pr2"), scn.robot("baxter")
    for obj in scn.objects.values():
        assert math.dist(pr2.base[:2], obj.position[:2]) == pytest.approx(
            math.dist(baxter.base[:2], obj.position[:2])
        )
    # as seen from the PR2, left to right: Left_Bread, Meat, Lettuce, Right_Bread
    assert sorted(scn.objects, key=lambda o: -scn.objects[o].position[1]) == [
        "Left_Bread",
        "Meat",
        "Lettuce",
        "Right_Bread",
    ]
    right_side = {"pr2": -1.0, "baxter": 1.0}  # pr2 faces +x, so its right is -y; baxter faces -x: +y
    for robot in scn.robots:
        pair = [
            obj for obj in scn.objects.values() if math.copysign(1, obj.position[1]) == right_side[robot.name]
        ]
        assert len(pair) == 2
        low, high = sorted(obj.position[1] for obj in pair)
        for obj in pair:
            assert low < obj.place[1] < high  # between the two objects on the robot's right
            # behind them: further from this robot than the row
            assert abs(obj.place[0] - robot.base[0]) > abs(obj.position[0] - robot.base[0])


@pytest.mark.parametrize("name", ["tea_time_1", "tea_time_2", "tea_time_3", "team_4", "capabilities_demo"])
def test_tea_time_layouts_keep_tea_on_the_pr2s_right_and_sandwich_on_its_left(name):
    scn = scenario(name)
    assert set(scn.objects) == TEA | SANDWICH
    for obj in scn.objects.values():
        side = -1 if obj.name in TEA else 1
        assert math.copysign(1, obj.position[1]) == side and math.copysign(1, obj.place[1]) == side, obj.name
    check_task_against_scenario(load_task(str(TASKS / "tea_time.yaml")), scn)


def test_tea_time_1_each_robot_is_nearest_one_sub_task():
    nearest = nearest_by_object(scenario("tea_time_1"))
    assert {nearest[o] for o in TEA} == {"pr2"} and {nearest[o] for o in SANDWICH} == {"baxter"}


def test_tea_time_2_the_baxter_is_nearest_the_sandwich_and_part_of_the_tea():
    nearest = nearest_by_object(scenario("tea_time_2"))
    assert {nearest[o] for o in SANDWICH} == {"baxter"}
    tea_of_baxter = {o for o in TEA if nearest[o] == "baxter"}
    assert tea_of_baxter and tea_of_baxter != TEA


def test_tea_time_3_each_robot_is_nearest_one_item_of_the_others_sub_task():
    nearest = nearest_by_object(scenario("tea_time_3"))
    assert [o for o in TEA if nearest[o] == "baxter"] == ["Tea"]
    assert [o for o in SANDWICH if nearest[o] == "pr2"] == ["Left_Bread"]


def test_team_4_has_two_robots_on_each_side_and_every_robot_is_nearest_something():
    scn = scenario("team_4")
    assert len(scn.robots) == 4
    assert sorted(math.copysign(1, robot.base[0]) for robot in scn.robots) == [-1, -1, 1, 1]
    assert set(nearest_by_object(scn).values()) == set(scn.robot_names)


def test_capabilities_demo_keeps_the_baxter_to_the_sandwich():
    scn = scenario("capabilities_demo")
    tree = load_task(str(TASKS / "tea_time.yaml"))
    for leaf in tree.leaves:
        assert scn.can_do("pr2", leaf.label, leaf.obj)
        assert scn.can_do("baxter", leaf.label, leaf.obj) is (leaf.obj in SANDWICH)
    check_task_against_scenario(tree, scn)


# ---- lookups ------------------------------------------------------------------------------------------


def test_robot_lookup_and_unknown_robot_names():
    scn = scenario("simple_1")
    assert scn.robot("baxter").base == (0.75, 0.0, 0.0)
    with pytest.raises(InputError) as caught:
        scn.robot("baxtor")
    err = caught.value
    assert err.file == str(SCENARIOS / "simple_1.yaml") and err.path == "robots"
    assert err.reason == "unknown robot 'baxtor' (did you mean 'baxter'?); this scenario has pr2, baxter"


def test_can_do_matches_by_label_behaviour_or_object():
    robots = [
        RobotSpec("a", (0.4, 0, 0.8), (0.7, 0, 0), can_do=["PickAndPlace(Cup)"]),
        RobotSpec("b", (-0.4, 0, 0.8), (-0.7, 0, 0), can_do=["PickAndPlace"]),
        RobotSpec("c", (0.4, 0.3, 0.8), (0.7, 0.3, 0), can_do=["Tea"]),
        RobotSpec("d", (-0.4, 0.3, 0.8), (-0.7, 0.3, 0), can_do=[]),
        RobotSpec("e", (-0.4, -0.3, 0.8), (-0.7, -0.3, 0)),
    ]
    scn = Scenario("s", robots, {}, None)
    assert scn.can_do("a", "PickAndPlace(Cup)", "Cup") and not scn.can_do("a", "PickAndPlace(Tea)", "Tea")
    assert scn.can_do("b", "PickAndPlace(Tea)", "Tea") and not scn.can_do("b", "Pour(Tea)", "Tea")
    assert scn.can_do("c", "Pour(Tea)", "Tea") and not scn.can_do("c", "PickAndPlace(Cup)", "Cup")
    assert not scn.can_do("d", "PickAndPlace(Cup)", "Cup")
    assert scn.can_do(robots[4], "Anything(X)", "X")


# ---- bad scenario files -------------------------------------------------------------------------------

GOOD = {
    "name": "s",
    "robots": {
        "pr2": {"base": [-0.75, 0.0, 0.0], "gripper_start": [-0.45, -0.15, 0.85]},
        "baxter": {"base": [0.75, 0.0, 0.0], "gripper_start": [0.45, 0.15, 0.85]},
    },
    "objects": {
        "Cup": {"position": [-0.35, -0.25, 0.65], "place": [-0.35, -0.05, 0.65]},
        "Tea": {"position": [0.35, -0.25, 0.65], "place": [0.35, -0.05, 0.65]},
    },
}


def with_change(path: str, value: object) -> dict:
    """GOOD with the dotted ``path`` set to ``value`` (or removed when value is DELETE)."""
    data = copy.deepcopy(GOOD)
    *parents, last = path.split(".")
    target = data
    for key in parents:
        target = target[key]
    if value is DELETE:
        del target[last]
    else:
        target[last] = value
    return data


DELETE = object()


def test_the_good_example_parses():
    scn = parse_scenario(GOOD)
    assert scn.file is None and scn.robot_names == ["pr2", "baxter"]
    assert scn.objects["Cup"] == ObjectSpec("Cup", (-0.35, -0.25, 0.65), (-0.35, -0.05, 0.65))
    assert scn.robot("pr2").can_do is None


@pytest.mark.parametrize(
    "path, value, where, reason",
    [
        # top level
        ("name", DELETE, "", "missing key 'name'"),
        ("robots", DELETE, "", "missing key 'robots'"),
        ("objects", DELETE, "", "missing key 'objects'"),
        (
            "robot",
            {},
            "robot",
            "unknown key 'robot' (did you mean 'robots'?); expected name, robots, objects, description",
        ),
        ("name", "a/b", "name", "the scenario name must be 1 to 64 letters"),
        ("description", 3, "description", "must be a string, got a number 3"),
        # robots
        ("robots", {}, "robots", "must be a non-empty mapping of robot name -> {base, gripper_start}"),
        ("robots", ["pr2"], "robots", "got a list"),
        (
            "robots.pr2",
            None,
            "robots.pr2",
            "must be a mapping {base: [x, y, z], gripper_start: [x, y, z]}, got nothing",
        ),
        (
            "robots.bad name",
            {"base": [0, 1, 0], "gripper_start": [0, 0.5, 0.8]},
            "robots.bad name",
            "robot name 'bad name' must be 1 to 32 letters, digits, '_' or '-'",
        ),
        (
            "robots." + "r" * 33,
            {"base": [0, 1, 0], "gripper_start": [0, 0.5, 0.8]},
            "robots." + "r" * 33,
            "must be 1 to 32",
        ),
        ("robots.pr2.base", DELETE, "robots.pr2", "missing key 'base'"),
        ("robots.pr2.gripper_start", DELETE, "robots.pr2", "missing key 'gripper_start'"),
        (
            "robots.pr2.gripper",
            [0, 0, 1],
            "robots.pr2.gripper",
            "unknown key 'gripper' (did you mean 'gripper_start'?)",
        ),
        ("robots.pr2.cando", [], "robots.pr2.cando", "(did you mean 'can_do'?)"),
        (
            "robots.pr2.base",
            [0, 0],
            "robots.pr2.base",
            "must be a list of three numbers [x, y, z] in metres, got a list [0, 0]",
        ),
        ("robots.pr2.base", "0 0 0", "robots.pr2.base", "got a string '0 0 0'"),
        ("robots.pr2.base", [0, "0", 0], "robots.pr2.base", "y must be a number, got a string '0'"),
        ("robots.pr2.base", [True, 0, 0], "robots.pr2.base", "x must be a number, got a boolean True"),
        ("robots.pr2.base", [0, 0, float("nan")], "robots.pr2.base", "z must be a finite number, got nan"),
        (
            "robots.pr2.gripper_start",
            [float("inf"), 0, 1],
            "robots.pr2.gripper_start",
            "x must be a finite number, got inf",
        ),
        (
            "robots.pr2.base",
            [5, 0, 0],
            "robots.pr2.base",
            "(5, 0) is 5.00 m from the table centre (at most 3 m)",
        ),
        (
            "robots.pr2.gripper_start",
            [-0.4, 0, -1],
            "robots.pr2.gripper_start",
            "z = -1 must be between 0 and 2.5",
        ),
        (
            "robots.baxter.base",
            [-0.7, 0.05, 0],
            "robots.baxter.base",
            "baxter stands 7.1 cm from pr2: robot bases must be at least 20 cm apart",
        ),
        (
            "robots.pr2.can_do",
            "Cup",
            "robots.pr2.can_do",
            "must be a list of object names, behaviour names or 'Behaviour(Object)', got a string",
        ),
        (
            "robots.pr2.can_do",
            ["Cup", "Cupp"],
            "robots.pr2.can_do[1]",
            "'Cupp' names nothing known (did you mean 'Cup'?): use one of this scenario's objects (Cup, Tea), a behaviour (PickAndPlace) or 'Behaviour(Object)'",
        ),
        (
            "robots.pr2.can_do",
            ["PickAndPlace(Sugar)"],
            "robots.pr2.can_do[0]",
            "'PickAndPlace(Sugar)' names nothing known",
        ),
        ("robots.pr2.can_do", [["Cup"]], "robots.pr2.can_do[0]", "['Cup'] names nothing known"),
        # objects
        ("objects", {}, "objects", "must be a non-empty mapping of object name -> {position, place}"),
        (
            "objects.Cup",
            [0, 0, 0.65],
            "objects.Cup",
            "must be a mapping {position: [x, y, z], place: [x, y, z]}, got a list",
        ),
        (
            "objects.Big Cup",
            {"position": [0.3, 0.3, 0.65], "place": [0.4, 0.3, 0.65]},
            "objects.Big Cup",
            "object name 'Big Cup' is not an identifier",
        ),
        ("objects.Cup.place", DELETE, "objects.Cup", "missing key 'place'"),
        (
            "objects.Cup.pose",
            [0, 0, 0.65],
            "objects.Cup.pose",
            "unknown key 'pose'; expected position, place",
        ),
        (
            "objects.Cup.position",
            [0.7, 0, 0.65],
            "objects.Cup.position",
            "(0.7, 0) is off the table: |x| must be at most 0.5 and |y| at most 0.65",
        ),
        ("objects.Cup.place", [0, -0.7, 0.65], "objects.Cup.place", "(0, -0.7) is off the table"),
        (
            "objects.Cup.position",
            [0, 0, 0.3],
            "objects.Cup.position",
            "z = 0.3 does not rest on the table top (z = 0.62): it must be between 0.6 and 0.8",
        ),
        (
            "objects.Tea.place",
            [-0.33, -0.07, 0.66],
            "objects.Tea.place",
            "the place of Tea is 3.0 cm from the place of Cup: place poses must be at least 6 cm apart",
        ),
        (
            "objects.Cup.position",
            [-0.36, -0.06, 0.65],
            "objects.Cup.position",
            "Cup starts 1.4 cm from its place, so it is already there (within 2 cm)",
        ),
    ],
)
def test_each_bad_field_is_named_with_the_reason(path, value, where, reason):
    with pytest.raises(InputError) as caught:
        parse_scenario(with_change(path, value), "scn.yaml")
    err = caught.value
    assert (err.file, err.path) == ("scn.yaml", where)
    assert reason in err.reason, err.reason


def test_team_size_is_bounded():
    robots = {
        f"r{i}": {"base": [-2.4 + 0.3 * i, 1.0, 0.0], "gripper_start": [0.0, 0.5, 0.9]}
        for i in range(MAX_ROBOTS + 1)
    }
    with pytest.raises(InputError, match=f"too many robots: {MAX_ROBOTS + 1} \\(at most {MAX_ROBOTS}\\)"):
        parse_scenario({**GOOD, "robots": robots})
    del robots[f"r{MAX_ROBOTS}"]
    assert len(parse_scenario({**GOOD, "robots": robots}).robots) == MAX_ROBOTS


def test_not_a_mapping_and_files_on_disk(tmp_path):
    with pytest.raises(
        InputError,
        match="a scenario file must be a mapping with keys 'name', 'robots', 'objects', got a list",
    ):
        parse_scenario([1, 2])
    missing = tmp_path / "missing.yaml"
    with pytest.raises(InputError, match="no such file"):
        load_scenario(str(missing))
    broken = tmp_path / "broken.yaml"
    broken.write_text("name: s\nrobots: {pr2: [}\n")
    with pytest.raises(InputError) as caught:
        load_scenario(str(broken))
    assert str(caught.value).startswith(f"{broken}: not YAML: line 2, column 16: ")


# ---- the task against the scenario -------------------------------------------------------------------


def test_an_object_the_scenario_lacks_names_the_scenario_file_and_the_leaf():
    tree = load_task(str(TASKS / "tea_time.yaml"))
    with pytest.raises(InputError) as caught:
        check_task_against_scenario(tree, scenario("simple_1"))
    err = caught.value
    assert err.file == str(SCENARIOS / "simple_1.yaml") and err.path == "objects"
    assert err.reason == (
        "the task 'tea_time' needs object 'Cup' (PickAndPlace(Cup) at root.AND[0].THEN[0]), which this scenario "
        "lacks; it has Left_Bread, Meat, Lettuce, Right_Bread"
    )


def test_a_misspelt_object_gets_a_did_you_mean():
    tree = parse_task({"name": "t", "root": {"AND": ["PickAndPlace(Cup)", "PickAndPlace(Tee)"]}})
    with pytest.raises(
        InputError,
        match=r"needs object 'Tee' \(PickAndPlace\(Tee\) at root.AND\[1\]\).*\(did you mean 'Tea'\?\)",
    ):
        check_task_against_scenario(tree, parse_scenario(GOOD, "scn.yaml"))


def restricted(pr2: list[str] | None, baxter: list[str] | None) -> Scenario:
    data = copy.deepcopy(GOOD)
    data["objects"]["Sugar"] = {"position": [-0.45, -0.35, 0.65], "place": [-0.45, -0.15, 0.65]}
    for name, can_do in (("pr2", pr2), ("baxter", baxter)):
        if can_do is not None:
            data["robots"][name]["can_do"] = can_do
    return parse_scenario(data, "scn.yaml")


TEA_TREE = {
    "name": "tea",
    "root": {"THEN": ["PickAndPlace(Cup)", {"AND": ["PickAndPlace(Sugar)", "PickAndPlace(Tea)"]}]},
}


def test_a_step_no_robot_may_take_refuses_the_task_naming_step_and_why():
    tree = parse_task(TEA_TREE)
    check_task_against_scenario(tree, restricted(["Cup", "Sugar"], ["Tea"]))  # together they can
    with pytest.raises(InputError) as caught:
        check_task_against_scenario(tree, restricted(["Cup"], ["Tea"]))
    err = caught.value
    assert (err.file, err.path) == ("scn.yaml", "robots")
    assert err.reason == (
        "no robot of this team can finish the task 'tea': step PickAndPlace(Sugar) at root.THEN[1].AND[0]: "
        "no robot may take it (pr2 can_do ['Cup']; baxter can_do ['Tea'])"
    )


def test_an_or_is_finishable_when_one_alternative_is():
    tree = parse_task({"name": "either", "root": {"OR": ["PickAndPlace(Cup)", "PickAndPlace(Sugar)"]}})
    check_task_against_scenario(tree, restricted(["Sugar"], ["Tea"]))
    with pytest.raises(InputError) as caught:
        check_task_against_scenario(tree, restricted(["Tea"], []))
    assert caught.value.reason.startswith(
        "no robot of this team can finish the task 'either': no alternative of the OR at root can be done: "
        "step PickAndPlace(Cup) at root.OR[0]: no robot may take it"
    )
    assert "step PickAndPlace(Sugar) at root.OR[1]" in caught.value.reason


def test_capabilities_by_behaviour_name_or_label():
    tree = parse_task(TEA_TREE)
    check_task_against_scenario(tree, restricted(["PickAndPlace"], []))
    check_task_against_scenario(
        tree, restricted(["PickAndPlace(Cup)", "PickAndPlace(Sugar)"], ["PickAndPlace(Tea)"])
    )


def test_every_scenario_stands_on_todays_table():
    assert scenario("simple_1").table == TABLE == Table(0.9, 1.2)
    assert TABLE.top_z == 0.62 and TABLE.size == (0.9, 1.2)
    assert TABLE.covers(0.45, -0.6) and not TABLE.covers(0.46, 0.0) and not TABLE.covers(0.0, 0.61)
    assert TABLE.covers(0.43, 0.0, inset=0.02) and not TABLE.covers(0.44, 0.0, inset=0.02)
    assert TABLE.covers(0.5, 0.65, inset=-0.05) and not TABLE.covers(0.51, 0.0, inset=-0.05)
