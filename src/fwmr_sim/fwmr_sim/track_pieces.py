"""
Tracks made of straights and circular arcs: filleted polygons, sampling and shape checks.

Built-in tracks, the seeded generator and the procedural kinds all lay constant-curvature
:class:`Pieces` end to end and sample them at about 5 mm into a
:class:`~fwmr_sim.track.Track` with :func:`track_from_pieces`. Core module: numpy only.
"""

import math
from typing import NamedTuple

from fwmr_sim.segment_grid import CHUNK_ELEMENTS
from fwmr_sim.track import SAMPLE_SPACING, Track
import numpy as np


class Pieces(NamedTuple):
    """Constant-curvature pieces laid end to end: start point, heading, length, curvature."""

    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    length: np.ndarray
    curvature: np.ndarray

    def sample(self, s: np.ndarray) -> np.ndarray:
        """Return the (len(s), 2) points at arc lengths ``s`` (wrapped to the loop)."""
        cumulative = np.concatenate([[0.0], np.cumsum(self.length)])
        s = np.mod(s, cumulative[-1])
        piece = np.clip(np.searchsorted(cumulative, s, side='right') - 1, 0, len(self.x) - 1)
        u = s - cumulative[piece]
        heading = self.heading[piece]
        curvature = self.curvature[piece]
        straight = curvature == 0.0
        safe = np.where(straight, 1.0, curvature)
        end = heading + curvature * u
        along_x = np.where(straight, u * np.cos(heading), (np.sin(end) - np.sin(heading)) / safe)
        along_y = np.where(straight, u * np.sin(heading), (np.cos(heading) - np.cos(end)) / safe)
        return np.stack([self.x[piece] + along_x, self.y[piece] + along_y], axis=1)


def polygon_turns(vertices: np.ndarray):
    """Return unit edge directions, edge lengths and signed turn angles at every vertex."""
    edges = np.roll(vertices, -1, axis=0) - vertices
    lengths = np.hypot(edges[:, 0], edges[:, 1])
    directions = edges / lengths[:, None]
    incoming = np.roll(directions, 1, axis=0)
    turns = np.arctan2(incoming[:, 0] * directions[:, 1] - incoming[:, 1] * directions[:, 0],
                       np.einsum('ij,ij->i', incoming, directions))
    return directions, lengths, turns


def filleted_polygon(vertices: np.ndarray, radii: np.ndarray) -> Pieces | None:
    """
    Round the corners of a closed polygon with the given radii into straights and arcs.

    Edge ``i`` runs from vertex ``i`` to ``i + 1``; the pieces are: straight on edge 0, arc
    at vertex 1, straight on edge 1, ... arc at vertex 0. None if the fillets of an edge
    overlap.
    """
    directions, lengths, turns = polygon_turns(vertices)
    tangent = radii * np.tan(np.abs(turns) / 2.0)
    straight = lengths - tangent - np.roll(tangent, -1)
    if np.any(straight < -1e-9):
        return None
    pieces = []
    for i in range(len(vertices)):
        heading = math.atan2(directions[i, 1], directions[i, 0])
        begin = vertices[i] + directions[i] * tangent[i]
        pieces.append((begin[0], begin[1], heading, max(0.0, straight[i]), 0.0))
        j = (i + 1) % len(vertices)
        if radii[j] > 0.0 and turns[j] != 0.0:
            end = vertices[j] - directions[i] * tangent[j]
            pieces.append((end[0], end[1], heading, radii[j] * abs(turns[j]),
                           math.copysign(1.0 / radii[j], turns[j])))
    columns = np.array([piece for piece in pieces if piece[3] > 1e-9]).T
    return Pieces(*columns)


def track_from_pieces(name: str, pieces: Pieces, line_width: float) -> Track:
    """Sample pieces at ~5 mm into a Track starting mid-way along the longest straight."""
    straight_lengths = np.where(pieces.curvature == 0.0, pieces.length, 0.0)
    longest = int(np.argmax(straight_lengths))
    total = float(pieces.length.sum())
    count = max(3, round(total / SAMPLE_SPACING))
    start_s = float(pieces.length[:longest].sum() + 0.5 * pieces.length[longest])
    points = pieces.sample(start_s + np.arange(count) * (total / count))
    start = (points[0, 0], points[0, 1], float(pieces.heading[longest]))
    return Track(name, points, line_width, start)


def too_close(points: np.ndarray, spacing: float, clearance: float) -> bool:
    """Tell whether parts of a closed polyline more than 2 clearances apart come closer."""
    count = len(points)
    window = 2.0 * clearance / spacing
    index = np.arange(count)
    chunk = max(1, CHUNK_ELEMENTS // count)
    for first in range(0, count, chunk):
        rows = index[first:first + chunk, None]
        separation = np.abs(rows - index[None, :])
        separation = np.minimum(separation, count - separation)
        d2 = np.sum((points[first:first + chunk, None, :] - points[None, :, :]) ** 2, axis=2)
        if np.any((separation > window) & (d2 < clearance * clearance)):
            return True
    return False


def self_intersects(points: np.ndarray) -> bool:
    """Tell whether two non-adjacent segments of a closed polyline properly cross."""
    a = points
    b = np.roll(points, -1, axis=0)
    count = len(points)
    index = np.arange(count)
    chunk = max(1, CHUNK_ELEMENTS // count)

    def side(p, q, r):
        return ((q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1])
                - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0]))

    for first in range(0, count, chunk):
        pa = a[first:first + chunk, None, :]
        pb = b[first:first + chunk, None, :]
        crossing = ((side(pa, pb, a[None]) * side(pa, pb, b[None]) < 0.0)
                    & (side(a[None], b[None], pa) * side(a[None], b[None], pb) < 0.0))
        gap = np.abs(index[first:first + chunk, None] - index[None, :])
        if np.any(crossing & (np.minimum(gap, count - gap) > 1)):
            return True
    return False
