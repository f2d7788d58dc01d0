"""Can a robot's right arm grasp, or put something down, at a position? And: does a scenario make sense?

"Reachable" means what the pick-and-place motion needs there: a top-down tool pose at the grasp height
and one at travel height above it, both solved by inverse kinematics to within 5 mm. The check runs on
the robot's own kinematics (a shadow copy, no world needed), so a scenario file can be validated at
launch, before any node starts, with an error that names the file and the field.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import pybullet as p

from multi_robot_task_tree.checks import Check
from multi_robot_task_tree.errors import InputError
from multi_robot_task_tree.geometry import Point, as_point
from multi_robot_task_tree.objects import OBJECTS
from multi_robot_task_tree.sim.arm import IkSolver
from multi_robot_task_tree.sim.geometry import top_down_quat
from multi_robot_task_tree.sim.grasp import (
    GRASP_FLOOR_Z,
    TRAVEL_Z,
    natural_yaw,
    resting_grasp_tool_z,
    yaw_candidates,
)
from multi_robot_task_tree.sim.robots import ROBOTS, base_yaw, model_for
from multi_robot_task_tree.sim.table import ON_TABLE_INSET
from multi_robot_task_tree.table import TABLE, Table

DEFAULT_BASES: dict[str, Point] = {"pr2": (-0.75, 0.0, 0.0), "baxter": (0.75, 0.0, 0.0)}


def check_tool_positions(ik: IkSolver, base: Sequence[float], points: Iterable[Point]) -> Check:
    """Every point reachable top-down with one common finger yaw (tried: natural, +-45, 90 deg)."""
    points = list(points)
    nat = natural_yaw(base, points[0])
    worst = ""
    for yaw in yaw_candidates(nat):
        orientation = top_down_quat(yaw)
        seed = None
        for point in points:
            solution = ik.solve(point, orientation, seed=seed)
            if not solution.ok:
                worst = (
                    f"no top-down tool pose at ({point[0]:.3f}, {point[1]:.3f}, {point[2]:.3f}) "
                    f"(best IK solution {100 * solution.position_error:.1f} cm off)"
                )
                break
            seed = solution.q
        else:
            return Check(True)
    return Check(False, worst)


def check_reach(ik: IkSolver, base: Sequence[float], position: Sequence[float],
                object_name: str | None = None, table: Table = TABLE) -> Check:
    """Can the arm grasp (or set down) ``object_name`` at ``position`` (its centre, world frame) on ``table``?

    Without an object name, ``position`` is taken as the tool position itself.
    """
    x, y, z = as_point(position)
    if not table.covers(x, y, inset=ON_TABLE_INSET):
        return Check(
            False,
            f"({x:.3f}, {y:.3f}) is not over the table (|x| <= {table.length_x / 2 - ON_TABLE_INSET:.2f}, "
            f"|y| <= {table.width_y / 2 - ON_TABLE_INSET:.2f})",
        )
    if z < table.top_z - 0.005:
        return Check(False, f"z = {z:.3f} is below the table top ({table.top_z})")
    if object_name is not None and object_name in OBJECTS:
        resting_centre = table.top_z + OBJECTS[object_name].half_height
        grasp_z = resting_grasp_tool_z(object_name) + max(0.0, z - resting_centre)
    else:
        grasp_z = max(z, GRASP_FLOOR_Z)
    return check_tool_positions(ik, base, [(x, y, max(grasp_z, TRAVEL_Z)), (x, y, grasp_z)])


class ReachChecker:
    """Reach checks for robots at given bases over ``table``, each with its own kinematic shadow (close() when
    done)."""

    def __init__(self, bases: Mapping[str, Sequence[float]] | None = None, table: Table = TABLE):
        self.bases = {name: as_point(base) for name, base in (bases or DEFAULT_BASES).items()}
        self.table = table
        self._solvers: dict[str, IkSolver] = {}

    def solver(self, robot: str) -> IkSolver:
        if robot not in self._solvers:
            base = self.bases[robot]
            orientation = p.getQuaternionFromEuler((0.0, 0.0, base_yaw(base)))
            model = model_for(robot)
            if model is None:
                raise KeyError(f"unknown robot {robot!r}")
            self._solvers[robot] = IkSolver(model, base, orientation)
        return self._solvers[robot]

    def check(self, robot: str, position: Sequence[float], object_name: str | None = None) -> Check:
        return check_reach(self.solver(robot), self.bases[robot], position, object_name, self.table)

    def close(self) -> None:
        for solver in self._solvers.values():
            solver.close()
        self._solvers.clear()

    def __enter__(self) -> ReachChecker:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def reachable(robot: str, position: Sequence[float], base: Sequence[float] | None = None,
              object_name: str | None = None) -> bool:
    """True when ``robot`` (at ``base``, default its usual side of the table) can grasp at ``position``."""
    base = as_point(base) if base is not None else DEFAULT_BASES[robot]
    with ReachChecker({robot: base}) as checker:
        return checker.check(robot, position, object_name).ok


# -- scenario validation -------------------------------------------------------------------------------
def _get(item: Any, name: str) -> Any:
    if isinstance(item, Mapping):
        return item.get(name)
    return getattr(item, name, None)


def may_do(can_do: Sequence[str] | None, object_name: str) -> bool:
    """The scenario's ``can_do`` list allows this object (by name or by behaviour label)."""
    return can_do is None or object_name in can_do or any(entry.endswith(f"({object_name})") for entry in can_do)


