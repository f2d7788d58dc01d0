"""The pybullet world: table, two robot stand-ins, seven objects, PickAndPlace motions, head camera.

Plain Python (no rospy). The names most callers need are re-exported here::

    from multi_robot_task_tree.sim import World, PickAndPlaceMotion, Phase

They are imported on first use, so the pure modules of this package (``sim.robots``: which robots the
sim has, which way they face) can be read without loading pybullet, as the kinematic mode does.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "CameraFrame": "camera",
    "HeadCamera": "camera",
    "MotionResult": "pick_and_place",
    "MotionSettings": "pick_and_place",
    "Phase": "pick_and_place",
    "PickAndPlaceMotion": "pick_and_place",
    "ReachChecker": "reach",
    "check_scenario_reach": "reach",
    "reach_table": "reach",
    "reachable": "reach",
    "UnknownName": "world",
    "World": "world",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
