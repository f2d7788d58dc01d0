"""From a foreground mask to one labelled region per candidate object.

1. Only what can be an object on the table: a point that lies over the table top and below a height
   limit (the floor, the far robot and the arms high above the table are not candidates), and not on a
   robot (the self-filter: a mask, or a test of the points against the robots' bodies).
2. Morphological opening (removes specks and slivers), then closing (fills pinholes).
3. Cut the mask where neighbouring pixels change colour (normalised rg-chromaticity, which shading does
   not change) or jump in depth: two objects that touch in the image, one in front of the other, come
   apart, while the faces of one object, lit differently, stay together.
4. Connected components (4-connected, so a one-pixel cut separates), small ones dropped.
(The cuts are computed inside each component's bounding box only, which keeps a frame in milliseconds.)
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import cv2
import numpy as np

from multi_robot_task_tree.camera import pixels_to_world
from multi_robot_task_tree.vision.frames import Frame


@dataclass(frozen=True)
class RegionSettings:
    open_kernel: int = 3  # px, elliptical
    close_kernel: int = 5
    chroma_edge: float = 0.05  # change of normalised r, g or b between neighbours that cuts
    depth_edge: float = 0.03  # m of depth jump between neighbours that cuts
    min_area: int = 40  # px
    min_height: float = 0.003  # m above the table top
    max_height: float = 0.30
    table_margin: float = 0.02  # m beyond the table edge that still counts

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class Region:
    """One connected component: its pixels (row, column arrays), bounding box and size."""

    index: int
    rows: np.ndarray
    cols: np.ndarray
    bbox: tuple[int, int, int, int]  # x, y, width, height
    touches_border: bool

    @property
    def area(self) -> int:
        return len(self.rows)

    def crop_mask(self) -> np.ndarray:
        """The region's mask inside its bounding box."""
        x, y, w, h = self.bbox
        mask = np.zeros((h, w), dtype=bool)
        mask[self.rows - y, self.cols - x] = True
        return mask


def _points(frame: Frame, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rows, cols = np.nonzero(mask)
    return rows, cols, pixels_to_world(cols, rows, frame.depth[rows, cols], frame.intrinsics, frame.optical_pose)


def on_table_mask(frame: Frame, candidates: np.ndarray, settings: RegionSettings) -> np.ndarray:
    """The candidates whose 3D point lies over the table, between the height limits."""
    keep = np.zeros_like(candidates)
    rows, cols, points = _points(frame, candidates)
    if len(rows) == 0:
        return keep
    inside = frame.table.over_top(points, settings.table_margin, settings.min_height, settings.max_height)
    keep[rows[inside], cols[inside]] = True
    return keep


def robot_pixels(frame: Frame, candidates: np.ndarray) -> np.ndarray | None:
    """The pixels known to show a robot: the frame's mask, or the candidates its body test puts on one."""
    if frame.self_mask is not None:
        return frame.self_mask
    if frame.on_robot is None:
        return None
    robot = np.zeros_like(candidates)
    rows, cols, points = _points(frame, candidates)
    if len(rows):
        on = frame.on_robot(points)
        robot[rows[on], cols[on]] = True
    return robot


def edge_cuts(rgb: np.ndarray, depth: np.ndarray, settings: RegionSettings) -> np.ndarray:
    """Pixels where the colour's chromaticity or the depth changes from the left or upper neighbour."""
    rgb_f = rgb.astype(np.float32)
    chroma = rgb_f / (rgb_f.sum(axis=2, keepdims=True) + 1.0)
    cut = np.zeros(depth.shape, dtype=bool)
    dx = (np.abs(chroma[:, 1:] - chroma[:, :-1]).max(axis=2) > settings.chroma_edge) | (
        np.abs(depth[:, 1:] - depth[:, :-1]) > settings.depth_edge)
    dy = (np.abs(chroma[1:] - chroma[:-1]).max(axis=2) > settings.chroma_edge) | (
        np.abs(depth[1:] - depth[:-1]) > settings.depth_edge)
    cut[:, 1:] |= dx
    cut[1:] |= dy
    return cut


def find_regions(frame: Frame, foreground: np.ndarray, settings: RegionSettings | None = None) -> list[Region]:
    """Candidate object regions of ``frame`` given its background-subtraction ``foreground`` mask."""
    s = settings or RegionSettings()
    candidates = foreground.copy()
    if frame.self_mask is not None:
        candidates &= ~frame.self_mask
    candidates = on_table_mask(frame, candidates, s)
    robot = robot_pixels(frame, candidates)  # tested on the few on-table points only
    if robot is not None:
        candidates &= ~robot
    mask = candidates.astype(np.uint8)
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (s.open_kernel,) * 2))
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE,
                            cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (s.close_kernel,) * 2))
    if robot is not None:
        mask[robot] = 0  # closing must not bridge into the robots' pixels
    # components of the cleaned mask first, then the cuts inside each one's box only (a whole-image
    # chromaticity pass would cost ten times more)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    h, w = mask.shape
    regions: list[Region] = []
    for label in range(1, count):
        x, y, bw, bh, area = (int(v) for v in stats[label])
        if area < s.min_area:
            continue
        box = (slice(y, y + bh), slice(x, x + bw))
        part = (labels[box] == label) & ~edge_cuts(frame.rgb[box], frame.depth[box], s)
        pieces, piece_labels, piece_stats, _ = cv2.connectedComponentsWithStats(part.astype(np.uint8),
                                                                                connectivity=4)
        for piece in range(1, pieces):
            px, py, pw, ph, piece_area = (int(v) for v in piece_stats[piece])
            if piece_area < s.min_area:
                continue
            rows, cols = np.nonzero(piece_labels[py:py + ph, px:px + pw] == piece)
            ox, oy = x + px, y + py
            touches = ox == 0 or oy == 0 or ox + pw == w or oy + ph == h
            regions.append(Region(len(regions), rows + oy, cols + ox, (ox, oy, pw, ph), touches))
    return regions
