"""Plain tuples and arrays to ROS messages and back: the few conversions every adapter needs."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import rospy
from geometry_msgs.msg import Point, Pose, TransformStamped
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker

from ..msg import NodeState, TreeState
from ..tree.nodes import TaskTree, state_fields

# encoding -> (numpy dtype, channels): what the camera topics carry
IMAGE_ENCODINGS = {"rgb8": (np.dtype(np.uint8), 3), "32FC1": (np.dtype("<f4"), 1)}


def to_pose(position: Sequence[float], orientation: Sequence[float]) -> Pose:
    """``(x, y, z)`` and a quaternion ``(x, y, z, w)`` -> ``geometry_msgs/Pose`` (numpy floats accepted)."""
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in position)
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = (float(v) for v in orientation)
    return pose


def tree_state_msg(tree: TaskTree, *, robot: str, cycle: int, busy: bool, running: str, threshold: float,
                   stamp: rospy.Time) -> TreeState:
    """One robot's tree as a ``TreeState``: each node's id, label, kind and its ``NodeState`` field for
    field (the way back, for rospy and bag messages alike, is ``analysis.snapshot.TreeSnapshot.from_msg``)."""
    msg = TreeState(robot=robot, cycle=cycle, busy=busy, running=running, threshold=threshold)
    msg.header.stamp = stamp
    msg.nodes = [NodeState(id=node.id, label=node.label, kind=node.kind, **state_fields(node.state))
                 for node in tree.nodes]
    return msg


def to_transform(parent: str, child: str, position: Sequence[float], orientation: Sequence[float],
                 stamp) -> TransformStamped:
    """A TF transform placing ``child`` at ``position``/``orientation`` in ``parent``."""
    t = TransformStamped()
    t.header.stamp, t.header.frame_id, t.child_frame_id = stamp, parent, child
    t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = (float(v) for v in position)
    q = t.transform.rotation
    q.x, q.y, q.z, q.w = (float(v) for v in orientation)
    return t


def transform_to_tuple(t) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    """``geometry_msgs/Transform`` (or a TransformStamped) -> ``((x, y, z), (qx, qy, qz, qw))``."""
    t = getattr(t, "transform", t)
    v, q = t.translation, t.rotation
    return (v.x, v.y, v.z), (q.x, q.y, q.z, q.w)


def image_msg(array: np.ndarray, encoding: str, stamp, frame_id: str) -> Image:
    """An (H, W, 3) uint8 array as ``rgb8``, or an (H, W) float32 array (metres) as ``32FC1``."""
    dtype, _ = IMAGE_ENCODINGS[encoding]
    msg = Image()
    msg.header.stamp, msg.header.frame_id = stamp, frame_id
    msg.height, msg.width = array.shape[:2]
    msg.encoding = encoding
    msg.is_bigendian = 0
    data = np.ascontiguousarray(array, dtype=dtype)
    msg.step = int(data.strides[0])
    msg.data = data.tobytes()
    return msg


def image_array(msg: Image, where: str = "image") -> np.ndarray:
    """The pixels of an ``rgb8`` or ``32FC1`` image (row padding dropped); ValueError naming ``where``."""
    if msg.encoding not in IMAGE_ENCODINGS:
        raise ValueError(f"{where}: encoding {msg.encoding!r} is not one of {', '.join(IMAGE_ENCODINGS)}")
    dtype, channels = IMAGE_ENCODINGS[msg.encoding]
    row = msg.width * channels * dtype.itemsize
    if msg.is_bigendian and dtype.itemsize > 1:
        raise ValueError(f"{where}: big-endian {msg.encoding} images are not supported")
    if msg.step < row or len(msg.data) < msg.step * msg.height:
        raise ValueError(f"{where}: {len(msg.data)} bytes do not hold {msg.height} rows of {msg.step} "
                         f"bytes ({msg.width} x {msg.encoding})")
    rows = np.frombuffer(msg.data, np.uint8, count=msg.step * msg.height).reshape(msg.height, msg.step)
    pixels = rows[:, :row].copy().view(dtype)
    return pixels.reshape(msg.height, msg.width, channels) if channels > 1 else pixels.reshape(msg.height, msg.width)


def camera_info_msg(width: int, height: int, fx: float, fy: float, cx: float, cy: float, stamp,
                    frame_id: str) -> CameraInfo:
    """A pinhole ``CameraInfo`` without distortion (a rendered camera has none)."""
    msg = CameraInfo()
    msg.header.stamp, msg.header.frame_id = stamp, frame_id
    msg.width, msg.height = width, height
    msg.distortion_model = "plumb_bob"
    msg.D = [0.0] * 5
    msg.K = [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0]
    msg.R = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    msg.P = [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    return msg


def frustum_marker(width: int, height: int, fx: float, fy: float, cx: float, cy: float, frame_id: str,
                   depth: float) -> Marker:
    """The camera's view pyramid out to ``depth`` metres, as a line list in its optical frame."""
    corners = [Point((u - cx) * depth / fx, (v - cy) * depth / fy, depth)
               for u, v in ((-0.5, -0.5), (width - 0.5, -0.5), (width - 0.5, height - 0.5), (-0.5, height - 0.5))]
    m = Marker()
    m.header.frame_id = frame_id
    m.ns, m.id, m.type, m.action = "frustum", 0, Marker.LINE_LIST, Marker.ADD
    m.pose.orientation.w = 1.0
    m.scale.x = 0.004
    m.color = ColorRGBA(1.0, 0.85, 0.2, 0.9)
    m.frame_locked = True
    origin = Point(0.0, 0.0, 0.0)
    for k, corner in enumerate(corners):
        m.points += [origin, corner, corner, corners[(k + 1) % 4]]
    return m
