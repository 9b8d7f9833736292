"""
Tracing a line drawn in an image: Zhang-Suen thinning, spur pruning and loop walking.

:mod:`fwmr_sim.track_yaml` uses these to turn a map_server image's line into a centreline.
Every step is linear in the image (or the skeleton) and checks a :class:`Deadline`, because a
track file may come from an untrusted peer. Core module: numpy and OpenCV only.
"""

import math
from pathlib import Path
import time

import cv2
from fwmr_sim.track import TrackError
import numpy as np

# Lines of a larger half width (px) are thinned at a coarser scale (coarse_enough).
MAX_THIN_HALF_WIDTH = 16.0

# Zhang-Suen thinning: each pixel's 8 neighbours P2..P9 (clockwise from north) form a code
# with bit k for P(k + 2); a table per sub-iteration says which codes delete the pixel.
_NEIGHBOURS = ((-1, 0), (-1, 1), (0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1))


def _thinning_tables() -> tuple[np.ndarray, np.ndarray]:
    tables = np.zeros((2, 256), dtype=bool)
    for code in range(256):
        p = [(code >> bit) & 1 for bit in range(8)]
        count = sum(p)
        transitions = sum(1 for k in range(8) if p[k] == 0 and p[(k + 1) % 8] == 1)
        if not (2 <= count <= 6 and transitions == 1):
            continue
        p2, p4, p6, p8 = p[0], p[2], p[4], p[6]
        tables[0, code] = p2 * p4 * p6 == 0 and p4 * p6 * p8 == 0
        tables[1, code] = p2 * p4 * p8 == 0 and p2 * p6 * p8 == 0
    return tables[0], tables[1]


_THINNING_TABLES = _thinning_tables()


class Deadline:
    """The time a track load must end by; ``check()`` raises TrackError past it."""

    def __init__(self, path: Path, timeout_s: float):
        self.path, self.timeout_s = path, timeout_s
        self.end = time.monotonic() + timeout_s

    def check(self) -> None:
        """Raise TrackError once the time is up."""
        if time.monotonic() > self.end:
            raise TrackError(
                f'track file {self.path}: tracing the line took over {self.timeout_s:g} s; '
                'a track image should show a line a few pixels wide, not filled areas')


def _neighbour_offsets(width: int) -> np.ndarray:
    """Return the flat-index offsets of the 8 neighbours P2..P9 in an image ``width`` wide."""
    return np.array([dr * width + dc for dr, dc in _NEIGHBOURS], dtype=np.intp)


def _distinct(indices: np.ndarray) -> np.ndarray:
    """Return the distinct values of an index array, sorted (np.unique hashes, 10x slower)."""
    indices = np.sort(indices)
    keep = np.ones(indices.shape, dtype=bool)
    keep[1:] = indices[1:] != indices[:-1]
    return indices[keep]


def thin(mask: np.ndarray, deadline: Deadline) -> np.ndarray:
    """
    Zhang-Suen thinning of a bool image with a zero border; returns a bool skeleton.

    A pass deletes at once the candidates whose neighbourhood code its table marks. A pixel
    whose neighbours did not change since the last pass of the same table cannot have become
    deletable, so after the first two passes the candidates are only the neighbours of what
    the two passes before deleted: each pixel is looked at a bounded number of times, and the
    time is linear in the area instead of area times line thickness.
    """
    image = mask.astype(np.uint8)
    flat = image.reshape(-1)
    offsets = _neighbour_offsets(image.shape[1])
    eroded = cv2.erode(image, np.ones((3, 3), dtype=np.uint8), borderType=cv2.BORDER_CONSTANT,
                       borderValue=0)
    candidates = previous = np.flatnonzero(image > eroded)
    table = 0
    while candidates.size:
        deadline.check()
        codes = np.packbits(flat[candidates[:, None] + offsets], axis=1, bitorder='little')
        deleted = candidates[_THINNING_TABLES[table][codes[:, 0]]]
        flat[deleted] = 0
        touched = (deleted[:, None] + offsets).reshape(-1)
        touched = _distinct(touched[flat[touched] == 1])
        candidates = _distinct(np.concatenate([touched, previous[flat[previous] == 1]]))
        previous = touched
        table ^= 1
    return image.astype(bool)


