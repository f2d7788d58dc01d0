"""Where labels go on an image: next to what they name, clear of each other, whole inside the image.

Used by the vision node's annotated image and by ``analyze_bag --frames``.
"""

from __future__ import annotations

import cv2

FONT, SCALE, THICKNESS = cv2.FONT_HERSHEY_SIMPLEX, 0.4, 1
PAD = 2  # px of black around a label's text

Box = tuple[int, int, int, int]  # x, y, width, height


def _overlaps(a: Box, b: Box) -> bool:
    return a[0] < b[0] + b[2] and b[0] < a[0] + a[2] and a[1] < b[1] + b[3] and b[1] < a[1] + a[3]


def place_labels(boxes: list[Box], sizes: list[tuple[int, int]], width: int, height: int) -> list[Box]:
    """Where each region's label goes: inside the image, clear of the labels placed before it.

    Tried in order, each moved inside the image: above the region's box, below it, then further up and
    down in steps of the label's height, left- and right-aligned. Neighbouring objects on the far side of
    the table are a few pixels apart, so their labels would print over each other and be cut at the edge.
    A label that finds no free place takes the first one (it then overlaps, but stays whole).
    """
    placed: list[Box] = []
    for (x, y, w, h), (tw, th) in zip(boxes, sizes, strict=True):
        lw, lh = tw + 2 * PAD, th + 2 * PAD + 3
        candidates = []
        for step in range(6):
            for top in (y - 3 - lh - step * lh, y + h + 3 + step * lh):
                for left in (x - 2, x + w - lw + 2):
                    cx = min(max(0, left), width - lw)
                    cy = min(max(0, top), height - lh)
                    candidates.append((cx, cy, lw, lh))
        chosen = next((c for c in candidates if not any(_overlaps(c, other) for other in placed)), candidates[0])
        placed.append(chosen)
    return placed
