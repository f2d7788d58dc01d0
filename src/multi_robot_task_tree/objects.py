"""The seven objects of the paper's toy sets: their shapes (primitives), sizes, colours and masses.

Plain data, no simulator: the sim builds its bodies from it (``sim/objects.py``), the vision pipeline
takes objects' heights and symmetries from it, and a vision model records which of them it knows.
Each object differs from every other in shape and in colour, so that the vision node's HOG and colour
features can tell them apart from the head camera: the two bread slices are both square-ish flat boxes,
but Left_Bread is a pale square and Right_Bread a larger, darker, oblong one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from multi_robot_task_tree.geometry import Point

Rgba = tuple[float, float, float, float]


@dataclass(frozen=True)
class Part:
    """One primitive of an object. ``size``: box full extents (x, y, z); cylinder (radius, height)."""

    geom: Literal["box", "cylinder"]
    size: tuple[float, ...]
    offset: Point = (0.0, 0.0, 0.0)  # from the body origin, in the body frame

    def extents(self) -> Point:
        """Axis-aligned full extents in the body frame."""
        if self.geom == "box":
            x, y, z = self.size
            return (x, y, z)
        radius, height = self.size
        return (2 * radius, 2 * radius, height)


@dataclass(frozen=True)
class ObjectShape:
    """An object's geometry, colour and mass. The body origin is the first part's centre (mid-height)."""

    name: str
    parts: tuple[Part, ...]
    colour: Rgba
    mass: float

    def _bounds(self, axis: int) -> tuple[float, float]:
        lows = [part.offset[axis] - part.extents()[axis] / 2 for part in self.parts]
        highs = [part.offset[axis] + part.extents()[axis] / 2 for part in self.parts]
        return min(lows), max(highs)

    @property
    def size(self) -> Point:
        """Full extents of the bounding box (x, y, z) in the body frame."""
        spans = [self._bounds(axis) for axis in range(3)]
        return (spans[0][1] - spans[0][0], spans[1][1] - spans[1][0], spans[2][1] - spans[2][0])

    @property
    def half_height(self) -> float:
        return self.size[2] / 2

    @property
    def grasp_yaw(self) -> float:
        """Yaw (body frame) of the axis the fingers close along: across the narrower horizontal side."""
        x, y, _ = self.size
        return 0.0 if x <= y + 1e-9 else math.pi / 2

    @property
    def grasp_symmetry(self) -> float:
        """Angle after which the grasp repeats: any yaw (0) for round bodies, 90 deg for square, else 180."""
        if all(part.geom == "cylinder" for part in self.parts):
            return 0.0
        x, y, _ = self.size
        return math.pi / 2 if abs(x - y) < 1e-6 else math.pi

    @property
    def grasp_width(self) -> float:
        x, y, _ = self.size
        return min(x, y)


def _rgb(r: int, g: int, b: int) -> Rgba:
    return (r / 255, g / 255, b / 255, 1.0)


OBJECTS: dict[str, ObjectShape] = {
    shape.name: shape
    for shape in (
        # toy-sized, as the paper's toy sets: footprints of 5 to 8.5 cm, so that neighbours 9 cm apart
        # leave room for the fingers
        # pale square slice
        ObjectShape("Left_Bread", (Part("box", (0.075, 0.075, 0.02)),), _rgb(232, 196, 128), 0.06),
        # larger, thicker, oblong, toasted darker
        ObjectShape("Right_Bread", (Part("box", (0.085, 0.062, 0.026)),), _rgb(150, 92, 40), 0.08),
        # round patty
        ObjectShape("Meat", (Part("cylinder", (0.033, 0.018)),), _rgb(140, 28, 24), 0.07),
        # a leaf as a flat cross
        ObjectShape(
            "Lettuce",
            (Part("box", (0.075, 0.026, 0.012)), Part("box", (0.026, 0.075, 0.012))),
            _rgb(70, 185, 50),
            0.05,
        ),
        # upright mug with a handle on +x (the fingers close across y)
        ObjectShape(
            "Cup",
            (Part("cylinder", (0.027, 0.075)), Part("box", (0.018, 0.01, 0.04), (0.034, 0.0, 0.0))),
            _rgb(240, 240, 245),
            0.10,
        ),
        # tea box, tall-ish and oblong
        ObjectShape("Tea", (Part("box", (0.06, 0.04, 0.055)),), _rgb(245, 165, 20), 0.08),
        # short blue canister
        ObjectShape("Sugar", (Part("cylinder", (0.024, 0.045)),), _rgb(40, 90, 220), 0.08),
    )
}

OBJECT_NAMES: tuple[str, ...] = tuple(OBJECTS)
