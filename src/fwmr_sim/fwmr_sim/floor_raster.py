"""
Floor rasters: a line's band of pixels to paint at any width, and a floor's own picture.

Both follow the map_server raster convention of :mod:`fwmr_sim.track` (row 0 the largest y,
``origin`` the lower-left corner). Core module: numpy only.
"""

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np


@dataclass(frozen=True, eq=False)
class FloorImage:
    """
    A floor's own picture (a track file's image): what the simulated camera sees there.

    ``image``: (H, W) uint8 grey levels in map_server orientation (see the module docstring);
    ``origin``: world (x, y) of its lower-left corner; ``resolution``: m/px; ``line_mask``:
    (H, W) bool, the pixels map_server calls occupied (the line).
    """

    image: np.ndarray
    origin: tuple[float, float]
    resolution: float
    line_mask: np.ndarray


class LineBand(NamedTuple):
    """
    Raster pixels near a line, to paint it at any width (``Track.line_band`` makes one).

    ``shape``, ``origin`` and ``resolution`` describe the grid; ``rows``, ``cols`` and
    ``distance`` (to the centreline, in pixels) its pixels near the line.
    """

    shape: tuple[int, int]
    origin: tuple[float, float]
    resolution: float
    rows: np.ndarray
    cols: np.ndarray
    distance: np.ndarray

    def paint(self, line_width: float, floor_value: int, line_value: int,
              antialias: bool) -> np.ndarray:
        """Return the (H, W) uint8 raster of a line ``line_width`` m wide, as ``rasterize``."""
        image = np.full(self.shape, floor_value, dtype=np.uint8)
        half_width = 0.5 * line_width / self.resolution
        if antialias:
            coverage = np.clip(half_width - self.distance + 0.5, 0.0, 1.0)
            shade = floor_value + coverage * (float(line_value) - floor_value)
            image[self.rows, self.cols] = np.rint(shade).astype(np.uint8)
        else:
            inside = self.distance <= half_width
            image[self.rows[inside], self.cols[inside]] = line_value
        return image
