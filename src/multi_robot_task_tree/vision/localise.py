"""From a region's world points to a position: where the object's centre is, and which way it turns.

The region's pixels come back to the world through the depth image and the camera model
(:func:`multi_robot_task_tree.camera.pixels_to_world`). The mean of a region's points (its "3D centroid")
lies on the visible surface, biased towards the camera and upwards; the robots need the object's centre.
So the position is taken from the *top face*: objects stand upright, their top face is seen whole from
the head, and its centroid lies above the body's centre. The centre is then half the object's height
below the top face (the height from the object's class; for an unknown region, half-way down to the
table top).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from multi_robot_task_tree.geometry import Point

TOP_FACE_TOLERANCE = 0.005  # m below the highest points that still count as the top face
TOP_PERCENTILE = 98.0  # robust "highest point": ignores a stray pixel or two


@dataclass
class Location:
    """Where a region is, in the world frame."""

    centroid: Point  # mean of all the region's points (on the visible surface)
    top_centre: tuple[float, float]  # (x, y) centroid of the top face
    top_z: float  # height of the top face
    yaw: float  # direction of the top face's longer side (radians, modulo pi)
    cross_yaw: float  # direction of the arms of a cross-shaped top face (radians, modulo pi/2)
    top_size: tuple[float, float]  # the top face's minimum-area rectangle, longer and shorter side (m)
    points: int

    def centre(self, half_height: float | None, table_top: float) -> Point:
        """The object's centre: ``half_height`` below the top face (unknown: midway to the table top at
        height ``table_top``)."""
        z = self.top_z - half_height if half_height is not None else (self.top_z + table_top) / 2.0
        return (self.top_centre[0], self.top_centre[1], float(z))


def locate(points: np.ndarray) -> Location:
    """Centroid, top face and its orientation from a region's world points."""
    if len(points) == 0:
        raise ValueError("a region without points cannot be located")
    top_z = float(np.percentile(points[:, 2], TOP_PERCENTILE))
    top = points[points[:, 2] >= top_z - TOP_FACE_TOLERANCE]
    (cx, cy), (w, h), angle = cv2.minAreaRect((top[:, :2] * 1000.0).astype(np.float32))
    yaw = np.radians(angle) if w >= h else np.radians(angle + 90.0)
    yaw = float((yaw + np.pi / 2) % np.pi - np.pi / 2)
    centroid = points.mean(axis=0)
    # a plus shape's minimum-area rectangle is its 45-degree diagonal square: take the 4-fold orientation
    # from the fourth moment instead, sum r^4 exp(4i phi), whose phase points along the arms
    dx, dy = top[:, 0] - top[:, 0].mean(), top[:, 1] - top[:, 1].mean()
    moment = np.sum((dx * dx + dy * dy) ** 2 * np.exp(4j * np.arctan2(dy, dx)))
    cross_yaw = float(np.angle(moment) / 4.0)
    return Location(
        centroid=(float(centroid[0]), float(centroid[1]), float(centroid[2])),
        top_centre=(float(top[:, 0].mean()), float(top[:, 1].mean())),
        top_z=float(top[:, 2].mean()),
        yaw=yaw,
        cross_yaw=cross_yaw,
        top_size=(max(w, h) / 1000.0, min(w, h) / 1000.0),
        points=len(points),
    )
