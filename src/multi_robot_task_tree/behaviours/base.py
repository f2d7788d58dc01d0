"""What a behaviour implementation provides to the controller.

The controller never blocks on physical work: it starts a behaviour and polls it each cycle, so the
update loop keeps answering teammates while the arm moves. Kinematic stand-ins, the pybullet action
client and real robots all fit behind this one small protocol.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from ..geometry import Point, horizontal_distance  # Point: the protocol's type, importable from here too
from ..tree.nodes import Behaviour


@dataclass
class BehaviourResult:
    success: bool
    reason: str = ""
    # False when the behaviour did not fail by itself: something outside stopped it (a cancel or a
    # preemption the robot did not ask for). Such an end is not counted against the leaf's attempts.
    counts_as_attempt: bool = True


class BehaviourExecutor(Protocol):
    def start(self, leaf: Behaviour, place: Point) -> str | None:
        """Begin ``leaf`` (e.g. pick its object, place it at ``place``); returns at once.

        None once it began. A reason where the world refused it on the spot, atomically, so that nothing
        moved (the shared kinematic world does, when another arm began on the object first): no attempt
        was made, and :meth:`poll` has nothing to report. An executor that learns of refusals later
        reports them as a failed result instead.
        """

    def poll(self) -> BehaviourResult | None:
        """The result once the behaviour has ended, None while it runs."""

    def gripper_position(self) -> Point:
        """Where the robot's working gripper is now (world frame)."""


Cost = Callable[[Point, Point], float]


def carry_work(obj: Point, place: Point, handling_m: float = 0.1) -> float:
    """A robot-independent estimate of a PickAndPlace's work, in metres: the carry plus handling.

    ``handling_m`` stands for grasping and releasing (the kinematic stand-in spends 2 x 0.5 s at
    0.1 m/s). Used to weigh OR alternatives by their whole branch, in the units of 1 / potential.
    """
    return math.dist(obj, place) + handling_m


def inverse_horizontal_distance(gripper: Point, obj: Point) -> float:
    """The default potential: closer objects are cheaper (1 / horizontal distance in metres)."""
    return 1.0 / max(horizontal_distance(gripper, obj), 1e-3)
