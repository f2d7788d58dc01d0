"""The behaviour registry: every kind of leaf a task file may name, as one registered class.

A behaviour class says everything the system needs to run a leaf ``Name(Object)``:

- ``name``: the word task files use (``PickAndPlace``);
- :meth:`~BehaviourType.precondition` and :meth:`~BehaviourType.effect`, checked against the
  :class:`~multi_robot_task_tree.behaviours.world.World` before a step starts, before a step of a
  robot presumed gone is taken over, and before a teammate's 'done' is believed;
- :meth:`~BehaviourType.kinematic_start`: how kinematic mode runs it (a motion in the shared
  kinematic world);
- ``action_name`` / ``action_type`` and :meth:`~BehaviourType.fill_goal`: the ROS action each robot
  serves for it (``/<robot>/<action_name>``), if any (:meth:`~BehaviourType.action_message` gives its
  Goal, Result and Feedback types);
- ``sim_motion`` and :meth:`~BehaviourType.start_sim_motion`: the pybullet motion that serves that action.

The ROS and pybullet parts are named as import paths (``"package.module:Name"``) and loaded by the
layers that use them (:func:`resolve`), so this module stays pure and below both.

The task-file loader (``tree/loader.py``) keeps the behaviour *names* (``BEHAVIOURS``): the tree
package sits below this one and must not import it. This module refuses to load if the two disagree,
so a behaviour cannot be registered here and forgotten there, or the other way round.
"""

from __future__ import annotations

import importlib
from typing import Any, ClassVar

from ..checks import HOLDS, Check
from ..geometry import Point
from ..tree.loader import BEHAVIOURS
from ..tree.nodes import Behaviour
from .kinematic_world import KinematicWorld
from .motion import MotionPlan
from .world import World

REGISTRY: dict[str, BehaviourType] = {}


class BehaviourType:
    """A kind of behaviour leaf. Subclass, set the class attributes, and decorate with :func:`register`."""

    name: ClassVar[str] = ""
    action_name: ClassVar[str] = ""  # the ROS action each robot serves: /<robot>/<action_name>; "" = none
    action_type: ClassVar[str] = ""  # its Python type, "package.module:NameAction"
    sim_motion: ClassVar[str] = ""  # the pybullet motion that serves the action, "package.module:Name"

    def precondition(self, obj: str, world: World) -> Check:
        """May the leaf start on ``obj`` now, as far as the world can tell?"""
        return HOLDS

    def effect(self, obj: str, world: World) -> Check:
        """Is the leaf's effect on ``obj`` there (so the leaf is done, whoever did it)?"""
        return Check(False, f"{self.name} has no effect the world can check")

    def under_way(self, obj: str, world: World) -> Check:
        """Is someone at work on ``obj`` for this behaviour now, as far as the world can tell?"""
        return Check(False, f"{self.name} has no work the world can see")

    def kinematic_start(self, world: KinematicWorld, robot: str, obj: str, target: Point) -> MotionPlan | str:
        """Start the leaf in the kinematic world: its motion plan, or the reason it cannot start."""
        return f"{self.name} has no kinematic model"

    def action_message(self, part: str) -> Any:
        """The action's ``"Action"``, ``"Goal"``, ``"Result"`` or ``"Feedback"`` type (actionlib's naming)."""
        if not self.action_type.endswith("Action"):
            raise NotImplementedError(f"{self.name} has no ROS action")
        return resolve(self.action_type[: -len("Action")] + part)

    def fill_goal(self, goal: Any, obj: str, target: Point) -> None:
        """Fill the fields of a goal message (``action_message("Goal")()``) for the leaf on ``obj``."""
        raise NotImplementedError(f"{self.name} has no ROS action")

    def start_sim_motion(self, world: Any, robot: str, goal: Any) -> Any:
        """Start the pybullet motion for ``goal`` (an ``action_message("Goal")``) in the sim world."""
        raise NotImplementedError(f"{self.name} has no sim motion")


def register(cls: type[BehaviourType]) -> type[BehaviourType]:
    """Class decorator: make ``cls`` the behaviour of its ``name``."""
    if not cls.name:
        raise ValueError(f"{cls.__name__} has no name")
    if cls.name in REGISTRY:
        raise ValueError(f"behaviour {cls.name!r} is registered twice")
    REGISTRY[cls.name] = cls()
    return cls


