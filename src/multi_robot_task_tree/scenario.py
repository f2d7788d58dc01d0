"""Scenario files: where the robots stand, where their grippers start, where each object is and goes.

One file serves every consumer: the kinematic team of ``run_experiment``, the pybullet world and the
analysis all read the same :class:`Scenario`, so a layout is described once.

Frame (docs/task_files.md): the table's centre is the origin, its top at z = 0.62 m, 0.9 m along x
(between the robots) and 1.2 m along y (the scenario's :class:`~multi_robot_task_tree.table.Table`, today
always :data:`~multi_robot_task_tree.table.TABLE`); ``pr2`` stands on the -x side facing +x, ``baxter`` on
the +x side facing -x; "left" and "right" are as seen from the PR2 (its left is +y). Distances are metres.

Like task files, every mistake is one :class:`InputError` naming the file, the field
(``robots.pr2.gripper_start``) and the reason; no other exception leaves this module.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

from multi_robot_task_tree.errors import InputError
from multi_robot_task_tree.geometry import Point, horizontal_distance
from multi_robot_task_tree.table import TABLE, Table
from multi_robot_task_tree.tolerances import MIN_PLACE_SEPARATION_M, PLACE_TOLERANCE_M
from multi_robot_task_tree.tree.loader import BEHAVIOURS, node_path
from multi_robot_task_tree.tree.nodes import Behaviour, Node, TaskTree
from multi_robot_task_tree.validation import (
    IDENTIFIER,
    check_keys,
    describe,
    did_you_mean,
    join,
    name_and_description,
    read_yaml,
    show,
)

TABLE_MARGIN = 0.05  # an object may overhang the edge this much (its centre), no more
OBJECT_Z_RANGE = (0.60, 0.80)  # objects rest on the table top
WORK_AREA = 3.0  # robot bases and gripper starts lie within this horizontal distance of the table centre
GRIPPER_Z_RANGE = (0.0, 2.5)
BASE_Z_RANGE = (-0.5, 1.5)
MIN_BASE_SEPARATION = 0.2  # two robots cannot stand in the same spot
MAX_ROBOTS = 16
MAX_OBJECTS = 64
ROBOT_NAME = re.compile(r"[A-Za-z0-9_-]{1,32}")

TOP_LEVEL_REQUIRED = ("name", "robots", "objects")
TOP_LEVEL_OPTIONAL = ("description",)
ROBOT_REQUIRED = ("base", "gripper_start")
ROBOT_OPTIONAL = ("can_do",)
OBJECT_REQUIRED = ("position", "place")


@dataclass
class RobotSpec:
    """One robot of the team: where it stands and where its working gripper starts."""

    name: str
    gripper_start: Point
    base: Point
    can_do: list[str] | None = None  # behaviour names, 'Behaviour(Object)' labels or object names; None = all


@dataclass
class ObjectSpec:
    """One object: where it rests at the start (``position``) and where its behaviour puts it (``place``)."""

    name: str
    position: Point
    place: Point


@dataclass
class Scenario:
    """A whole layout. ``robots`` keeps the file's order, which is the team's order everywhere."""

    name: str
    robots: list[RobotSpec]
    objects: dict[str, ObjectSpec]
    file: str | None = None
    description: str = ""
    table: Table = TABLE
    _by_name: dict[str, RobotSpec] = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        self._by_name = {robot.name: robot for robot in self.robots}

    @property
    def robot_names(self) -> list[str]:
        return [robot.name for robot in self.robots]

    def robot(self, name: str) -> RobotSpec:
        """The robot called ``name``; an unknown name is the user's mistake, so InputError."""
        if name in self._by_name:
            return self._by_name[name]
        raise InputError(
            self.file,
            "robots",
            f"unknown robot {show(name)}{did_you_mean(name, self._by_name)}; "
            f"this scenario has {', '.join(self.robot_names)}",
        )

    def can_do(self, robot: str | RobotSpec, leaf_label: str, obj: str) -> bool:
        """May ``robot`` take the leaf ``leaf_label`` (e.g. ``PickAndPlace(Cup)``) on object ``obj``?

        A ``can_do`` entry matches by the whole label, by the behaviour's name (every leaf of that
        behaviour) or by the object's name (every behaviour on that object).
        """
        spec = robot if isinstance(robot, RobotSpec) else self.robot(robot)
        if spec.can_do is None:
            return True
        behaviour = leaf_label.split("(", 1)[0]
        return any(entry in (leaf_label, behaviour, obj) for entry in spec.can_do)


def load_scenario(path: str) -> Scenario:
    """Read and validate a scenario file; raises :class:`InputError` on any problem."""
    return parse_scenario(read_yaml(path), file=str(path))


def parse_scenario(data: object, file: str | None = None) -> Scenario:
    """Build a :class:`Scenario` from already-parsed YAML data."""
    if not isinstance(data, dict):
        raise InputError(
            file,
            "",
            f"a scenario file must be a mapping with keys 'name', 'robots', 'objects', got {describe(data)}",
        )
    check_keys(data, file, "", TOP_LEVEL_REQUIRED, TOP_LEVEL_OPTIONAL)
    name, description = name_and_description(data, file, "scenario")
    table = TABLE  # every scenario's, for now
    objects = _parse_objects(data["objects"], file, table)
    robots = _parse_robots(data["robots"], file, objects)
    return Scenario(name=name, robots=robots, objects=objects, file=file, description=description, table=table)


