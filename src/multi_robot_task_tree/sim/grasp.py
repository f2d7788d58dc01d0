"""Where the tool goes to grasp an object from above, and with which finger direction.

Shared by the motion (which grasps the object where it is now) and the reach check (which asks the same
question of a scenario's positions before anything moves), so both agree on what "reachable" means.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from multi_robot_task_tree.objects import OBJECTS, ObjectShape
from multi_robot_task_tree.sim.geometry import wrap_angle
from multi_robot_task_tree.table import TABLE

FINGERTIP_BELOW_TOOL = 0.02  # m: the tool frame sits this far up from the fingertips (see the URDFs)
FINGERTIP_CLEARANCE = 0.006  # m the fingertips stay above the table
MAX_GRIP_DEPTH = 0.03  # m: the tool goes at most this far below the object's top
TRAVEL_Z = TABLE.top_z + 0.17  # tool height for moves over the table: fingertips clear a standing cup
GRASP_FLOOR_Z = TABLE.top_z + FINGERTIP_BELOW_TOOL + FINGERTIP_CLEARANCE


def grasp_tool_z(top: float, bottom: float) -> float:
    """Tool height to grasp an object spanning ``bottom``..``top``: near its top, fingertips off the table."""
    depth = min(MAX_GRIP_DEPTH, 0.6 * (top - bottom))
    return max(top - depth, GRASP_FLOOR_Z)


def resting_grasp_tool_z(name: str) -> float:
    """:func:`grasp_tool_z` for ``name`` standing upright on the table."""
    height = OBJECTS[name].size[2]
    return grasp_tool_z(TABLE.top_z + height, TABLE.top_z)


def finger_yaw(shape: ObjectShape, object_yaw: float, natural_yaw: float) -> float:
    """Yaw of the finger axis for a top-down grasp of ``shape`` lying at ``object_yaw``.

    The fingers close across the object's narrow side; of the equivalent directions (every 180 deg, 90
    for a square, any for a round body) the one closest to ``natural_yaw`` (what suits the arm) wins.
    """
    symmetry = shape.grasp_symmetry
    if symmetry == 0.0:
        return wrap_angle(natural_yaw)
    base = object_yaw + shape.grasp_yaw
    k = round((natural_yaw - base) / symmetry)
    return wrap_angle(base + k * symmetry)


def natural_yaw(base: Sequence[float], position: Sequence[float]) -> float:
    """Finger-axis yaw that suits the arm: across the line from the robot's base to ``position``.

    For either stand-in in its rest pose this is where the tool's y axis points, so the wrist roll
    stays near the middle of its range.
    """
    return math.atan2(position[1] - base[1], position[0] - base[0]) + math.pi / 2


FINGER_MARGIN = 0.012  # m between each open finger and the object on the way down
FINGER_THICKNESS = 0.012  # m along the closing axis (the thicker of the two stand-ins' fingers)
FINGER_WIDTH = 0.025  # m across it
ENOUGH_CLEARANCE = 0.012  # m between a finger and a neighbour: no need to turn the wrist further


def finger_opening(shape: ObjectShape, full_open: float) -> float:
    """How far each finger opens to go down around ``shape``: just clear of it, so neighbours are spared."""
    return min(full_open, shape.grasp_width / 2 + FINGER_MARGIN)


def _box_distance(point: tuple[float, float], low: Sequence[float], high: Sequence[float]) -> float:
    dx = max(low[0] - point[0], 0.0, point[0] - high[0])
    dy = max(low[1] - point[1], 0.0, point[1] - high[1])
    return math.hypot(dx, dy)


def finger_clearance(centre: Sequence[float], yaw: float, opening: float,
                     obstacles: Sequence[tuple[Sequence[float], Sequence[float]]]) -> float:
    """Smallest horizontal gap between the two open fingers at ``centre`` and any obstacle bounding box."""
    ux, uy = math.cos(yaw), math.sin(yaw)
    nx, ny = -uy, ux
    gap = math.inf
    for side in (1.0, -1.0):
        for along in (opening, opening + FINGER_THICKNESS):
            for across in (-FINGER_WIDTH / 2, 0.0, FINGER_WIDTH / 2):
                point = (centre[0] + side * along * ux + across * nx, centre[1] + side * along * uy + across * ny)
                for low, high in obstacles:
                    gap = min(gap, _box_distance(point, low, high))
    return gap


def choose_finger_yaw(shape: ObjectShape, object_yaw: float, natural: float, centre: Sequence[float],
                      opening: float, obstacles: Sequence[tuple[Sequence[float], Sequence[float]]]) -> float:
    """The finger yaw for a grasp: as :func:`finger_yaw`, but turned (where the shape allows it) so that
    the open fingers go down clear of the neighbouring objects' bounding boxes."""
    best = finger_yaw(shape, object_yaw, natural)
    symmetry = shape.grasp_symmetry
    if symmetry == math.pi or not obstacles:
        return best
    offsets = [0.0, math.pi / 2] if symmetry else [0.0, math.pi / 4, -math.pi / 4, math.pi / 2]
    candidates = []
    for offset in offsets:
        yaw = wrap_angle(best + offset)
        if abs(wrap_angle(yaw - natural)) > math.pi / 2 + 1e-9:  # the same finger axis, less wrist turn
            yaw = wrap_angle(yaw + math.pi)
        candidates.append(yaw)
    scored = [(finger_clearance(centre, yaw, opening, obstacles), yaw) for yaw in candidates]
    for clearance, yaw in scored:  # in order of preference
        if clearance >= ENOUGH_CLEARANCE:
            return yaw
    return max(scored)[1]


def yaw_candidates(natural_yaw: float) -> list[float]:
    """Finger yaws to try when the object's orientation is not known yet (reach checks)."""
    return [wrap_angle(natural_yaw + offset) for offset in (0.0, math.pi / 4, -math.pi / 4, math.pi / 2)]
