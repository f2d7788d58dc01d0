"""How close counts: the distances that decide what the world's facts mean.

Each is a rule several parts must apply alike. "At its place" is one: the scenario refuses an object
that starts at its place, the sim's pick-and-place calls a placement a success, and every world
(pybullet, the kinematic shared world, the sim over ROS, what the camera sees) answers ``at_place``,
all by :func:`within_place_tolerance`; were one of them to use another distance, a robot could see a
step done that its teammate sees undone.
"""

from __future__ import annotations

from collections.abc import Sequence

from multi_robot_task_tree.geometry import horizontal_distance

# An object whose centre is this close to its place, horizontally, is at its place.
PLACE_TOLERANCE_M = 0.02

# Two objects cannot be put down, or start, in the same spot: places (and, where bodies are simulated,
# starting positions) this close would be inside each other.
MIN_PLACE_SEPARATION_M = 0.06

# An object seen this far above its place's height is off the table: in a gripper (a carried object's
# bottom is 11 cm above the table; the tallest object's centre at rest is 5 cm above it).
LIFTED_M = 0.06


def within_place_tolerance(position: Sequence[float], place: Sequence[float],
                           tolerance: float = PLACE_TOLERANCE_M) -> bool:
    """The one definition of "at its place": horizontal distance within ``tolerance``."""
    return horizontal_distance(position, place) <= tolerance
