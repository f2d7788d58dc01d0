"""The robot self-filter: which 3-D points lie on a robot's own body.

The head camera sees the robots' arms over the table; their pixels must not become object regions. As
the PR2's ``robot_self_filter`` does for its point clouds, each point of the depth image is tested
against the robots' shapes, taken from their URDFs (the visual primitives: box, cylinder, sphere) and
placed by their links' poses at the frame's instant (TF in the ROS node), each shape grown by a padding
that covers the depth quantisation and the last millimetres of a pose.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from multi_robot_task_tree.errors import InputError
from multi_robot_task_tree.geometry import Pose, Quat, compose, to_frame

DEFAULT_PADDING_M = 0.01


def rpy_quat(roll: float, pitch: float, yaw: float) -> Quat:
    """URDF's fixed-axis roll, pitch, yaw (R = Rz(yaw) Ry(pitch) Rx(roll)) as a quaternion (x, y, z, w)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)


@dataclass(frozen=True)
class Shape:
    """One visual primitive of a link: ``box`` (size x, y, z), ``cylinder`` (radius, length along z) or
    ``sphere`` (radius), at ``origin`` in the link's frame."""

    kind: str
    size: tuple[float, ...]
    origin: Pose

    def contains(self, local: np.ndarray, padding: float) -> np.ndarray:
        """Which (N, 3) points, given in the shape's own frame, lie inside it grown by ``padding``."""
        if self.kind == "box":
            half = np.asarray(self.size) / 2 + padding
            return np.all(np.abs(local) <= half, axis=1)
        if self.kind == "cylinder":
            radius, length = self.size
            return ((local[:, 0] ** 2 + local[:, 1] ** 2 <= (radius + padding) ** 2)
                    & (np.abs(local[:, 2]) <= length / 2 + padding))
        return np.sum(local * local, axis=1) <= (self.size[0] + padding) ** 2


def _floats(text: str | None, count: int, where: str, file: str | None) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in (text or "").split())
    except ValueError:
        values = ()
    if len(values) != count:
        raise InputError(file, where, f"expected {count} numbers, got {text!r}")
    return values


def visual_shapes(urdf: str, file: str | None = None) -> dict[str, list[Shape]]:
    """Link name -> its visual primitives, from a URDF's text. Meshes are left out (nothing to test them with)."""
    try:
        robot = ET.fromstring(urdf)
    except ET.ParseError as err:
        raise InputError(file, "", f"not a URDF (XML error: {err})") from None
    if robot.tag != "robot":
        raise InputError(file, "", f"not a URDF: the root element is <{robot.tag}>, not <robot>")
    shapes: dict[str, list[Shape]] = {}
    for link in robot.findall("link"):
        name = link.get("name", "")
        for k, visual in enumerate(link.findall("visual")):
            where = f"link {name} visual {k}"
            origin = visual.find("origin")
            xyz = _floats(origin.get("xyz", "0 0 0") if origin is not None else "0 0 0", 3, where + " xyz", file)
            rpy = _floats(origin.get("rpy", "0 0 0") if origin is not None else "0 0 0", 3, where + " rpy", file)
            pose: Pose = ((xyz[0], xyz[1], xyz[2]), rpy_quat(*rpy))
            geometry = visual.find("geometry")
            if geometry is None or len(geometry) == 0:
                raise InputError(file, where, "a visual without <geometry>")
            shape = geometry[0]
            if shape.tag == "box":
                size = _floats(shape.get("size"), 3, where + " box size", file)
            elif shape.tag == "cylinder":
                size = (_floats(shape.get("radius"), 1, where + " radius", file)[0],
                        _floats(shape.get("length"), 1, where + " length", file)[0])
            elif shape.tag == "sphere":
                size = _floats(shape.get("radius"), 1, where + " radius", file)
            else:
                continue
            shapes.setdefault(name, []).append(Shape(shape.tag, size, pose))
    return shapes


class SelfFilter:
    """Tests points against the shapes of one or more robots, given each link's world pose."""

    def __init__(self, shapes: Mapping[str, list[Shape]], padding: float = DEFAULT_PADDING_M):
        self.shapes = dict(shapes)  # frame name (e.g. "pr2/r_forearm_link") -> shapes
        self.padding = padding

    @property
    def frames(self) -> list[str]:
        return list(self.shapes)

    def __call__(self, points: np.ndarray, link_poses: Mapping[str, Pose]) -> np.ndarray:
        """(N,) bool: the world points that lie on a body; links without a pose are left out."""
        points = np.asarray(points, np.float64)
        hit = np.zeros(len(points), dtype=bool)
        for frame, shapes in self.shapes.items():
            pose = link_poses.get(frame)
            if pose is None:
                continue
            for shape in shapes:
                left = ~hit
                if not left.any():
                    return hit
                local = to_frame(points[left], compose(pose, shape.origin))
                inside = shape.contains(local, self.padding)
                hit[np.flatnonzero(left)[inside]] = True
        return hit
