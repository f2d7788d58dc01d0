"""Annotated frames of the head camera, from a bag alone: what the camera saw, and where each step stood.

A bag recorded with ``record_images:=true`` holds the camera's images and CameraInfo, and TF. For each
image (at most one per ``step`` simulated seconds) this draws, over the picture: the run's time, and
for each object the point where the sim had it at that moment (``/sim/object_poses``), projected
through the camera's intrinsics and its optical frame's pose (composed from the bag's TF), labelled
with its step's state on the team (``step_states.py``, from the robots' tree states and events up to
then: "Cup: running on pr2") in the colour rviz's markers use. Plain Python over ``rosbags``: no ROS.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from multi_robot_task_tree.analysis.bag import BagRun
from multi_robot_task_tree.analysis.bagfile import open_bag
from multi_robot_task_tree.analysis.step_states import STATE_COLOURS, StepEvent, StepState, step_states
from multi_robot_task_tree.camera import CameraIntrinsics, world_to_pixels
from multi_robot_task_tree.errors import InputError
from multi_robot_task_tree.geometry import Pose, compose
from multi_robot_task_tree.vision.labels import FONT, PAD, SCALE, THICKNESS, place_labels

CAMERA = "/pr2/head_camera"
WORLD = "world"
IMAGE = "sensor_msgs/msg/Image"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
TF = "tf2_msgs/msg/TFMessage"
NO_STEP_RGB = (191, 140, 217)


def _seconds(stamp) -> float:
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


@dataclass
class Transforms:
    """TF from a bag: the static frames, and the dynamic ones as time series (latest at or before)."""

    static: dict[str, tuple[str, Pose]] = field(default_factory=dict)  # child -> (parent, pose)
    dynamic: dict[str, tuple[list[float], list[tuple[str, Pose]]]] = field(default_factory=dict)

    def add(self, transforms, static: bool) -> None:
        for t in transforms:
            v, q = t.transform.translation, t.transform.rotation
            entry = (t.header.frame_id.lstrip("/"), ((v.x, v.y, v.z), (q.x, q.y, q.z, q.w)))
            child = t.child_frame_id.lstrip("/")
            if static:
                self.static[child] = entry
            else:
                times, values = self.dynamic.setdefault(child, ([], []))
                at = bisect.bisect_right(times, _seconds(t.header.stamp))
                times.insert(at, _seconds(t.header.stamp))
                values.insert(at, entry)

    def parent(self, frame: str, t: float) -> tuple[str, Pose] | None:
        if frame in self.static:
            return self.static[frame]
        series = self.dynamic.get(frame)
        if series is None:
            return None
        times, values = series
        at = bisect.bisect_right(times, t) - 1
        return values[max(at, 0)]

    def lookup(self, target: str, frame: str, t: float) -> Pose | None:
        """``frame``'s pose in ``target`` at absolute time ``t`` (None when TF does not join them)."""
        pose: Pose = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
        for _ in range(64):  # deeper than any robot here: a loop in a broken bag ends the walk
            if frame == target:
                return pose
            step = self.parent(frame, t)
            if step is None:
                return None
            frame, local = step
            pose = compose(local, pose)
        return None


def _latest(series: list, t: float):
    """The last ``(time, value)`` of a time-sorted series at or before ``t`` (None before the first)."""
    times = [s[0] for s in series]
    at = bisect.bisect_right(times, t) - 1
    return series[at] if at >= 0 else None


def _rgb(state: StepState | None) -> tuple[int, int, int]:
    """The state's colour (rviz's), lightened where it would not show on the labels' black."""
    if state is None:
        return NO_STEP_RGB
    rgb = STATE_COLOURS[state][:3]
    if 0.3 * rgb[0] + 0.59 * rgb[1] + 0.11 * rgb[2] < 0.55:  # dark: halfway to white
        rgb = tuple(c + (1.0 - c) * 0.5 for c in rgb)
    return tuple(int(c * 255) for c in rgb)  # type: ignore[return-value]


