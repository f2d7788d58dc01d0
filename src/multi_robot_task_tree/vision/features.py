"""A region's feature vector: a histogram of oriented gradients for shape, a colour histogram for colour,
and (unless turned off) the region's metric size from the depth image.

Shape: the region's grey-level crop, with everything outside the region blacked out (so the table's
texture and neighbours do not count, and the silhouette's outline is a strong gradient), padded to a
square around its centre (keeping the aspect ratio) and resized to ``hog_window``; then a Dalal-Triggs
HOG (unsigned gradients, orientation bins with linear interpolation, 2x2-cell blocks with L2-Hys
normalisation). It is written out here with numpy because the OpenCV 5 wheels no longer carry
``cv2.HOGDescriptor``.
Colour: a hue x saturation histogram and a value histogram of the region's pixels (HSV), each
normalised to sum 1, so the region's size does not matter. Size (``geometry``): the top face's height
above the table and the sides of its minimum-area rectangle, in metres, from the depth point cloud
(see ``localise.py``): the HOG sees a silhouette at whatever scale, this sees how big it really is. The
groups are concatenated; the classifier standardises them and weights each group equally
(:meth:`FeatureExtractor.groups`), so the 324 HOG numbers do not drown the colour.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import cv2
import numpy as np

from multi_robot_task_tree.camera import pixels_to_world
from multi_robot_task_tree.vision.frames import Frame
from multi_robot_task_tree.vision.localise import Location, locate
from multi_robot_task_tree.vision.regions import Region

GEOMETRY_LENGTH = 3


@dataclass(frozen=True)
class FeatureSettings:
    hog_window: int = 32  # px side of the square the region is resized to
    hog_block: int = 16
    hog_stride: int = 8
    hog_cell: int = 8
    hog_bins: int = 9
    hue_bins: int = 12
    saturation_bins: int = 4
    value_bins: int = 4
    geometry: bool = True

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> FeatureSettings:
        return cls(**data)


class FeatureExtractor:
    """Computes :class:`FeatureSettings`'s vector for a region of an RGB image."""

    def __init__(self, settings: FeatureSettings | None = None):
        self.settings = settings or FeatureSettings()
        s = self.settings
        if s.hog_window % s.hog_cell or s.hog_block % s.hog_cell or s.hog_stride % s.hog_cell:
            raise ValueError(f"HOG window, block and stride must be multiples of the cell ({s})")

    def groups(self) -> list[int]:
        """Lengths of the feature groups, in order: HOG, colour, and geometry when on."""
        s = self.settings
        sizes = [len(hog(np.zeros((s.hog_window, s.hog_window), np.uint8), s)),
                 s.hue_bins * s.saturation_bins + s.value_bins]
        return [*sizes, GEOMETRY_LENGTH] if s.geometry else sizes

    @property
    def length(self) -> int:
        return sum(self.groups())

    def shape_crop(self, rgb: np.ndarray, region: Region) -> np.ndarray:
        """The masked grey crop, squared and resized: what the HOG sees."""
        x, y, w, h = region.bbox
        grey = cv2.cvtColor(np.ascontiguousarray(rgb[y:y + h, x:x + w]), cv2.COLOR_RGB2GRAY)
        grey[~region.crop_mask()] = 0
        side = max(w, h) + 4
        square = np.zeros((side, side), dtype=np.uint8)
        oy, ox = (side - h) // 2, (side - w) // 2
        square[oy:oy + h, ox:ox + w] = grey
        size = self.settings.hog_window
        return cv2.resize(square, (size, size), interpolation=cv2.INTER_AREA)

    def colour_histogram(self, rgb: np.ndarray, region: Region) -> np.ndarray:
        s = self.settings
        pixels = np.ascontiguousarray(rgb[region.rows, region.cols]).reshape(-1, 1, 3)
        hsv = cv2.cvtColor(pixels, cv2.COLOR_RGB2HSV).reshape(-1, 3).astype(np.int32)
        hue = np.minimum(hsv[:, 0] * s.hue_bins // 180, s.hue_bins - 1)
        sat = np.minimum(hsv[:, 1] * s.saturation_bins // 256, s.saturation_bins - 1)
        val = np.minimum(hsv[:, 2] * s.value_bins // 256, s.value_bins - 1)
        hs = np.bincount(hue * s.saturation_bins + sat, minlength=s.hue_bins * s.saturation_bins)
        v = np.bincount(val, minlength=s.value_bins)
        n = max(1, len(pixels))
        return np.concatenate((hs / n, v / n)).astype(np.float32)

    def __call__(self, frame: Frame, region: Region, location: Location | None = None) -> np.ndarray:
        """The region's feature vector; ``location`` (from ``localise.locate``) is computed when not given."""
        parts = [hog(self.shape_crop(frame.rgb, region), self.settings), self.colour_histogram(frame.rgb, region)]
        if self.settings.geometry:
            if location is None:
                location = locate(pixels_to_world(region.cols, region.rows, frame.depth[region.rows, region.cols],
                                                  frame.intrinsics, frame.optical_pose))
            parts.append(np.array([location.top_z - frame.table.top_z, *location.top_size], dtype=np.float32))
        return np.concatenate(parts).astype(np.float32)


def hog(image: np.ndarray, s: FeatureSettings) -> np.ndarray:
    """Histogram of oriented gradients of a square grey image of side ``s.hog_window``."""
    img = image.astype(np.float32)
    gx = cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=1)
    gy = cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=1)
    magnitude, angle = cv2.cartToPolar(gx, gy, angleInDegrees=True)
    position = (angle % 180.0) / (180.0 / s.hog_bins) - 0.5
    low = np.floor(position)
    upper_share = position - low
    low_bin = low.astype(np.int64) % s.hog_bins
    high_bin = (low_bin + 1) % s.hog_bins
    side = s.hog_window
    votes = np.zeros((side, side, s.hog_bins), dtype=np.float32)
    rows, cols = np.indices((side, side))
    np.add.at(votes, (rows, cols, low_bin), magnitude * (1.0 - upper_share))
    np.add.at(votes, (rows, cols, high_bin), magnitude * upper_share)
    cells_per_side = side // s.hog_cell
    cells = votes.reshape(cells_per_side, s.hog_cell, cells_per_side, s.hog_cell, s.hog_bins).sum(axis=(1, 3))
    block, stride = s.hog_block // s.hog_cell, s.hog_stride // s.hog_cell
    blocks = []
    for by in range(0, cells_per_side - block + 1, stride):
        for bx in range(0, cells_per_side - block + 1, stride):
            v = cells[by:by + block, bx:bx + block].ravel()
            v = v / np.sqrt(np.sum(v * v) + 1e-6)
            v = np.minimum(v, 0.2)  # L2-Hys: clip, then normalise again
            blocks.append(v / np.sqrt(np.sum(v * v) + 1e-6))
    return np.concatenate(blocks).astype(np.float32)