def _section(data: object, file: str | None, key: str, mapping: str, limit: int) -> dict:
    """The ``objects`` or ``robots`` mapping: not empty, at most ``limit`` entries (``mapping``: what it maps)."""
    if not isinstance(data, dict) or not data:
        raise InputError(file, key, f"must be a non-empty mapping of {mapping}, got {describe(data)}")
    if len(data) > limit:
        raise InputError(file, key, f"too many {key}: {len(data)} (at most {limit})")
    return data


def _parse_objects(data: object, file: str | None, table: Table) -> dict[str, ObjectSpec]:
    objects: dict[str, ObjectSpec] = {}
    for name, spec in _section(data, file, "objects", "object name -> {position, place}", MAX_OBJECTS).items():
        path = join("objects", name)
        if not isinstance(name, str) or not IDENTIFIER.fullmatch(name):
            raise InputError(
                file,
                path,
                f"object name {show(name)} is not an identifier (a letter or '_', then letters, digits or '_', at most 64)",
            )
        if not isinstance(spec, dict):
            raise InputError(
                file,
                path,
                f"must be a mapping {{position: [x, y, z], place: [x, y, z]}}, got {describe(spec)}",
            )
        check_keys(spec, file, path, OBJECT_REQUIRED)
        position = _on_table(_vector(spec["position"], file, f"{path}.position"), table, file, f"{path}.position")
        place = _on_table(_vector(spec["place"], file, f"{path}.place"), table, file, f"{path}.place")
        start_gap = horizontal_distance(position, place)
        if start_gap <= PLACE_TOLERANCE_M:
            # The world would call its PickAndPlace done before anyone moved it.
            raise InputError(file, f"{path}.position",
                             f"{name} starts {start_gap * 100:.1f} cm from its place, so it is already there "
                             f"(within {PLACE_TOLERANCE_M * 100:.0f} cm): put it farther from its place")
        objects[name] = ObjectSpec(name, position, place)
    _check_places_apart(objects, file)
    return objects


def _check_places_apart(objects: dict[str, ObjectSpec], file: str | None) -> None:
    specs = list(objects.values())
    for i, first in enumerate(specs):
        for second in specs[i + 1 :]:
            gap = math.dist(first.place, second.place)
            if gap < MIN_PLACE_SEPARATION_M:
                raise InputError(
                    file,
                    f"objects.{second.name}.place",
                    f"the place of {second.name} is {gap * 100:.1f} cm from the place of {first.name}: "
                    f"place poses must be at least {MIN_PLACE_SEPARATION_M * 100:.0f} cm apart",
                )


def check_starts_apart(scenario: Scenario, min_gap: float = MIN_PLACE_SEPARATION_M) -> None:
    """Objects that start closer than ``min_gap`` would be inside each other in a physical world.

    Only worlds with bodies (pybullet) call this: for kinematic robots an object is a point, and the
    random layouts of the benchmarks and the fault campaign need not keep their objects apart.
    """
    specs = list(scenario.objects.values())
    for i, first in enumerate(specs):
        for second in specs[i + 1 :]:
            gap = math.dist(first.position, second.position)
            if gap < min_gap:
                raise InputError(
                    scenario.file,
                    f"objects.{second.name}.position",
                    f"{second.name} starts {gap * 100:.1f} cm from {first.name}: in the simulated world objects "
                    f"must start at least {min_gap * 100:.0f} cm apart",
                )


def _parse_robots(data: object, file: str | None, objects: dict[str, ObjectSpec]) -> list[RobotSpec]:
    robots: list[RobotSpec] = []
    for name, spec in _section(data, file, "robots", "robot name -> {base, gripper_start}", MAX_ROBOTS).items():
        path = join("robots", name)
        if not isinstance(name, str) or not ROBOT_NAME.fullmatch(name):
            raise InputError(
                file, path, f"robot name {show(name)} must be 1 to 32 letters, digits, '_' or '-'"
            )
        if not isinstance(spec, dict):
            raise InputError(
                file,
                path,
                f"must be a mapping {{base: [x, y, z], gripper_start: [x, y, z]}}, got {describe(spec)}",
            )
        check_keys(spec, file, path, ROBOT_REQUIRED, ROBOT_OPTIONAL)
        base = _vector(spec["base"], file, f"{path}.base")
        _in_work_area(base, BASE_Z_RANGE, file, f"{path}.base")
        gripper = _vector(spec["gripper_start"], file, f"{path}.gripper_start")
        _in_work_area(gripper, GRIPPER_Z_RANGE, file, f"{path}.gripper_start")
        can_do = _parse_can_do(spec["can_do"], file, f"{path}.can_do", objects) if "can_do" in spec else None
        for other in robots:
            gap = math.dist(base[:2], other.base[:2])
            if gap < MIN_BASE_SEPARATION:
                raise InputError(
                    file,
                    f"{path}.base",
                    f"{name} stands {gap * 100:.1f} cm from {other.name}: robot bases must be at least "
                    f"{MIN_BASE_SEPARATION * 100:.0f} cm apart",
                )
        robots.append(RobotSpec(name=name, gripper_start=gripper, base=base, can_do=can_do))
    return robots