def prune_ends(skeleton: np.ndarray, deadline: Deadline) -> tuple[np.ndarray, list]:
    """
    Peel pixels with fewer than two neighbours off a skeleton until none is left.

    Returns the loops that stay and the dead-end branches peeled off, each as ``(length in
    px, flat indices of the loop pixels it grew from)``. Each round looks only at the
    neighbours of what the round before removed, so the time is linear in the skeleton.
    """
    image = skeleton.astype(np.uint8)
    flat = image.reshape(-1)
    offsets = _neighbour_offsets(image.shape[1])
    kernel = np.ones((3, 3), dtype=np.float32)
    kernel[1, 1] = 0.0
    neighbours = cv2.filter2D(image, cv2.CV_32F, kernel, borderType=cv2.BORDER_CONSTANT)
    ends = np.flatnonzero((image == 1) & (neighbours < 2.0))
    removed = []
    while ends.size:
        deadline.check()
        flat[ends] = 0
        removed.append(ends)
        touched = (ends[:, None] + offsets).reshape(-1)
        touched = _distinct(touched[flat[touched] == 1])
        counts = flat[touched[:, None] + offsets].sum(axis=1)
        ends = touched[counts < 2]
    branches = []
    for rounds, peeled in enumerate(removed, start=1):
        # A pixel peeled in round k next to a loop pixel is the root of a branch k long.
        around = peeled[:, None] + offsets
        for index in np.flatnonzero(flat[around].any(axis=1)):
            roots = around[index][flat[around[index]] == 1]
            branches.append((rounds, roots))
    return image.astype(bool), branches


def trace_loop(skeleton: np.ndarray, first: tuple[int, int], heading: tuple[float, float],
               deadline: Deadline) -> list[tuple[int, int]] | None:
    """
    Walk a one-pixel skeleton loop from ``first`` back to it; None if the walk gets stuck.

    Where an orthogonal and a diagonal candidate touch, the orthogonal one is the inner
    pixel of a staircase step: it is skipped (marked visited) and the walk goes diagonally.
    Of the remaining candidates it takes the one best aligned with its recent heading.
    """
    visited = np.zeros_like(skeleton)
    visited[first] = True
    path = [first]
    heading_row, heading_col = heading
    lag = 3
    while True:
        if len(path) % 4096 == 0:
            deadline.check()
        row, col = path[-1]
        if len(path) > 2 * lag and max(abs(row - first[0]), abs(col - first[1])) <= 1:
            return path
        options = [(row + dr, col + dc) for dr, dc in _NEIGHBOURS
                   if skeleton[row + dr, col + dc] and not visited[row + dr, col + dc]]
        diagonal = [p for p in options if p[0] != row and p[1] != col]
        steps = [p for p in options if p in diagonal or not any(
            abs(p[0] - q[0]) + abs(p[1] - q[1]) == 1 for q in diagonal)]
        for skipped in set(options) - set(steps):
            visited[skipped] = True
        if not steps:
            return None
        if len(path) > lag:
            heading_row, heading_col = row - path[-1 - lag][0], col - path[-1 - lag][1]
        chosen = max(steps, key=lambda p: ((p[0] - row) * heading_row
                                           + (p[1] - col) * heading_col)
                     / math.hypot(p[0] - row, p[1] - col))
        visited[chosen] = True
        path.append(chosen)


def smooth_loop(points: np.ndarray, sigma: float = 1.5) -> np.ndarray:
    """Gaussian-smooth a closed polyline along its index (sigma in samples)."""
    radius = math.ceil(3.0 * sigma)
    weights = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma) ** 2)
    weights /= weights.sum()
    padded = np.pad(points, ((radius, radius), (0, 0)), mode='wrap')
    return np.stack([np.convolve(padded[:, axis], weights, mode='valid')
                     for axis in range(2)], axis=1)


def _half_width(piece: np.ndarray) -> np.ndarray:
    """Return each pixel's distance (px) to the floor, flat: the line's local half width."""
    return cv2.distanceTransform(piece.astype(np.uint8), cv2.DIST_L2, 3).reshape(-1)


def coarse_enough(piece: np.ndarray, pad: int) -> tuple[np.ndarray, int, np.ndarray]:
    """
    Return the line piece (bool, ``pad`` px of zero border) at a scale thinning can afford.

    Thinning peels a line one pixel layer a pass, so a line many times wider than needed for
    its centreline (a scanned map, a filled blob) costs passes and memory for nothing: where
    its half width exceeds MAX_THIN_HALF_WIDTH px, the piece is shrunk by the whole factor
    that brings it there (a coarse pixel is line where most of its pixels are). Returns the
    piece, the factor and :func:`_half_width` of the piece returned.
    """
    half_width = _half_width(piece)
    scale = max(1, math.ceil(float(half_width.max()) / MAX_THIN_HALF_WIDTH))
    if scale == 1:
        return piece, 1, half_width
    core = piece[pad:-pad, pad:-pad]
    height, width = core.shape
    core = np.pad(core, ((0, -height % scale), (0, -width % scale)))
    blocks = core.reshape(core.shape[0] // scale, scale, core.shape[1] // scale, scale)
    coarse = np.pad(2 * blocks.sum(axis=(1, 3), dtype=np.int32) > scale * scale, pad)
    return coarse, scale, _half_width(coarse)
