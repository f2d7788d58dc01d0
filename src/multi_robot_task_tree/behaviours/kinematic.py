"""Kinematic PickAndPlace: the gripper moves in straight lines at a set speed.

Used by ``run_experiment`` without a simulator: fast, deterministic and good enough to test allocation,
ordering and the peer protocol. The clock is injected so a run can go faster than real time.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from ..tree.nodes import Behaviour
from .base import BehaviourResult, Point


def _distance(a: Point, b: Point) -> float:
    return math.dist(a, b)


def _lerp(a: Point, b: Point, t: float) -> Point:
    return (a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t)


class KinematicPickAndPlace:
    """Move to the object, then to the place pose, at ``speed`` m/s of simulated time."""

    def __init__(self, gripper_start: Point, object_positions: dict[str, Point], clock: Callable[[], float],
                 speed: float = 0.1, grasp_s: float = 0.5):
        if speed <= 0:
            raise ValueError(f"speed must be > 0 m/s, got {speed}")
        self.clock = clock
        self.speed = speed
        self.grasp_s = grasp_s  # time spent closing / opening the gripper at each end
        self.objects = dict(object_positions)
        self._position: Point = tuple(gripper_start)  # type: ignore[assignment]
        self._plan: list[tuple[float, Point, Point, float]] | None = None  # (t0, from, to, duration)
        self._leaf: Behaviour | None = None
        self._place: Point | None = None

    def start(self, leaf: Behaviour, place: Point) -> None:
        if self._plan is not None:
            raise RuntimeError("a behaviour is already running")
        obj = self.objects[leaf.obj]
        t = self.clock()
        here = self.gripper_position()
        to_obj = _distance(here, obj) / self.speed + self.grasp_s
        to_place = _distance(obj, place) / self.speed + self.grasp_s
        self._plan = [(t, here, obj, to_obj), (t + to_obj, obj, place, to_place)]
        self._leaf, self._place = leaf, place

    def poll(self) -> BehaviourResult | None:
        if self._plan is None:
            return None
        t0, _, _, duration = self._plan[-1]
        if self.clock() < t0 + duration:
            return None
        assert self._leaf is not None and self._place is not None
        self._position = self._place
        self.objects[self._leaf.obj] = self._place
        self._plan = self._leaf = self._place = None
        return BehaviourResult(True)

    def ends_at(self) -> float | None:
        """When the running behaviour ends (its clock's time), so the loop can sleep until then."""
        if self._plan is None:
            return None
        t0, _, _, duration = self._plan[-1]
        return t0 + duration

    def gripper_position(self) -> Point:
        if self._plan is None:
            return self._position
        now = self.clock()
        for t0, start, end, duration in self._plan:
            if now < t0 + duration:
                return _lerp(start, end, max(0.0, min(1.0, (now - t0) / duration)))
        return self._plan[-1][2]

    def object_position(self, name: str) -> Point:
        return self.objects[name]