def names() -> frozenset[str]:
    return frozenset(REGISTRY)


def behaviour_for(leaf: Behaviour | str) -> BehaviourType:
    """The registered behaviour of a leaf (or of a behaviour name)."""
    name = leaf if isinstance(leaf, str) else leaf.behaviour
    try:
        return REGISTRY[name]
    except KeyError:
        raise KeyError(f"no registered behaviour {name!r}; registered: {', '.join(sorted(REGISTRY))}") from None


def resolve(path: str) -> Any:
    """Import ``"package.module:Name"`` (the ROS action types and sim motions named above)."""
    module, _, attr = path.partition(":")
    if not module or not attr:
        raise ValueError(f"not an import path 'package.module:Name': {path!r}")
    return getattr(importlib.import_module(module), attr)


@register
class PickAndPlace(BehaviourType):
    """Pick an object up and put it at its place (the scenario's ``place`` for that object)."""

    name = "PickAndPlace"
    action_name = "pick_and_place"
    action_type = "multi_robot_task_tree.msg:PickAndPlaceAction"
    sim_motion = "multi_robot_task_tree.sim.pick_and_place:PickAndPlaceMotion"

    def precondition(self, obj: str, world: World) -> Check:
        """The object is not at its place and is in no gripper (the paper's precondition), nor in the
        middle of another arm's pick-and-place (a step taken over from a robot wrongly presumed gone)."""
        holder = world.held_by(obj)
        if holder is not None:
            return Check(False, f"{obj} is held by {holder}")
        picker = world.picking(obj)
        if picker is not None:
            return Check(False, f"{obj} is being picked by {picker}")
        if world.object_position(obj) is None:
            return Check(False, f"{obj} is nowhere the world knows")
        if world.at_place(obj):
            return Check(False, f"{obj} is already at its place")
        return HOLDS

    def effect(self, obj: str, world: World) -> Check:
        """The object rests at its place, in no gripper, and no arm is at work on it any more."""
        holder = world.held_by(obj)
        if holder is not None:
            return Check(False, f"{obj} is held by {holder}")
        if not world.at_place(obj):
            return Check(False, f"{obj} is not at its place")
        picker = world.picking(obj)
        if picker is not None:
            return Check(False, f"{obj} is at its place and {picker}'s arm is still at work on it")
        return HOLDS

    def under_way(self, obj: str, world: World) -> Check:
        """An arm is at work on the object (from its approach to the end of its retreat)."""
        picker = world.picking(obj)
        return Check(True, f"{obj} is being picked by {picker}") if picker is not None else \
            Check(False, f"no arm is at work on {obj}")

    def kinematic_start(self, world: KinematicWorld, robot: str, obj: str, target: Point) -> MotionPlan | str:
        return world.start_motion(robot, obj, target)

    def fill_goal(self, goal: Any, obj: str, target: Point) -> None:
        goal.object_name = obj
        goal.place_pose.position.x, goal.place_pose.position.y, goal.place_pose.position.z = target
        goal.place_pose.orientation.w = 1.0

    def start_sim_motion(self, world: Any, robot: str, goal: Any) -> Any:
        position = goal.place_pose.position
        return resolve(self.sim_motion)(world, robot, goal.object_name, (position.x, position.y, position.z))


class LeafChecks:
    """Each leaf's registered precondition and effect against one world: what the controller asks
    before it starts a step, takes over a gone teammate's, or believes a teammate's 'done'
    (``Controller(world=LeafChecks(world))``; its ``WorldCheck``)."""

    def __init__(self, world: World):
        self.world = world

    def may_start(self, leaf: Behaviour) -> Check:
        return behaviour_for(leaf).precondition(leaf.obj, self.world)

    def is_done(self, leaf: Behaviour) -> Check:
        return behaviour_for(leaf).effect(leaf.obj, self.world)

    def under_way(self, leaf: Behaviour) -> Check:
        return behaviour_for(leaf).under_way(leaf.obj, self.world)


if names() != frozenset(BEHAVIOURS):
    raise ImportError(f"the behaviour registry ({', '.join(sorted(names()))}) and the task-file loader's "
                      f"names (tree/loader.py BEHAVIOURS: {', '.join(sorted(BEHAVIOURS))}) disagree")