def annotate_frame(rgb: np.ndarray, k: CameraIntrinsics, optical: Pose | None, t: float,
                   objects: dict[str, tuple[float, float, float]], labels: dict[str, tuple[str, StepState | None]]
                   ) -> np.ndarray:
    """The image with the time, and each object's projected position and label (when the pose is known)."""
    image = np.ascontiguousarray(rgb.copy())
    height, width = image.shape[:2]
    cv2.rectangle(image, (0, 0), (250, 18), (0, 0, 0), -1)
    cv2.putText(image, f"t = {t:6.2f} s (simulated)", (4, 13), FONT, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    if optical is None:
        cv2.putText(image, "no camera pose in the bag's TF", (4, 34), FONT, 0.45, (255, 80, 80), 1, cv2.LINE_AA)
        return image
    names = [n for n in sorted(objects) if n in labels]
    if not names:
        return image
    points = np.array([objects[n] for n in names], dtype=np.float64)
    pixels = world_to_pixels(points, k, optical)
    visible = []
    for name, (u, v) in zip(names, pixels, strict=True):
        if 0 <= u < width and 0 <= v < height:
            visible.append((name, int(round(u)), int(round(v))))
    texts = [labels[name][0] for name, _, _ in visible]
    sizes = [cv2.getTextSize(text, FONT, SCALE, THICKNESS)[0] for text in texts]
    boxes = [(u - 6, v - 6, 12, 12) for _, u, v in visible]
    placed = place_labels(boxes, sizes, width, height)
    for (name, u, v), text, (lx, ly, lw, lh) in zip(visible, texts, placed, strict=True):
        colour = _rgb(labels[name][1])
        cv2.circle(image, (u, v), 5, colour, 2, cv2.LINE_AA)
        cv2.line(image, (u, v), (lx + lw // 2, ly + lh if ly + lh <= v else ly), colour, 1, cv2.LINE_AA)
        cv2.rectangle(image, (lx, ly), (lx + lw - 1, ly + lh - 1), (0, 0, 0), -1)
        cv2.putText(image, text, (lx + PAD, ly + lh - PAD - 3), FONT, SCALE, colour, THICKNESS, cv2.LINE_AA)
    return image


def write_frames(run: BagRun, out_dir: str | Path, step: float = 1.0, camera: str = CAMERA) -> list[Path]:
    """One annotated PNG per ``step`` simulated seconds of ``camera``'s images; InputError without images."""
    bag = open_bag(run.path, only_types=(IMAGE, CAMERA_INFO, TF))
    file = str(run.path)
    rgb_topic = f"{camera}/rgb/image_raw"
    images = list(bag.iter_topic(rgb_topic))
    if not images:
        raise InputError(file, rgb_topic, "no camera images in this bag (record with record:=true record_images:=true)")
    k = _intrinsics(bag, f"{camera}/rgb/camera_info", file)
    tf = _transforms(bag)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    next_t = -float("inf")
    for raw in images:
        if raw.time_ns * 1e-9 - run.t0 < next_t:
            continue  # the record time says it is too soon: not even decoded
        msg = bag.deserialize(raw)
        t_abs = _seconds(msg.header.stamp) or raw.time_ns * 1e-9
        t = t_abs - run.t0
        if t < next_t:
            continue
        next_t = t + step
        rgb = _rgb_pixels(msg)
        if rgb is None:
            run.warnings.append(f"{file}: {rgb_topic}: an image in {msg.encoding!r} (not rgb8) or short; skipped")
            continue
        positions, labels = _objects_at(run, t)
        image = annotate_frame(rgb, k, tf.lookup(WORLD, msg.header.frame_id.lstrip("/"), t_abs), t, positions, labels)
        path = out / f"{run.name}_frame_{t:08.2f}.png"  # before the run's start: a minus sign
        cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
        written.append(path)
    return written


def _intrinsics(bag, info_topic: str, file: str) -> CameraIntrinsics:
    """The camera's intrinsics from its last CameraInfo; InputError without one."""
    infos = [bag.deserialize(raw) for raw in bag.iter_topic(info_topic)]
    if not infos:
        raise InputError(file, info_topic, "no CameraInfo in this bag: the images cannot be projected into")
    info = infos[-1]
    return CameraIntrinsics(int(info.width), int(info.height), float(info.K[0]), float(info.K[4]),
                            float(info.K[2]), float(info.K[5]))


def _transforms(bag) -> Transforms:
    """Every static and dynamic transform the bag holds."""
    tf = Transforms()
    for raw in bag.iter_topic("/tf_static"):
        tf.add(bag.deserialize(raw).transforms, static=True)
    for raw in bag.iter_topic("/tf"):
        tf.add(bag.deserialize(raw).transforms, static=False)
    return tf


def _rgb_pixels(msg) -> np.ndarray | None:
    """An rgb8 image as a height x width x 3 array (rows' padding dropped); None for another encoding
    or an image shorter than its header says."""
    if msg.encoding != "rgb8" or msg.height * msg.step > len(msg.data):
        return None
    rgb = np.frombuffer(bytes(msg.data), np.uint8).reshape(msg.height, msg.step)[:, : msg.width * 3]
    return rgb.reshape(msg.height, msg.width, 3)


def _objects_at(run: BagRun, t: float) -> tuple[dict[str, tuple[float, float, float]],
                                                 dict[str, tuple[str, StepState | None]]]:
    """Where the sim had each object at run time ``t``, and its label: its step's state on the team
    then (from the robots' latest tree states and the events so far)."""
    positions = {}
    for name, samples in run.object_poses.get("sim", {}).items():
        sample = _latest(samples, t)
        if sample is not None:
            positions[name] = sample[1:]
    snaps = {robot: s[1] for robot, series in run.states.items() if (s := _latest(series, t)) is not None}
    events = [StepEvent(e.robot, e.kind.value, e.node, e.time) for e in run.events if e.time <= t]
    statuses = {status.obj: status for status in step_states(snaps, events).values()}
    labels = {name: (statuses[name].describe(), statuses[name].state) if name in statuses
              else (f"{name}: no step", None) for name in positions}
    return positions, labels
