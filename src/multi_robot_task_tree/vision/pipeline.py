"""The detection pipeline: depth background -> regions -> features -> SVM -> 3D position, per frame.

Stages live in their own modules (background, regions, features, classifier, localise); this one runs
them in order on a :class:`~multi_robot_task_tree.vision.frames.Frame`, times each stage, and draws the
annotated image (regions, labels, confidences) that the vision node publishes.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, fields

import cv2
import numpy as np

from multi_robot_task_tree.camera import pixels_to_world
from multi_robot_task_tree.geometry import Point, Quat
from multi_robot_task_tree.objects import OBJECTS
from multi_robot_task_tree.vision.background import DepthBackground
from multi_robot_task_tree.vision.classifier import UNKNOWN, Prediction
from multi_robot_task_tree.vision.features import FeatureExtractor
from multi_robot_task_tree.vision.frames import Frame
from multi_robot_task_tree.vision.labels import FONT, PAD, SCALE, THICKNESS, place_labels
from multi_robot_task_tree.vision.localise import Location, locate
from multi_robot_task_tree.vision.model_file import VisionModel
from multi_robot_task_tree.vision.regions import Region, RegionSettings, find_regions


def yaw_quat(yaw: float) -> Quat:
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def object_yaw(name: str, location: Location) -> float:
    """The body's yaw from the top face: its x axis along the longer side; 0 for round bodies (any yaw fits).

    Square and cross-shaped bodies repeat every 90 degrees, oblong ones every 180: the yaw is reported
    in (-pi/2, pi/2] (or (-pi/4, pi/4]) — any of the equivalent yaws grasps the same way.
    """
    shape = OBJECTS.get(name)
    if shape is None or shape.grasp_symmetry == 0.0 or any(part.geom == "cylinder" for part in shape.parts):
        return 0.0
    x, y, _ = shape.size
    if len(shape.parts) > 1 and abs(x - y) < 1e-6:  # a cross (Lettuce): its arms along the body's axes
        yaw = location.cross_yaw
    else:
        yaw = location.yaw if x >= y else location.yaw + math.pi / 2
    period = shape.grasp_symmetry
    return float((yaw + period / 2) % period - period / 2)


@dataclass
class Detection:
    """One region, classified and located (world frame)."""

    label: str  # object name, or UNKNOWN
    confidence: float
    position: Point  # the object's centre
    orientation: Quat
    region: Region
    location: Location
    best_object: str = ""

    @property
    def known(self) -> bool:
        return self.label != UNKNOWN


@dataclass
class StageTimes:
    """Seconds spent in each stage for one frame."""

    background: float = 0.0
    regions: float = 0.0
    features: float = 0.0
    classify: float = 0.0
    localise: float = 0.0

    @property
    def total(self) -> float:
        return self.background + self.regions + self.features + self.classify + self.localise


@dataclass
class FrameResult:
    frame: Frame
    detections: list[Detection]
    times: StageTimes = field(default_factory=StageTimes)

    def best(self, name: str) -> Detection | None:
        """The most confident detection labelled ``name``."""
        matches = [d for d in self.detections if d.label == name]
        return max(matches, key=lambda d: d.confidence) if matches else None


def region_settings_of(model: VisionModel) -> RegionSettings:
    """The region settings the model was trained with (the defaults for a model without them)."""
    saved = model.metadata.get("regions") or {}
    known = {f.name for f in fields(RegionSettings)}
    return RegionSettings(**{k: v for k, v in saved.items() if k in known})


class VisionPipeline:
    """Runs the stages on frames; the background must have been learned for the frame's camera pose."""

    def __init__(self, model: VisionModel, background: DepthBackground, regions: RegionSettings | None = None):
        self.model = model
        self.background = background
        self.region_settings = regions or region_settings_of(model)
        self.features = FeatureExtractor(model.features)

    def regions(self, frame: Frame) -> list[Region]:
        return find_regions(frame, self.background.foreground(frame.depth), self.region_settings)

    def process(self, frame: Frame) -> FrameResult:
        frame.check()
        times = StageTimes()
        t0 = time.perf_counter()
        foreground = self.background.foreground(frame.depth)
        t1 = time.perf_counter()
        regions = find_regions(frame, foreground, self.region_settings)
        t2 = time.perf_counter()
        locations = [locate(pixels_to_world(r.cols, r.rows, frame.depth[r.rows, r.cols], frame.intrinsics,
                                            frame.optical_pose)) for r in regions]
        t3 = time.perf_counter()
        vectors = np.array([self.features(frame, r, loc) for r, loc in zip(regions, locations, strict=True)])
        t4 = time.perf_counter()
        predictions: list[Prediction] = self.model.classifier.predict(vectors) if regions else []
        t5 = time.perf_counter()
        detections = []
        for region, location, prediction in zip(regions, locations, predictions, strict=True):
            shape = OBJECTS.get(prediction.label)
            position = location.centre(shape.half_height if shape is not None else None, frame.table.top_z)
            detections.append(Detection(prediction.label, prediction.confidence, position,
                                        yaw_quat(object_yaw(prediction.label, location)), region, location,
                                        prediction.best_object))
        times.background, times.regions, times.localise = t1 - t0, t2 - t1, t3 - t2
        times.features, times.classify = t4 - t3, t5 - t4
        return FrameResult(frame, detections, times)


# colours for the annotation (RGB)
_KNOWN = (40, 220, 40)
_UNKNOWN = (230, 40, 40)
def annotate(result: FrameResult) -> np.ndarray:
    """The frame's RGB image with each region's outline, box, label and confidence drawn on it; labels
    never overlap while there is room for them, and stay inside the image."""
    image = np.ascontiguousarray(result.frame.rgb.copy())
    height, width = image.shape[:2]
    detections = sorted(result.detections, key=lambda d: (d.region.bbox[1], d.region.bbox[0]))
    texts = [f"{det.label} {det.confidence:.2f}" for det in detections]
    sizes = [cv2.getTextSize(t, FONT, SCALE, THICKNESS)[0] for t in texts]
    boxes = [det.region.bbox for det in detections]
    labels = place_labels(boxes, sizes, width, height)
    for det, text, (x, y, w, h), (lx, ly, lw, lh) in zip(detections, texts, boxes, labels, strict=True):
        colour = _KNOWN if det.known else _UNKNOWN
        mask = np.zeros(image.shape[:2], dtype=np.uint8)
        mask[det.region.rows, det.region.cols] = 255
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(image, contours, -1, colour, 1)
        cv2.rectangle(image, (x - 2, y - 2), (x + w + 1, y + h + 1), colour, 1)
        if ly + lh < y - 2 - 4 or ly > y + h + 1 + 4:  # not next to its box: a leader line to it
            box_y = y - 2 if ly + lh <= y else y + h + 1
            cv2.line(image, (lx + lw // 2, ly + lh if ly + lh <= y else ly), (x + w // 2, box_y), colour, 1)
        cv2.rectangle(image, (lx, ly), (lx + lw - 1, ly + lh - 1), (0, 0, 0), -1)
        cv2.putText(image, text, (lx + PAD, ly + lh - PAD - 3), FONT, SCALE, colour, THICKNESS, cv2.LINE_AA)
    return image