def _table(scenario: Any) -> Table:
    return _get(scenario, "table") or TABLE


def reach_table(scenario: Any) -> dict[tuple[str, str, str], Check]:
    """(robot, object, "position" | "place") -> verdict, for every robot the scenario lets do the object."""
    robots = list(_get(scenario, "robots") or [])
    bases = {_get(r, "name"): _get(r, "base") for r in robots if model_for(_get(r, "name"))}
    table: dict[tuple[str, str, str], Check] = {}
    with ReachChecker(bases, _table(scenario)) as checker:
        for robot in robots:
            name = _get(robot, "name")
            if model_for(name) is None:
                continue
            for obj_name, spec in (_get(scenario, "objects") or {}).items():
                if not may_do(_get(robot, "can_do"), obj_name):
                    continue
                for field in ("position", "place"):
                    table[(name, obj_name, field)] = checker.check(name, _get(spec, field), obj_name)
    return table


def check_scenario_reach(scenario: Any, require_all: bool = False) -> None:
    """Raise :class:`InputError` at the first position or place no allowed robot can reach.

    ``require_all``: every robot allowed to do an object must reach both its position and its place
    (otherwise one robot suffices). Unknown robot names are an error here too.
    """
    file = _get(scenario, "file")
    robots = list(_get(scenario, "robots") or [])
    for robot in robots:
        name = _get(robot, "name")
        if model_for(name) is None:
            raise InputError(file, f"robots.{name}",
                             f"unknown robot {name!r}; the sim has {', '.join(ROBOTS)} (a second one: e.g. 'pr2_2')")
    with ReachChecker({_get(r, "name"): _get(r, "base") for r in robots}, _table(scenario)) as checker:
        for robot in robots:
            name = _get(robot, "name")
            start = _get(robot, "gripper_start")
            verdict = check_tool_positions(checker.solver(name), checker.bases[name], [as_point(start)])
            if not verdict:
                raise InputError(file, f"robots.{name}.gripper_start", f"out of reach of {name}: {verdict.reason}")
    table = reach_table(scenario)
    for obj_name in (_get(scenario, "objects") or {}):
        for field in ("position", "place"):
            verdicts = {robot: v for (robot, o, f), v in table.items() if o == obj_name and f == field}
            if not verdicts:
                raise InputError(file, f"objects.{obj_name}", "no robot in the scenario may do this object")
            failed = {robot: v for robot, v in verdicts.items() if not v}
            if (require_all and failed) or len(failed) == len(verdicts):
                why = "; ".join(f"{robot}: {v.reason}" for robot, v in failed.items())
                raise InputError(file, f"objects.{obj_name}.{field}", f"out of reach ({why})")
