"""What the vision node serves, without ROS: look through the head camera, answer "where is X?".

:class:`VisionService` takes a *frame source* (a render function) that returns a
:class:`~multi_robot_task_tree.vision.frames.Frame`: the latest frame of the camera topics in the ROS
node, or a render of a sim world in the same process
(``vision.synthetic.rendering.world_render_fn(world)``, for tests and evaluation). Each :meth:`VisionService.look` takes a frame, learns the depth background of the empty
table the first time (and again whenever the camera or the table has moved), runs the pipeline, keeps
the result and hands it to the registered listeners (the ROS node publishes it). Queries reuse the latest
result while it is younger than ``max_age`` seconds and look again otherwise.

Nothing here raises on a query: an unknown name, an object not in view, a failed render all answer
``found=False`` with a reason a person can act on.
"""

from __future__ import annotations

import difflib
import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from multi_robot_task_tree.geometry import Point, Pose, Quat
from multi_robot_task_tree.vision.background import DepthBackground
from multi_robot_task_tree.vision.classifier import UNKNOWN
from multi_robot_task_tree.vision.empty_table import learn_empty_table
from multi_robot_task_tree.vision.frames import RenderFn
from multi_robot_task_tree.vision.model_file import VisionModel, load_model
from multi_robot_task_tree.vision.pipeline import Detection, FrameResult, VisionPipeline

log = logging.getLogger(__name__)

POSE_TOLERANCE_M = 0.001  # the camera moved more than this (or 0.1 deg): learn the background again
POSE_TOLERANCE_RAD = math.radians(0.1)


@dataclass
class PoseAnswer:
    """The answer to "where is ``name``?" in the world frame."""

    name: str
    found: bool
    position: Point | None = None
    orientation: Quat | None = None
    confidence: float = 0.0
    reason: str = ""  # why not found; empty when found
    stamp: float = 0.0  # the frame's stamp


def _pose_moved(a: Pose, b: Pose) -> bool:
    if math.dist(a[0], b[0]) > POSE_TOLERANCE_M:
        return True
    dot = min(1.0, abs(sum(x * y for x, y in zip(a[1], b[1], strict=True))))
    return 2.0 * math.acos(dot) > POSE_TOLERANCE_RAD


class VisionService:
    """The pipeline behind a render function; thread-safe (one look at a time)."""

    def __init__(self, render_fn: RenderFn, model: VisionModel | str | Path | None = None, max_age: float = 0.5,
                 background_frames: int = 4, clock: Callable[[], float] = time.monotonic):
        self.render_fn = render_fn
        self.model = model if isinstance(model, VisionModel) else load_model(model)
        self.max_age = max_age
        self.background_frames = background_frames
        self.clock = clock
        self._lock = threading.RLock()
        self._background: DepthBackground | None = None
        self._background_pose: Pose | None = None
        self._background_table = None
        self._pipeline: VisionPipeline | None = None
        self._latest: FrameResult | None = None
        self._latest_time = -math.inf
        self._listeners: list[Callable[[FrameResult], None]] = []
        self.looks = 0
        self.last_error = ""

    @property
    def objects(self) -> list[str]:
        """The objects the model can name."""
        return self.model.objects

    def seconds_since_look(self) -> float:
        """Seconds (service clock) since the latest look; infinite before the first."""
        return self.clock() - self._latest_time

    def add_listener(self, listener: Callable[[FrameResult], None]) -> None:
        """Call ``listener(result)`` after every look (e.g. to publish images and poses)."""
        self._listeners.append(listener)

    def look(self) -> FrameResult:
        """Get a frame now and run the pipeline on it (raises if the source or the pipeline fails).

        A source that has no newer frame than the last one (camera topics between two images) hands
        back the same frame object: its result is reused, not computed again.
        """
        with self._lock:
            frame = self.render_fn()
            if self._latest is not None and frame is self._latest.frame:
                self._latest_time = self.clock()
                return self._latest
            if (self._pipeline is None or self._background_pose is None or frame.table != self._background_table
                    or _pose_moved(frame.optical_pose, self._background_pose)):
                log.info("learning the empty table's depth from %d frames", self.background_frames)
                self._background = learn_empty_table(frame.table, frame.intrinsics, frame.optical_pose,
                                                     self.background_frames)
                self._background_pose, self._background_table = frame.optical_pose, frame.table
                self._pipeline = VisionPipeline(self.model, self._background)
            result = self._pipeline.process(frame)
            self._latest, self._latest_time = result, self.clock()
            self.looks += 1
        for listener in self._listeners:
            try:
                listener(result)
            except Exception:  # a failing publisher must not break the answers
                log.exception("vision listener failed")
        return result

    def latest_stamp(self) -> float:
        """The stamp of the latest processed frame (0 before the first)."""
        return self._latest.frame.stamp if self._latest is not None else 0.0

    def latest(self, max_age: float | None = None) -> FrameResult:
        """The latest result if younger than ``max_age`` seconds (default: the service's), else a new look."""
        age = self.max_age if max_age is None else max_age
        with self._lock:
            if self._latest is not None and self.clock() - self._latest_time <= age:
                return self._latest
            return self.look()

    def _result_or_reason(self) -> tuple[FrameResult | None, str]:
        try:
            return self.latest(), ""
        except Exception as err:  # noqa: BLE001 - reported in the answer, never raised to a caller
            self.last_error = f"{type(err).__name__}: {err}"
            log.exception("vision look failed")
            return None, f"the head camera gave no usable frame ({self.last_error})"

    def get_object_pose(self, name: str) -> PoseAnswer:
        """Where ``name`` is: the most confident region labelled ``name`` in the latest frame."""
        name = (name or "").strip()
        if not name:
            return PoseAnswer(name, False, reason="no object name given")
        if name not in self.objects:
            close = difflib.get_close_matches(name, self.objects, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            return PoseAnswer(name, False, reason=f"unknown object {name!r}{hint}; the vision model knows "
                                                  f"{', '.join(self.objects)}")
        result, reason = self._result_or_reason()
        if result is None:
            return PoseAnswer(name, False, reason=reason)
        best = result.best(name)
        if best is None:
            return PoseAnswer(name, False, reason=self._not_seen(name, result), stamp=result.frame.stamp)
        return PoseAnswer(name, True, best.position, best.orientation, best.confidence, "", result.frame.stamp)

    def _not_seen(self, name: str, result: FrameResult) -> str:
        doubtful = [d for d in result.detections if d.label == UNKNOWN and d.best_object == name]
        if doubtful:
            d = max(doubtful, key=lambda d: d.confidence)
            return (f"{name} not recognised for sure: a region at ({d.position[0]:.2f}, {d.position[1]:.2f}) "
                    f"looks most like it, but it was classified unknown (probability {d.confidence:.2f})")
        seen = sorted({d.label for d in result.detections if d.known})
        listing = ", ".join(seen) if seen else "no known object"
        return f"{name} not seen by the head camera (hidden, out of view or not on the table); in view: {listing}"

    def list_objects(self) -> list[Detection]:
        """Every known object in view (the most confident region of each name), or [] if no frame."""
        result, _ = self._result_or_reason()
        if result is None:
            return []
        best: dict[str, Detection] = {}
        for det in result.detections:
            if det.known and (det.label not in best or det.confidence > best[det.label].confidence):
                best[det.label] = det
        return [best[name] for name in self.objects if name in best]
