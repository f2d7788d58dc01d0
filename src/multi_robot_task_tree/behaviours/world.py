"""What a robot may ask the world: where an object is, who holds it, whether it is at its place.

Messages between robots can be lost, or die with a robot; the world cannot. So before a robot starts a
step, before it takes over a step of a teammate presumed gone, and before it believes a teammate's
'done', it asks the world whether the step's precondition holds (and whether its effect is already
there). Every mode has one world with the same meaning:

- pybullet: the sim itself (:class:`multi_robot_task_tree.sim.world.World`, ground truth), over ROS in
  the robot node, or what the vision service sees where a robot uses vision;
- kinematic: one shared world for all robot processes of a run
  (:mod:`multi_robot_task_tree.behaviours.kinematic_world`), in which their behaviours move objects.

Pure Python: the protocol and the seen world. What "at its place" means is the package's
(:mod:`multi_robot_task_tree.tolerances`), and a check's answer is a :class:`~multi_robot_task_tree.checks.Check`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Protocol

from ..geometry import Point
from ..tolerances import LIFTED_M, within_place_tolerance

SOMEONE = "a robot"  # what a world that only sees objects says holds a lifted one


class World(Protocol):
    """The objects as the world has them now."""

    def object_position(self, name: str) -> Point | None:
        """Where the object's centre is (world frame); None when the world does not know it."""

    def held_by(self, name: str) -> str | None:
        """The robot whose gripper holds the object, None when it is in no gripper."""

    def picking(self, name: str) -> str | None:
        """The robot whose arm is at work on the object: a pick-and-place of it under way, from the
        approach to the end of the retreat; None when none. Wider than :meth:`held_by`: a robot that took
        a step over does not reach for an object another arm is already reaching for, and a step is done
        in the world only once the arm that did it has finished (as it is in the robots' records)."""

    def at_place(self, name: str) -> bool:
        """The object rests at its place (horizontally within
        :data:`~multi_robot_task_tree.tolerances.PLACE_TOLERANCE_M`, in no gripper)."""


class SeenWorld:
    """The world as a robot that finds objects by looking knows it (the vision service).

    ``position_of``: where the object was last seen (None: never). Seeing cannot tell whose gripper
    holds an object, only that it is off the table: an object seen more than
    :data:`~multi_robot_task_tree.tolerances.LIFTED_M` above its
    place's height is held by :data:`SOMEONE`.
    """

    def __init__(self, position_of: Callable[[str], Point | None], places: Mapping[str, Point],
                 lifted_m: float = LIFTED_M):
        self.position_of = position_of
        self.places = dict(places)
        self.lifted_m = lifted_m

    def object_position(self, name: str) -> Point | None:
        return self.position_of(name)

    def held_by(self, name: str) -> str | None:
        position, place = self.position_of(name), self.places.get(name)
        if position is None or place is None:
            return None
        return SOMEONE if position[2] > place[2] + self.lifted_m else None

    def picking(self, name: str) -> str | None:
        """Seeing cannot tell an arm reaching for an object: only one holding it up (:meth:`held_by`)."""
        return self.held_by(name)

    def at_place(self, name: str) -> bool:
        position, place = self.position_of(name), self.places.get(name)
        if position is None or place is None or self.held_by(name) is not None:
            return False
        return within_place_tolerance(position, place)
