"""The table between the robots: its size and its height, as one value every part reads.

The scenario frame is the table's: its top's centre is the origin's (x, y), the top at z = 0.62 m;
the table is 0.9 m along x (between the robots, whose bases stand on the -x and +x sides) and 1.2 m
along y. A :class:`~multi_robot_task_tree.scenario.Scenario` carries its :class:`Table` (today always
:data:`TABLE`); the scenario's checks, the pybullet world (``sim/``), the vision pipeline's view of the
top (``vision/table.py``) and, through the sim's reach, the kinematic world all take the size from it,
so a table of another size changes every one of them together.

The height is one for every table (a class constant, not a field): the sim's grasp and travel heights
(``sim/grasp.py``) are worked out from it once.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar


@dataclass(frozen=True)
class Table:
    """A table top centred on the origin, level, at :attr:`top_z`."""

    length_x: float = 0.9  # m, between the robots
    width_y: float = 1.2  # m
    top_z: ClassVar[float] = 0.62  # m, the top's height above the floor

    @property
    def size(self) -> tuple[float, float]:
        """Full extents ``(x, y)`` in metres."""
        return (self.length_x, self.width_y)

    def covers(self, x: float, y: float, inset: float = 0.0) -> bool:
        """(x, y) lies over the top, at least ``inset`` inside its edge (a negative inset: at most that far
        beyond it)."""
        return abs(x) <= self.length_x / 2 - inset and abs(y) <= self.width_y / 2 - inset


TABLE = Table()  # today's table, the one every scenario has
