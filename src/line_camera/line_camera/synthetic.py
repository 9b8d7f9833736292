"""
Synthetic camera frames of a dark line on a light floor, with known geometry.

For the perception tests and the benchmark (frames rendered by the simulator are tested in
``fwmr_sim``). Positions are pixels of the frame being drawn.
"""

from typing import Sequence, Tuple

import cv2
import numpy as np

Point = Tuple[float, float]


def line_frame(points: Sequence[Point], width: int = 480, height: int = 360,
               line_width: int = 40, floor_level: int = 210, line_level: int = 25,
               noise_sigma: float = 0.0, seed: int = 0) -> np.ndarray:
    """
    Return an ``(height, width, 3)`` rgb frame: a polyline through ``points`` on a plain floor.

    ``line_width`` px thick, grey levels ``floor_level`` / ``line_level``, plus Gaussian noise
    of ``noise_sigma`` grey levels (seeded). No points: a floor without a line.
    """
    frame = np.full((height, width), floor_level, dtype=np.float32)
    if len(points) > 0:
        polyline = np.round(np.asarray(points, dtype=np.float64)).astype(np.int32)
        cv2.polylines(frame, [polyline], False, float(line_level), thickness=line_width,
                      lineType=cv2.LINE_8)
    if noise_sigma > 0.0:
        frame += np.random.default_rng(seed).normal(0.0, noise_sigma, frame.shape)
    gray = np.clip(np.round(frame), 0, 255).astype(np.uint8)
    return np.dstack([gray] * 3)


def vertical_line(centre_x: float, height: int = 360) -> Tuple[Point, Point]:
    """Return the end points of a vertical line through column ``centre_x``, top to bottom."""
    return (centre_x, -10.0), (centre_x, height + 10.0)


def add_specks(frame: np.ndarray, count: int, size: int = 3, level: int = 0,
               seed: int = 0) -> np.ndarray:
    """Return a copy of ``frame`` with ``count`` dark ``size`` x ``size`` specks at random."""
    result = frame.copy()
    rng = np.random.default_rng(seed)
    height, width = frame.shape[:2]
    for _ in range(count):
        y, x = rng.integers(0, height - size), rng.integers(0, width - size)
        result[y:y + size, x:x + size] = level
    return result