def _parse_can_do(data: object, file: str | None, path: str, objects: dict[str, ObjectSpec]) -> list[str]:
    if not isinstance(data, list):
        raise InputError(
            file,
            path,
            f"must be a list of object names, behaviour names or 'Behaviour(Object)', got {describe(data)}",
        )
    known = set(objects) | BEHAVIOURS | {f"{b}({o})" for b in BEHAVIOURS for o in objects}
    entries: list[str] = []
    for i, entry in enumerate(data):
        if not isinstance(entry, str) or entry not in known:
            raise InputError(
                file,
                f"{path}[{i}]",
                f"{show(entry)} names nothing known{did_you_mean(entry, known)}: use one of this scenario's objects "
                f"({', '.join(objects)}), a behaviour ({', '.join(sorted(BEHAVIOURS))}) or 'Behaviour(Object)'",
            )
        entries.append(entry)
    return entries


def _vector(data: object, file: str | None, path: str) -> Point:
    if not isinstance(data, list) or len(data) != 3:
        raise InputError(
            file, path, f"must be a list of three numbers [x, y, z] in metres, got {describe(data)}"
        )
    values = []
    for axis, value in zip("xyz", data, strict=True):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise InputError(file, path, f"{axis} must be a number, got {describe(value)}")
        if not math.isfinite(value):
            raise InputError(file, path, f"{axis} must be a finite number, got {value}")
        values.append(float(value))
    return (values[0], values[1], values[2])


def _on_table(point: Point, table: Table, file: str | None, path: str) -> Point:
    """Objects rest on the table top: refuse a point beside, under or high above it."""
    x, y, z = point
    if not table.covers(x, y, inset=-TABLE_MARGIN):
        raise InputError(
            file,
            path,
            f"({x:g}, {y:g}) is off the table: |x| must be at most {table.length_x / 2 + TABLE_MARGIN:g} and "
            f"|y| at most {table.width_y / 2 + TABLE_MARGIN:g} "
            f"(table {table.length_x:g} m x {table.width_y:g} m centred on the origin)",
        )
    low, high = OBJECT_Z_RANGE
    if not low <= z <= high:
        raise InputError(
            file,
            path,
            f"z = {z:g} does not rest on the table top (z = {table.top_z:g}): it must be between {low:g} and {high:g}",
        )
    return point


def _in_work_area(point: Point, z_range: tuple[float, float], file: str | None, path: str) -> None:
    x, y, z = point
    if math.hypot(x, y) > WORK_AREA:
        raise InputError(
            file,
            path,
            f"({x:g}, {y:g}) is {math.hypot(x, y):.2f} m from the table centre (at most {WORK_AREA:g} m)",
        )
    low, high = z_range
    if not low <= z <= high:
        raise InputError(file, path, f"z = {z:g} must be between {low:g} and {high:g}")


# ---- the task against the scenario -------------------------------------------------------------------


def check_task_against_scenario(tree: TaskTree, scenario: Scenario) -> None:
    """Refuse, before anything starts, a task this team cannot finish in this layout.

    Every object the task names must be in the scenario, and the ``can_do`` restrictions must leave,
    for every step the task needs, at least one robot that may take it (a goal needs the children its
    kind says: an OR only one).
    """
    for leaf in tree.leaves:
        if leaf.obj not in scenario.objects:
            raise InputError(
                scenario.file,
                "objects",
                f"the task {tree.name!r} needs object {leaf.obj!r} ({leaf.label} at {node_path(leaf)}), "
                f"which this scenario lacks{did_you_mean(leaf.obj, scenario.objects)}; "
                f"it has {', '.join(scenario.objects)}",
            )
    problem = _unfinishable(tree.root, scenario)
    if problem is not None:
        raise InputError(
            scenario.file, "robots", f"no robot of this team can finish the task {tree.name!r}: {problem}"
        )


def _unfinishable(node: Node, scenario: Scenario) -> str | None:
    """Why ``node`` cannot be finished by the team, or None when it can."""
    if isinstance(node, Behaviour):
        if any(scenario.can_do(robot, node.label, node.obj) for robot in scenario.robots):
            return None
        limits = "; ".join(f"{robot.name} can_do {robot.can_do}" for robot in scenario.robots)
        return f"step {node.label} at {node_path(node)}: no robot may take it ({limits})"
    reasons = [_unfinishable(child, scenario) for child in node.children]
    if node.complete([reason is None for reason in reasons]):
        return None
    if node.needed() < len(node.children):  # a choice among alternatives: too few of them can be done
        few = "no alternative" if node.needed() == 1 else f"fewer than {node.needed()} alternatives"
        return f"{few} of the {node.kind} at {node_path(node)} can be done: " + " / ".join(
            reason for reason in reasons if reason
        )
    return next(reason for reason in reasons if reason is not None)
