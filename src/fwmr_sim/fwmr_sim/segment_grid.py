"""
Segment search for track geometry: polyline segments as parallel arrays and a bucket grid.

:class:`SegmentGrid` answers "which segments can be nearest to this point" per grid cell, so
that :class:`~fwmr_sim.track.Track` finds the nearest centreline point of a query in about
15 us. Core module: numpy only.
"""

import math
from typing import NamedTuple

import numpy as np

GRID_MAX_CELLS = 2048
GRID_MIN_CELL = 0.05
# Rows x columns of the largest temporary distance matrix; bounds the memory of brute force.
CHUNK_ELEMENTS = 1 << 20


class Segments(NamedTuple):
    """Polyline segments ``a + t * d``, ``t in [0, 1]``, as parallel arrays."""

    ax: np.ndarray
    ay: np.ndarray
    dx: np.ndarray
    dy: np.ndarray
    inv_len2: np.ndarray

    def project(self, qx, qy):
        """Return clamped parameter ``t`` and squared distance of query points (broadcast)."""
        rx = qx - self.ax
        ry = qy - self.ay
        t = np.clip((rx * self.dx + ry * self.dy) * self.inv_len2, 0.0, 1.0)
        ex = rx - t * self.dx
        ey = ry - t * self.dy
        return t, ex * ex + ey * ey


class SegmentGrid:
    """
    Uniform grid whose cells list every segment that can be nearest to a point in the cell.

    With ``c`` the cell centre, ``h`` the half diagonal, ``e(c, seg)`` the distance from
    ``c`` to the nearer end of a segment, ``L`` the longest segment and ``e*`` the distance
    to the nearest vertex: a point of the cell is at most ``e* + h`` from the line and at
    least ``e(c, seg) - L / 2 - h`` from a segment, so segments with ``e(c, seg) > e* + 2h +
    L / 2`` are never nearest. Vertex distances are one matrix product, so building is fast.
    """

    def __init__(self, segments: Segments, bounds: tuple[float, float, float, float]):
        xmin, ymin, xmax, ymax = bounds
        cell = max(GRID_MIN_CELL, math.sqrt((xmax - xmin) * (ymax - ymin) / GRID_MAX_CELLS))
        self.x0, self.y0, self.inv_cell = xmin, ymin, 1.0 / cell
        self.nx = max(1, math.ceil((xmax - xmin) / cell))
        self.ny = max(1, math.ceil((ymax - ymin) / cell))
        iy, ix = np.divmod(np.arange(self.nx * self.ny), self.nx)
        centres = np.stack([xmin + (ix + 0.5) * cell, ymin + (iy + 0.5) * cell], axis=1)
        ends = np.stack([np.append(segments.ax, segments.ax[-1] + segments.dx[-1]),
                         np.append(segments.ay, segments.ay[-1] + segments.dy[-1])], axis=1)
        longest = math.sqrt(1.0 / float(segments.inv_len2.min()))
        slack = math.sqrt(2.0) * cell + 0.5 * longest + 1e-6
        chunk = max(1, CHUNK_ELEMENTS // len(ends))
        counts, members = [], []
        for first in range(0, len(centres), chunk):
            block = centres[first:first + chunk]
            d2 = (np.einsum('ij,ij->i', block, block)[:, None] - 2.0 * block @ ends.T
                  + np.einsum('ij,ij->i', ends, ends)[None, :])
            distance = np.sqrt(np.maximum(d2, 0.0))
            nearer_end = np.minimum(distance[:, :-1], distance[:, 1:])
            limit = distance.min(axis=1, keepdims=True) + slack
            rows, cols = np.nonzero(nearer_end <= limit)
            counts.append(np.bincount(rows, minlength=len(block)))
            members.append(cols)
        self.offsets = np.concatenate([[0], np.cumsum(np.concatenate(counts))]).tolist()
        self.members = np.concatenate(members)
        self.packed = np.stack([array[self.members] for array in segments])

    def cells_of(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Return the cell index of every point, -1 off the grid."""
        ix = np.floor((x - self.x0) * self.inv_cell)
        iy = np.floor((y - self.y0) * self.inv_cell)
        inside = (ix >= 0) & (ix < self.nx) & (iy >= 0) & (iy < self.ny)
        return np.where(inside, iy * self.nx + ix, -1).astype(np.intp)

    def cell_range(self, x: float, y: float) -> tuple[int, int] | None:
        """Return the slice of ``members`` for the cell holding (x, y), None off the grid."""
        try:
            ix = math.floor((x - self.x0) * self.inv_cell)
            iy = math.floor((y - self.y0) * self.inv_cell)
        except (ValueError, OverflowError):  # NaN or infinite: answered (NaN) off the grid
            return None
        if not (0 <= ix < self.nx and 0 <= iy < self.ny):
            return None
        cell = iy * self.nx + ix
        return self.offsets[cell], self.offsets[cell + 1]
