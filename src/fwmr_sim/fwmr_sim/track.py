"""
Line tracks for the simulator: geometry, procedural generator, built-ins, map_server YAML.

A :class:`Track` is the centreline of a black line on the floor plane ``z = 0`` of the world
frame (REP 103: x east, y north, metres), a closed polyline sampled at about 5 mm, plus the
line width and the robot's start pose. Arc length ``s`` runs from the first centreline
point (the start) in the track direction. Sign convention used everywhere
(:meth:`Track.nearest`, :meth:`Track.cross_track_error`, ``/ground_truth/track_error``):
a point LEFT of the centreline, looking along the track direction, has a POSITIVE lateral
offset.

Rasters follow nav2 map_server: row 0 is the top (largest y) of the image and ``origin`` is
the world position of the lower-left corner of the lower-left pixel, so pixel ``(row,
col)`` of an ``H``-row image covers ``x in origin_x + [col, col + 1] * resolution`` and
``y in origin_y + [H - 1 - row, H - row] * resolution``.

Core module: numpy, OpenCV, PyYAML and Pillow only; no ROS.
"""

from dataclasses import dataclass
from functools import cached_property
import math
from pathlib import Path
import time
from typing import NamedTuple
import warnings

import cv2
from fwmr_sim.builtin_tracks import BUILTIN_TRACK_SPECS, PolygonTrackSpec
import numpy as np
from PIL import Image, UnidentifiedImageError
import yaml

DEFAULT_LINE_WIDTH = 0.025
SAMPLE_SPACING = 0.005
# Track images are decoded whole; beyond this a header is a decompression bomb, not a map.
MAX_IMAGE_PIXELS = 40_000_000
# Pillow's own guard refuses larger images on every decoding path, ours included.
Image.MAX_IMAGE_PIXELS = MAX_IMAGE_PIXELS
MAX_YAML_BYTES = 1 << 20
# Longer names are no paths (PATH_MAX); error messages quote names up to this long.
MAX_PATH_CHARS = 4096
# Seconds a track file may take to load (tracing is linear in the image; this bounds the rest).
LOAD_TIMEOUT_S = 30.0
# Dead ends of the thinned line up to this many half widths long are sharp corners' spurs.
SPUR_RATIO = 5.0
# Lines of a larger half width (px) are thinned at a coarser scale (_coarse_enough).
MAX_THIN_HALF_WIDTH = 16.0
# How far (m) a YAML start pose may be from the nearest line pixel, and how far its yaw
# from the line's tangent.
START_TOLERANCE = 0.05
START_YAW_TOLERANCE = math.radians(60.0)

BUILTIN_TRACKS: dict[str, str] = {
    name: spec.description for name, spec in BUILTIN_TRACK_SPECS.items()}
"""Built-in track names with a one-line description; ``'default'`` is the paper-like map."""

TRACK_KINDS: dict[str, float] = {'mixed': 0.35, 'smooth': 0.0, 'sharp': 1.0}
"""Generator kinds with their default ``corner_sharpness`` (share of sharp corners)."""

_MAX_TURN = math.radians(120.0)
_MIN_EDGE = 0.4
_MIN_START_STRAIGHT = 0.4
_CHECK_SPACING = 0.02
_MAX_ATTEMPTS = 500
_GRID_MARGIN = 1.0
_GRID_MAX_CELLS = 2048
_GRID_MIN_CELL = 0.05
_CHUNK_ELEMENTS = 1 << 20
_RASTER_SHIFT = 4


class TrackError(ValueError):
    """A track could not be built, generated or loaded; the message says why in one line."""


def _wrap_angle(angle):
    """Wrap radians to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class _Segments(NamedTuple):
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


class _SegmentGrid:
    """
    Uniform grid whose cells list every segment that can be nearest to a point in the cell.

    With ``c`` the cell centre, ``h`` the half diagonal, ``e(c, seg)`` the distance from
    ``c`` to the nearer end of a segment, ``L`` the longest segment and ``e*`` the distance
    to the nearest vertex: a point of the cell is at most ``e* + h`` from the line and at
    least ``e(c, seg) - L / 2 - h`` from a segment, so segments with ``e(c, seg) > e* + 2h +
    L / 2`` are never nearest. Vertex distances are one matrix product, so building is fast.
    """

    def __init__(self, segments: _Segments, bounds: tuple[float, float, float, float]):
        xmin, ymin, xmax, ymax = bounds
        cell = max(_GRID_MIN_CELL, math.sqrt((xmax - xmin) * (ymax - ymin) / _GRID_MAX_CELLS))
        self.x0, self.y0, self.inv_cell = xmin, ymin, 1.0 / cell
        self.nx = max(1, math.ceil((xmax - xmin) / cell))
        self.ny = max(1, math.ceil((ymax - ymin) / cell))
        iy, ix = np.divmod(np.arange(self.nx * self.ny), self.nx)
        centres = np.stack([xmin + (ix + 0.5) * cell, ymin + (iy + 0.5) * cell], axis=1)
        ends = np.stack([np.append(segments.ax, segments.ax[-1] + segments.dx[-1]),
                         np.append(segments.ay, segments.ay[-1] + segments.dy[-1])], axis=1)
        longest = math.sqrt(1.0 / float(segments.inv_len2.min()))
        slack = math.sqrt(2.0) * cell + 0.5 * longest + 1e-6
        chunk = max(1, _CHUNK_ELEMENTS // len(ends))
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


@dataclass(frozen=True, eq=False)
class Track:
    """
    A line on the floor: centreline polyline, line width and start pose.

    ``centreline`` is an (N, 2) float64 array in metres, world frame; for a closed track
    (the normal case) the first point is not repeated at the end. It is copied, made
    read-only and cleaned of repeated points on construction, so a Track never changes and
    its derived data (arc lengths, search grid) is computed once, lazily. ``start`` is the
    robot's start pose ``(x, y, yaw)``; ``None`` means the first centreline point heading
    along the track.
    """

    name: str
    centreline: np.ndarray
    line_width: float = DEFAULT_LINE_WIDTH
    start: tuple[float, float, float] | None = None
    closed: bool = True

    def __post_init__(self):
        points = np.array(self.centreline, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 2 or not np.isfinite(points).all():
            raise TrackError(f'track {self.name!r}: centreline must be a finite (N, 2) array')
        keep = np.ones(len(points), dtype=bool)
        keep[1:] = np.any(points[1:] != points[:-1], axis=1)
        points = points[keep]
        if self.closed and len(points) > 1 and np.array_equal(points[0], points[-1]):
            points = points[:-1]
        if len(points) < (3 if self.closed else 2):
            raise TrackError(f'track {self.name!r}: centreline needs at least 3 distinct points')
        points.setflags(write=False)
        object.__setattr__(self, 'centreline', points)
        width = float(self.line_width)
        if not (math.isfinite(width) and width > 0.0):
            raise TrackError(f'track {self.name!r}: line_width must be positive, got {width}')
        object.__setattr__(self, 'line_width', width)
        start = self.start
        if start is None:
            dx, dy = points[1] - points[0]
            start = (points[0, 0], points[0, 1], math.atan2(dy, dx))
        try:
            start = tuple(float(value) for value in start)
        except (TypeError, ValueError):
            start = ()
        if len(start) != 3 or not all(math.isfinite(value) for value in start):
            raise TrackError(f'track {self.name!r}: start must be finite (x, y, yaw)')
        object.__setattr__(self, 'start', (start[0], start[1], _wrap_angle(start[2])))

    def __repr__(self) -> str:
        return (f'Track(name={self.name!r}, points={len(self.centreline)}, '
                f'length={self.length:.3f}, line_width={self.line_width}, '
                f'start={self.start}, closed={self.closed})')

    @cached_property
    def _segments(self) -> _Segments:
        a = self.centreline
        b = np.roll(a, -1, axis=0) if self.closed else a[1:]
        a = a[:len(b)]
        d = b - a
        return _Segments(a[:, 0].copy(), a[:, 1].copy(), d[:, 0].copy(), d[:, 1].copy(),
                         1.0 / np.einsum('ij,ij->i', d, d))

    @cached_property
    def _segment_lengths(self) -> np.ndarray:
        return 1.0 / np.sqrt(self._segments.inv_len2)

    @cached_property
    def _segment_yaws(self) -> np.ndarray:
        return np.arctan2(self._segments.dy, self._segments.dx)

    @cached_property
    def _cumulative(self) -> np.ndarray:
        """Arc length at the start of every segment, then the total length."""
        return np.concatenate([[0.0], np.cumsum(self._segment_lengths)])

    @cached_property
    def _grid(self) -> _SegmentGrid:
        return _SegmentGrid(self._segments, self.bounds(_GRID_MARGIN))

    @property
    def length(self) -> float:
        """Length of the line in metres (including the closing segment of a closed track)."""
        return float(self._cumulative[-1])

    def _wrap_s(self, s):
        if self.closed:
            return np.mod(s, self.length)
        return np.clip(s, 0.0, self.length)

    def pose_at(self, s):
        """
        Return ``(x, y, yaw)`` of the centreline at arc length ``s`` (metres).

        ``s`` wraps around a closed track (clamped on an open one); yaw is the direction of
        the segment holding the point. Scalars give floats, arrays give arrays.
        """
        s = self._wrap_s(np.asarray(s, dtype=np.float64))
        segment = np.clip(np.searchsorted(self._cumulative, s, side='right') - 1,
                          0, len(self._segment_lengths) - 1)
        t = (s - self._cumulative[segment]) / self._segment_lengths[segment]
        seg = self._segments
        x = seg.ax[segment] + t * seg.dx[segment]
        y = seg.ay[segment] + t * seg.dy[segment]
        yaw = self._segment_yaws[segment]
        if np.ndim(s) == 0:
            return float(x), float(y), float(yaw)
        return x, y, yaw

    def _locate(self, x, y):
        """Return (segment index, t, signed lateral offset) of the nearest centreline point."""
        if np.ndim(x) == 0 and np.ndim(y) == 0:
            return self._locate_point(float(x), float(y))
        return self._locate_many(*np.broadcast_arrays(np.asarray(x, dtype=np.float64),
                                                      np.asarray(y, dtype=np.float64)))

    def _locate_point(self, x: float, y: float):
        grid = self._grid
        cells = grid.cell_range(x, y)
        if cells is None:
            segment, t, lateral = self._locate_many(np.array([x]), np.array([y]), False)
            return int(segment[0]), float(t[0]), float(lateral[0])
        first, last = cells
        ax, ay, dx, dy, inv_len2 = grid.packed[:, first:last]
        rx = x - ax
        ry = y - ay
        t = rx * dx
        t += ry * dy
        t *= inv_len2
        np.clip(t, 0.0, 1.0, out=t)
        ex = rx - t * dx
        ey = ry - t * dy
        ex *= ex
        ey *= ey
        ex += ey
        best = int(ex.argmin())
        cross = float(dx[best] * ry[best] - dy[best] * rx[best])
        return (int(grid.members[first + best]), float(t[best]),
                math.copysign(math.sqrt(float(ex[best])), cross))

    def _locate_many(self, x: np.ndarray, y: np.ndarray, use_grid: bool = True):
        """Vectorized :meth:`_locate`: grid cell by grid cell, brute force off the grid."""
        flat_x, flat_y = x.ravel(), y.ravel()
        segment = np.empty(flat_x.shape, dtype=np.intp)
        cells = self._grid.cells_of(flat_x, flat_y) if use_grid else np.full(flat_x.shape, -1)
        order = np.argsort(cells, kind='stable')
        sorted_cells = cells[order]
        unique, begins = np.unique(sorted_cells, return_index=True)
        ends = np.append(begins[1:], len(order))
        for cell, begin, end in zip(unique.tolist(), begins.tolist(), ends.tolist()):
            query = order[begin:end]
            if cell < 0:
                segment[query] = self._nearest_segments(self._segments, flat_x[query],
                                                        flat_y[query])
            else:
                first, last = self._grid.offsets[cell], self._grid.offsets[cell + 1]
                candidates = _Segments(*self._grid.packed[:, first:last])
                best = self._nearest_segments(candidates, flat_x[query], flat_y[query])
                segment[query] = self._grid.members[first + best]
        chosen = _Segments(*(array[segment] for array in self._segments))
        with np.errstate(invalid='ignore'):  # infinite queries give infinite offsets
            t, d2 = chosen.project(flat_x, flat_y)
            cross = chosen.dx * (flat_y - chosen.ay) - chosen.dy * (flat_x - chosen.ax)
        lateral = np.copysign(np.sqrt(d2), cross)
        return segment.reshape(x.shape), t.reshape(x.shape), lateral.reshape(x.shape)

    @staticmethod
    def _nearest_segments(segments: _Segments, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Index into ``segments`` of the segment nearest to each point (chunked brute force)."""
        result = np.empty(x.shape, dtype=np.intp)
        chunk = max(1, _CHUNK_ELEMENTS // len(segments.ax))
        for first in range(0, len(x), chunk):
            _, d2 = segments.project(x[first:first + chunk, None], y[first:first + chunk, None])
            result[first:first + chunk] = d2.argmin(axis=1)
        return result

    def nearest(self, x, y):
        """
        Return ``(s, lateral)`` of the centreline point nearest to (x, y).

        ``s`` is its arc length, ``lateral`` the signed distance to it, positive when
        (x, y) is left of the line looking along the track direction.

        Exact (point-to-segment). Queries use a bucket grid over the track's bounds plus
        1 m, built on first use (about 50 ms): a scalar query costs about 15 us, arrays are
        answered cell by cell, points off the grid by a search over all segments.
        """
        segment, t, lateral = self._locate(x, y)
        s = self._cumulative[segment] + t * self._segment_lengths[segment]
        s = self._wrap_s(s)
        if np.ndim(segment) == 0:
            return float(s), lateral
        return s, lateral

    def cross_track_error(self, x, y, yaw=None):
        """
        Return the signed distance (m) from (x, y) to the centreline.

        Positive when the point is LEFT of the line. With ``yaw=None`` left means left of
        the track direction; with the robot's yaw, left of the robot's heading (the sign
        flips where the robot faces against the track direction), so a positive error
        always means the line lies to the robot's right, the same sign as ``/line_error``.
        """
        segment, _, lateral = self._locate(x, y)
        if yaw is None:
            return lateral
        against = np.cos(np.asarray(yaw) - self._segment_yaws[segment]) < 0.0
        result = np.where(against, -lateral, lateral)
        return float(result) if np.ndim(result) == 0 else result

    def progress(self, x, y):
        """Return the arc length (m, in [0, length)) of the centreline point nearest (x, y)."""
        return self.nearest(x, y)[0]

    def reversed(self) -> 'Track':  # noqa: A003 (the contract's name)
        """
        Return the same line driven the other way (clockwise <-> counter-clockwise).

        The first point and the start position stay; the start yaw turns by pi and arc
        length ``s`` of this track is ``length - s`` of the reversed one. The name gains or
        loses a ``reversed:`` prefix.
        """
        if self.closed:
            points = np.roll(self.centreline[::-1], 1, axis=0)
        else:
            points = self.centreline[::-1]
        prefix = 'reversed:'
        name = self.name[len(prefix):] if self.name.startswith(prefix) else prefix + self.name
        x, y, yaw = self.start
        return Track(name, points, self.line_width, (x, y, yaw + math.pi), self.closed)

    def bounds(self, margin: float = 0.0) -> tuple[float, float, float, float]:
        """Return ``(xmin, ymin, xmax, ymax)`` of the painted line grown by ``margin`` m."""
        grow = 0.5 * self.line_width + margin
        low = self.centreline.min(axis=0) - grow
        high = self.centreline.max(axis=0) + grow
        return float(low[0]), float(low[1]), float(high[0]), float(high[1])

    def rasterize(self, resolution: float = SAMPLE_SPACING, margin: float = 0.25,
                  floor_value: int = 255, line_value: int = 0,
                  antialias: bool = False) -> tuple[np.ndarray, tuple[float, float]]:
        """
        Paint the line into a grey floor image; return ``(image, (origin_x, origin_y))``.

        ``image`` is (H, W) uint8 in map_server orientation (see the module docstring)
        covering :meth:`bounds` ``(margin)`` at ``resolution`` m/px. The line is exact:
        with ``antialias=False`` (default) a pixel is ``line_value`` when its centre is
        within ``line_width / 2`` of the centreline (the same geometry as :meth:`nearest`)
        and ``floor_value`` otherwise, so ``image == line_value`` is the line mask; with
        ``antialias=True`` edge pixels blend the two by their approximate coverage
        (``line_width / 2 - distance + 0.5 px``, clipped to [0, 1]).
        """
        if not (math.isfinite(resolution) and resolution > 0.0):
            raise TrackError(f'track {self.name!r}: resolution must be positive')
        xmin, ymin, xmax, ymax = self.bounds(margin)
        # The epsilon keeps an exact multiple (3.025 m at 5 mm) from gaining a pixel.
        width = max(1, math.ceil((xmax - xmin) / resolution - 1e-9))
        height = max(1, math.ceil((ymax - ymin) / resolution - 1e-9))
        if width * height > MAX_IMAGE_PIXELS:
            raise TrackError(
                f'track {self.name!r}: a {width}x{height} px raster at {resolution} m/px is '
                f'over the {MAX_IMAGE_PIXELS // 1_000_000} megapixel limit')
        image = np.full((height, width), floor_value, dtype=np.uint8)
        # cv2's thick lines are only roughly as wide as asked; they just mark the band of
        # pixels whose exact distance to the centreline is then computed.
        half_width = 0.5 * self.line_width / resolution
        band = np.zeros((height, width), dtype=np.uint8)
        cols = (self.centreline[:, 0] - xmin) / resolution - 0.5
        rows = height - 0.5 - (self.centreline[:, 1] - ymin) / resolution
        vertices = np.round(np.stack([cols, rows], axis=1) * (1 << _RASTER_SHIFT))
        cv2.polylines(band, [vertices.astype(np.int32)], self.closed, 1,
                      thickness=2 * math.ceil(half_width) + 3, lineType=cv2.LINE_8,
                      shift=_RASTER_SHIFT)
        band_rows, band_cols = np.nonzero(band)
        _, _, lateral = self._locate_many(xmin + (band_cols + 0.5) * resolution,
                                          ymin + (height - band_rows - 0.5) * resolution)
        distance = np.abs(lateral) / resolution
        if antialias:
            coverage = np.clip(half_width - distance + 0.5, 0.0, 1.0)
            shade = floor_value + coverage * (float(line_value) - floor_value)
            image[band_rows, band_cols] = np.rint(shade).astype(np.uint8)
        else:
            inside = distance <= half_width
            image[band_rows[inside], band_cols[inside]] = line_value
        return image, (xmin, ymin)


# --- tracks made of straights and circular arcs -------------------------------------------

class _Pieces(NamedTuple):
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


def _polygon_turns(vertices: np.ndarray):
    """Return unit edge directions, edge lengths and signed turn angles at every vertex."""
    edges = np.roll(vertices, -1, axis=0) - vertices
    lengths = np.hypot(edges[:, 0], edges[:, 1])
    directions = edges / lengths[:, None]
    incoming = np.roll(directions, 1, axis=0)
    turns = np.arctan2(incoming[:, 0] * directions[:, 1] - incoming[:, 1] * directions[:, 0],
                       np.einsum('ij,ij->i', incoming, directions))
    return directions, lengths, turns


def _filleted_polygon(vertices: np.ndarray, radii: np.ndarray) -> _Pieces | None:
    """
    Round the corners of a closed polygon with the given radii into straights and arcs.

    Edge ``i`` runs from vertex ``i`` to ``i + 1``; the pieces are: straight on edge 0, arc
    at vertex 1, straight on edge 1, ... arc at vertex 0. None if the fillets of an edge
    overlap.
    """
    directions, lengths, turns = _polygon_turns(vertices)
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
    return _Pieces(*columns)


def _track_from_pieces(name: str, pieces: _Pieces, line_width: float) -> Track:
    """Sample pieces at ~5 mm into a Track starting mid-way along the longest straight."""
    straight_lengths = np.where(pieces.curvature == 0.0, pieces.length, 0.0)
    longest = int(np.argmax(straight_lengths))
    total = float(pieces.length.sum())
    count = max(3, round(total / SAMPLE_SPACING))
    start_s = float(pieces.length[:longest].sum() + 0.5 * pieces.length[longest])
    points = pieces.sample(start_s + np.arange(count) * (total / count))
    start = (points[0, 0], points[0, 1], float(pieces.heading[longest]))
    return Track(name, points, line_width, start)


def _too_close(points: np.ndarray, spacing: float, clearance: float) -> bool:
    """Tell whether parts of a closed polyline more than 2 clearances apart come closer."""
    count = len(points)
    window = 2.0 * clearance / spacing
    index = np.arange(count)
    chunk = max(1, _CHUNK_ELEMENTS // count)
    for first in range(0, count, chunk):
        rows = index[first:first + chunk, None]
        separation = np.abs(rows - index[None, :])
        separation = np.minimum(separation, count - separation)
        d2 = np.sum((points[first:first + chunk, None, :] - points[None, :, :]) ** 2, axis=2)
        if np.any((separation > window) & (d2 < clearance * clearance)):
            return True
    return False


def _self_intersects(points: np.ndarray) -> bool:
    """Tell whether two non-adjacent segments of a closed polyline properly cross."""
    a = points
    b = np.roll(points, -1, axis=0)
    count = len(points)
    index = np.arange(count)
    chunk = max(1, _CHUNK_ELEMENTS // count)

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


def _star_polygon(rng: np.random.Generator, size: tuple[float, float]) -> np.ndarray:
    """Return a random counter-clockwise star-shaped (hence simple) polygon in the box."""
    count = int(rng.integers(6, 11))
    step = 2.0 * math.pi / count
    angles = np.arange(count) * step + rng.uniform(-0.3, 0.3, count) * step
    cos, sin = np.cos(angles), np.sin(angles)
    with np.errstate(divide='ignore'):
        reach = np.minimum(0.5 * size[0] / np.abs(cos), 0.5 * size[1] / np.abs(sin))
    radius = reach * rng.uniform(0.4, 1.0, count)
    return np.stack([radius * cos, radius * sin], axis=1)


def _corner_radii(rng: np.random.Generator, vertices: np.ndarray, sharpness: float,
                  min_radius: float, size: tuple[float, float]):
    """Draw sharp (min_radius) or smooth fillet radii; None if the polygon is unusable."""
    _, lengths, turns = _polygon_turns(vertices)
    if lengths.min() < _MIN_EDGE or np.abs(turns).max() > _MAX_TURN:
        return None
    sharp = rng.uniform(size=len(vertices)) < sharpness
    smooth_low = max(0.2, 2.0 * min_radius)
    smooth = rng.uniform(smooth_low, max(smooth_low, 0.2 * min(size)), len(vertices))
    with np.errstate(divide='ignore'):
        room = 0.5 * np.minimum(lengths, np.roll(lengths, 1)) / np.tan(np.abs(turns) / 2.0)
    smooth = np.minimum(smooth, 0.9 * room)
    if np.any(~sharp & (smooth < smooth_low)):
        return None
    return np.where(sharp, min_radius, smooth), sharp, turns


def generate_track(seed: int, *, kind: str = 'mixed', size: tuple[float, float] = (4.0, 3.0),
                   line_width: float = DEFAULT_LINE_WIDTH, min_radius: float = 0.05,
                   corner_sharpness: float | None = None, clearance: float = 0.3) -> Track:
    """
    Generate a closed, counter-clockwise track from a seed; the same seed gives the same track.

    A random star-shaped polygon inside ``size`` (x, y extent in m, centred on the origin)
    gets its corners rounded: sharp ones with ``min_radius``, smooth ones with 0.2 m up to a
    fifth of the smaller size; concave corners make S-bends and turns both ways. Each corner
    turns at most 120 deg. ``kind`` is ``'mixed'`` (default; at least one sharp corner of
    75 deg or more and at least one right turn), ``'smooth'`` or ``'sharp'``, and sets the
    default ``corner_sharpness`` (probability that a corner is sharp). Candidates whose line
    crosses itself, or comes within ``clearance`` m of a part more than ``2 * clearance``
    away along it, are rejected and redrawn from the same random stream, deterministically.
    Sampled at 5 mm; starts mid-way along the longest straight. Named ``'seed:N'``.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise TrackError(f'track seed must be a non-negative integer, got {seed!r}')
    if kind not in TRACK_KINDS:
        raise TrackError(f'unknown track kind {kind!r}; choose one of {", ".join(TRACK_KINDS)}')
    sharpness = TRACK_KINDS[kind] if corner_sharpness is None else float(corner_sharpness)
    size = (float(size[0]), float(size[1]))
    checks = {
        'corner_sharpness in [0, 1]': 0.0 <= sharpness <= 1.0,
        'size of at least 1 m each way': min(size) >= 1.0 and math.isfinite(sum(size)),
        'min_radius in [0, 0.5] m': 0.0 <= min_radius <= 0.5,
        'clearance in [0, 1] m': 0.0 <= clearance <= 1.0,
        'line_width in (0, 0.2] m': 0.0 < line_width <= 0.2,
    }
    for requirement, good in checks.items():
        if not good:
            raise TrackError(f'generate_track: need {requirement}')
    rng = np.random.default_rng(int(seed))
    for _ in range(_MAX_ATTEMPTS):
        vertices = _star_polygon(rng, size)
        corners = _corner_radii(rng, vertices, sharpness, min_radius, size)
        if corners is None:
            continue
        radii, sharp, turns = corners
        if kind == 'mixed' and not (np.any(sharp & (np.abs(turns) >= math.radians(75.0)))
                                    and np.any(turns < -math.radians(20.0))):
            continue
        pieces = _filleted_polygon(vertices, radii)
        if pieces is None or np.max(np.where(pieces.curvature == 0.0, pieces.length, 0.0)) \
                < _MIN_START_STRAIGHT:
            continue
        coarse = pieces.sample(np.arange(0.0, pieces.length.sum(), _CHECK_SPACING))
        if _self_intersects(coarse) or _too_close(coarse, _CHECK_SPACING, clearance):
            continue
        return _track_from_pieces(f'seed:{seed}', pieces, line_width)
    raise TrackError(f'generate_track: no valid {kind} track for seed {seed} in '
                     f'{_MAX_ATTEMPTS} attempts; relax size, clearance or min_radius')


def builtin_track(name: str, line_width: float = DEFAULT_LINE_WIDTH) -> Track:
    """Return the built-in track ``name`` (see :data:`BUILTIN_TRACKS`)."""
    spec: PolygonTrackSpec | None = BUILTIN_TRACK_SPECS.get(name)
    if spec is None:
        raise TrackError(f'unknown built-in track {name!r}; built-ins: '
                         f'{", ".join(BUILTIN_TRACKS)}')
    pieces = _filleted_polygon(np.array(spec.vertices, dtype=np.float64),
                               np.array(spec.radii, dtype=np.float64))
    return _track_from_pieces(name, pieces, line_width)


def track_spec_file(spec: str) -> Path | None:
    """Return the track YAML path a track spec names; None for built-ins and ``seed:N``."""
    spec = str(spec).strip()
    while spec.startswith('reversed:'):
        spec = spec.removeprefix('reversed:').strip()
    if spec in BUILTIN_TRACK_SPECS or spec.startswith('seed:'):
        return None
    if spec.endswith(('.yaml', '.yml')) or '/' in spec:
        return Path(spec)
    try:
        return Path(spec) if Path(spec).exists() else None
    except OSError:  # a name too long for the file system
        return None


def resolve_track(spec: str, *, confined: bool = False,
                  timeout_s: float = LOAD_TIMEOUT_S) -> Track:
    """
    Return the track a command-line or parameter string names.

    ``'default'`` or another built-in name, ``'seed:N'`` (``generate_track(N)``), or a path
    to a track YAML file; a ``'reversed:'`` prefix on any of them gives the reversed track.
    ``confined`` and ``timeout_s`` are those of :func:`load_track_yaml`.
    """
    spec = str(spec).strip()
    if len(spec) > MAX_PATH_CHARS:
        raise TrackError(f'track spec of {len(spec)} characters: longer than a path can be '
                         f'({MAX_PATH_CHARS})')
    prefix = 'reversed:'
    if spec.startswith(prefix):
        return resolve_track(spec[len(prefix):], confined=confined,
                             timeout_s=timeout_s).reversed()
    if spec in BUILTIN_TRACK_SPECS:
        return builtin_track(spec)
    if spec.startswith('seed:'):
        text = spec[len('seed:'):].strip()
        if not (text.isascii() and text.isdigit()):
            raise TrackError(f'bad track spec {spec!r}: seed:N needs a non-negative integer N')
        return generate_track(int(text))
    path = track_spec_file(spec)
    if path is not None:
        return load_track_yaml(path, confined=confined, timeout_s=timeout_s)
    raise TrackError(f'unknown track {spec!r}: give a built-in name '
                     f'({", ".join(BUILTIN_TRACKS)}), seed:N or a track YAML path, '
                     'optionally prefixed with reversed:')


# --- floor appearance ---------------------------------------------------------------------

def randomize_floor(raster: np.ndarray, line_mask: np.ndarray, rng: np.random.Generator,
                    brightness: float = 0.2, noise: float = 0.05,
                    line_shade: float = 0.25) -> np.ndarray:
    """
    Return a copy of a floor raster with randomized appearance, for robustness training.

    The floor (pixels outside ``line_mask``) is scaled by a gain drawn from ``1 +/-
    brightness``; the line is lightened by up to ``line_shade * 255`` grey levels; texture
    noise (blotches of about 32 px plus per-pixel grain) of standard deviation about
    ``noise * 255`` covers both. ``raster`` is (H, W) or (H, W, C) uint8, ``line_mask`` an
    (H, W) bool array; all zeros give back the raster unchanged. Draws from ``rng`` only.
    """
    line_mask = np.asarray(line_mask, dtype=bool)
    if raster.dtype != np.uint8 or raster.shape[:2] != line_mask.shape:
        raise ValueError('randomize_floor needs a uint8 raster and an (H, W) mask of its size')
    if not (0.0 <= brightness < 1.0 and noise >= 0.0 and 0.0 <= line_shade <= 1.0):
        raise ValueError('randomize_floor needs brightness in [0, 1), noise >= 0, '
                         'line_shade in [0, 1]')
    height, width = line_mask.shape
    gain = 1.0 + rng.uniform(-brightness, brightness)
    shade = 255.0 * rng.uniform(0.0, line_shade)
    coarse = rng.normal(size=(height // 32 + 2, width // 32 + 2)).astype(np.float32)
    texture = cv2.resize(coarse, (width, height), interpolation=cv2.INTER_CUBIC)
    texture += rng.normal(size=(height, width)).astype(np.float32)
    texture *= np.float32(255.0 * noise / math.sqrt(2.0))
    offset = np.where(line_mask, np.float32(shade), np.float32(0.0)) + texture
    scale = np.where(line_mask, np.float32(1.0), np.float32(gain))
    if raster.ndim == 3:
        offset, scale = offset[..., None], scale[..., None]
    result = raster.astype(np.float32) * scale + offset
    return np.clip(np.rint(result), 0, 255).astype(np.uint8)


# --- map_server YAML ----------------------------------------------------------------------

class _MapYaml(NamedTuple):
    image: Path
    resolution: float
    origin: tuple[float, float, float]
    negate: bool
    occupied_thresh: float
    start: tuple[float, float, float]
    line_width: float | None


def _short(value) -> str:
    """Describe a YAML value in about 40 characters, in time bounded whatever its size."""
    scalars = (bool, int, float, type(None))
    if isinstance(value, (str, bytes)):
        text = repr(value[:40])
    elif isinstance(value, scalars) or (
            isinstance(value, list) and len(value) <= 4
            and all(isinstance(item, scalars) for item in value)):
        text = repr(value)
    elif isinstance(value, (list, dict, set)):
        return f'a {type(value).__name__} of {len(value)} item(s)'
    else:
        return f'a {type(value).__name__}'
    return text if len(text) <= 40 else text[:37] + '...'


class _TrackYamlLoader(yaml.SafeLoader):
    """
    PyYAML's safe loader without aliases.

    An alias (``*name``) repeats a node without copying it, so half a kilobyte of nested
    aliases stands for billions of values: anything that walks them (a check, a repr) runs
    for minutes. A track file has no use for them.
    """

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            raise yaml.composer.ComposerError(
                None, None, 'aliases (*name) are not allowed in a track file',
                self.peek_event().start_mark)
        return super().compose_node(parent, index)


def _is_number(value) -> bool:
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:  # an integer beyond any float
        return False


def _read_map_yaml(path: Path, confined: bool) -> _MapYaml:
    """Read and check a track YAML file (no image access yet)."""
    def fail(problem: str):
        raise TrackError(f'track file {path}: {problem}')

    try:
        if not path.exists():
            fail('not found')
        if not path.is_file():
            fail('is not a file')
        size = path.stat().st_size
        if size > MAX_YAML_BYTES:
            fail(f'is {size} bytes, more than a track YAML ({MAX_YAML_BYTES} at most)')
        text = path.read_bytes()
    except OSError as error:
        fail(f'cannot be read ({error.strerror})')
    try:
        document = yaml.load(text, Loader=_TrackYamlLoader)
    except (yaml.YAMLError, ValueError, RecursionError) as error:
        # ValueError: an integer of more digits than Python converts; RecursionError: lists
        # nested thousands deep.
        mark = getattr(error, 'problem_mark', None)
        where = f' at line {mark.line + 1}' if mark is not None else ''
        problem = ('nested too deeply' if isinstance(error, RecursionError) else
                   ' '.join(str(getattr(error, 'problem', None) or error).split()))
        fail(f'not valid YAML{where}: {problem[:200]}')
    if not isinstance(document, dict):
        fail(f'expected a mapping with keys image, resolution, origin, start; '
             f'got {type(document).__name__}')
    missing = [key for key in ('image', 'resolution', 'origin', 'start') if key not in document]
    if missing:
        fail(f'missing key(s) {", ".join(missing)}')

    def number(key: str, low: float, high: float, default=None) -> float:
        value = document.get(key, default)
        if not _is_number(value) or not low <= value <= high:
            fail(f'{key} must be a number in [{low}, {high}], got {_short(value)}')
        return float(value)

    def pose(key: str, lengths: tuple[int, ...]) -> tuple[float, float, float]:
        value = document[key]
        if not (isinstance(value, list) and len(value) in lengths
                and all(_is_number(item) for item in value)):
            fail(f'{key} must be a list [x, y, yaw] of numbers, got {_short(value)}')
        return tuple(float(item) for item in value) + (0.0,) * (3 - len(value))

    image = document['image']
    if not isinstance(image, str) or not image.strip() or len(image) > MAX_PATH_CHARS:
        fail(f'image must be a file name, got {_short(image)}')
    if confined and not _confined(Path(image), path.parent):
        fail(f'image {_short(image)} refused: a track set at run time must name an image '
             "inside its YAML's folder")
    resolution = number('resolution', 1e-4, 1.0)
    negate = document.get('negate', 0)
    if negate not in (0, 1):
        fail(f'negate must be 0 or 1, got {_short(negate)}')
    occupied = number('occupied_thresh', 0.0, 1.0, 0.65)
    free = number('free_thresh', 0.0, 1.0, 0.25)
    if free > occupied:
        fail(f'free_thresh {free} is above occupied_thresh {occupied}')
    mode = document.get('mode', 'trinary')
    if mode not in ('trinary', 'scale'):
        fail(f'mode must be trinary or scale (dark pixels are the line), got {_short(mode)}')
    line_width = None
    if document.get('line_width') is not None:
        line_width = number('line_width', 1e-4, 1.0)
    return _MapYaml(image=(path.parent / image).resolve(), resolution=resolution,
                    origin=pose('origin', (2, 3)), negate=bool(negate),
                    occupied_thresh=occupied, start=pose('start', (3,)),
                    line_width=line_width)


def _read_map_image(path: Path, image_path: Path) -> np.ndarray:
    """Return the map image as grey levels (channels averaged, as map_server does)."""
    def fail(problem: str):
        raise TrackError(f'track file {path}: image {image_path.name!r} {problem}')

    try:
        found = image_path.is_file()
    except OSError:  # a name too long for the file system
        found = False
    if not found:
        fail(f'not found (looked for {image_path})')
    too_large = f'is too large for a track (over {MAX_IMAGE_PIXELS // 1_000_000} megapixels)'
    try:
        with warnings.catch_warnings():
            # Pillow warns from MAX_IMAGE_PIXELS and refuses from twice that; we refuse.
            warnings.simplefilter('ignore', Image.DecompressionBombWarning)
            with Image.open(image_path) as image:
                width, height = image.size
                if width * height > MAX_IMAGE_PIXELS:
                    fail(f'{too_large}: its header says {width}x{height} px')
                if image.mode in ('L', '1'):
                    return np.asarray(image.convert('L'))
                return np.asarray(image.convert('RGB'), dtype=np.float32).mean(axis=2)
    except Image.DecompressionBombError:
        fail(too_large)
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError) as error:
        fail(f'cannot be read as an image ({error})')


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


class _Deadline:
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


def _thin(mask: np.ndarray, deadline: _Deadline) -> np.ndarray:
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


def _prune_ends(skeleton: np.ndarray, deadline: _Deadline) -> tuple[np.ndarray, list]:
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


def _trace_loop(skeleton: np.ndarray, first: tuple[int, int], heading: tuple[float, float],
                deadline: _Deadline) -> list[tuple[int, int]] | None:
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


def _smooth_loop(points: np.ndarray, sigma: float = 1.5) -> np.ndarray:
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


def _coarse_enough(piece: np.ndarray, pad: int) -> tuple[np.ndarray, int, np.ndarray]:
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


def _confined(path: Path, folder: Path) -> bool:
    """Tell whether ``path`` is relative, has no ``..`` and stays in ``folder``, links followed."""
    return (not path.is_absolute() and '..' not in path.parts
            and (folder / path).resolve().is_relative_to(folder.resolve()))


def _start_pixel(mask: np.ndarray, row: float, col: float,
                 reach: float) -> tuple[tuple[int, int] | None, float]:
    """
    Return the line pixel nearest (row, col) within ``reach`` px (None if none), its distance.

    Only that window is looked at: the mask may have tens of millions of pixels.
    """
    height, width = mask.shape
    top, left = max(0, math.floor(row - reach)), max(0, math.floor(col - reach))
    bottom, right = min(height, math.ceil(row + reach) + 1), min(width, math.ceil(col + reach) + 1)
    if top >= bottom or left >= right:
        return None, math.inf
    rows, cols = np.nonzero(mask[top:bottom, left:right])
    if not rows.size:
        return None, math.inf
    distances = np.hypot(rows + top - row, cols + left - col)
    nearest = int(np.argmin(distances))
    return (int(rows[nearest]) + top, int(cols[nearest]) + left), float(distances[nearest])


def load_track_yaml(path, *, confined: bool = False,
                    timeout_s: float = LOAD_TIMEOUT_S) -> Track:
    """
    Load a track from a nav2 map_server YAML file plus our ``start`` (and ``line_width``).

    Keys: ``image`` (relative to the YAML's folder; absolute paths and ``..`` are allowed
    unless ``confined``), ``resolution`` m/px, ``origin`` [x, y, yaw] of the lower-left
    pixel, optional ``negate`` (0), ``occupied_thresh`` (0.65), ``free_thresh`` (0.25),
    ``mode`` (trinary or scale), ``start: [x, y, yaw]`` on the line and optional
    ``line_width`` (default: dark area / line length). As in map_server, a pixel's occupancy
    is ``(255 - v) / 255`` (``v / 255`` with negate; colour channels averaged) and the line
    is every pixel with occupancy above ``occupied_thresh``. The line piece nearest the start
    must enclose exactly one area of floor; it is thinned to a skeleton (Zhang-Suen; the line
    should be 3 px wide or more; one over 32 px wide is thinned at a coarser scale), dead
    ends no longer than a few times the line's half width there (what thinning leaves at
    sharp corners) are dropped and longer ones refused, and the loop is traced from the
    point nearest ``start`` in the direction of its yaw, smoothed and resampled at 5 mm.
    ``confined``: the YAML path must be relative and inside the working directory, and the
    image inside the YAML's folder (links followed), for a path an untrusted peer names.
    Loading takes at most about ``timeout_s``. Every problem raises :class:`TrackError`
    naming the file, before the image is decoded where possible.
    """
    if len(str(path)) > MAX_PATH_CHARS:
        raise TrackError(f'track file path of {len(str(path))} characters: longer than a path '
                         f'can be ({MAX_PATH_CHARS})')
    path = Path(path)
    if confined and not _confined(path, Path.cwd()):
        raise TrackError(f'track file {path}: refused, a track set at run time must be a '
                         "relative path inside the simulator's working directory")
    deadline = _Deadline(path, timeout_s)
    meta = _read_map_yaml(path, confined)

    def fail(problem: str):
        raise TrackError(f'track file {path}: {problem}')

    grey = _read_map_image(path, meta.image)
    height, width = grey.shape
    if meta.negate:
        mask = grey > 255.0 * meta.occupied_thresh
    else:
        mask = grey < 255.0 * (1.0 - meta.occupied_thresh)
    del grey
    if not mask.any():
        fail(f'no line in {meta.image.name}: no pixel is darker than occupied_thresh '
             f'{meta.occupied_thresh}')
    res = meta.resolution
    origin_x, origin_y, origin_yaw = meta.origin
    cos_o, sin_o = math.cos(origin_yaw), math.sin(origin_yaw)
    start_x, start_y, start_yaw = meta.start
    local_x = cos_o * (start_x - origin_x) + sin_o * (start_y - origin_y)
    local_y = -sin_o * (start_x - origin_x) + cos_o * (start_y - origin_y)
    start_col = local_x / res - 0.5
    start_row = height - 0.5 - local_y / res
    nearest, distance = _start_pixel(mask, start_row, start_col, START_TOLERANCE / res + 1.0)
    if distance * res > START_TOLERANCE:
        how_far = f'{distance * res:.3f} m' if nearest else f'more than {START_TOLERANCE} m'
        fail(f'start ({start_x}, {start_y}) is {how_far} from the nearest line pixel '
             f'(at most {START_TOLERANCE} m allowed)')

    _, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8),
                                                           connectivity=8)
    del mask
    label = labels[nearest]
    left, top, box_width, box_height, area = stats[label]
    pad = 2
    piece = np.pad(labels[top:top + box_height, left:left + box_width] == label, pad)
    del labels
    # The floor areas the line encloses (4-connected: the dual of the line's 8-connectivity).
    floor_parts, _ = cv2.connectedComponents((~piece).astype(np.uint8), connectivity=4)
    enclosed = floor_parts - 2
    if enclosed < 1:
        fail('the line does not form a closed loop (it encloses no floor)')
    if enclosed > 1:
        fail(f'the line branches or crosses itself (it encloses {enclosed} separate areas of '
             'floor); a track must be one closed line')
    piece, scale, half_width = _coarse_enough(piece, pad)
    skeleton, branches = _prune_ends(_thin(piece, deadline), deadline)
    if not skeleton.any():
        fail('the line does not form a closed loop')
    for length, roots in branches:
        # Thinning leaves a spur toward every sharp outer corner, as long as the line's half
        # width there divided by sin(corner angle / 2): down to a corner of 23 degrees it is
        # at most SPUR_RATIO half widths. Longer dead ends are branches of the line.
        if length > SPUR_RATIO * float(half_width[roots].max()) + 1.0:
            fail(f'the line branches or crosses itself (a dead end {length * scale * res:.3f} '
                 'm long); a track must be one closed line')
    skeleton_rows, skeleton_cols = np.nonzero(skeleton)
    piece_row = (start_row - top - (scale - 1) / 2.0) / scale + pad
    piece_col = (start_col - left - (scale - 1) / 2.0) / scale + pad
    first = int(np.argmin(np.hypot(skeleton_rows - piece_row, skeleton_cols - piece_col)))
    yaw_in_image = start_yaw - origin_yaw
    loop = _trace_loop(skeleton, (int(skeleton_rows[first]), int(skeleton_cols[first])),
                       (-math.sin(yaw_in_image), math.cos(yaw_in_image)), deadline)
    if loop is None:
        fail('the line does not form a closed loop')
    off_loop = np.ones(skeleton.shape, dtype=np.uint8)
    off_loop[tuple(np.array(loop).T)] = 0
    distance = cv2.distanceTransform(off_loop, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    if np.any(skeleton & (distance > 1.5)):
        fail('the line branches or crosses itself (the skeleton has pixels off the traced '
             'loop); a track must be one closed line')

    # Back to the image's pixels: a coarse pixel's centre is the middle of the ones it covers.
    rows, cols = (np.array(loop, dtype=np.float64).T - pad) * scale + (scale - 1) / 2.0
    pixel_x = (cols + left + 0.5) * res
    pixel_y = (height - (rows + top) - 0.5) * res
    world = np.stack([origin_x + cos_o * pixel_x - sin_o * pixel_y,
                      origin_y + sin_o * pixel_x + cos_o * pixel_y], axis=1)
    traced = Track(path.stem, _smooth_loop(world))
    # No search grid for this temporary track: one brute-force query.
    segment, t, _ = traced._locate_many(np.array([start_x]), np.array([start_y]), False)
    along = float(traced._cumulative[segment[0]] + t[0] * traced._segment_lengths[segment[0]])
    before = traced.pose_at(along - 0.02)
    after = traced.pose_at(along + 0.02)
    tangent = math.atan2(after[1] - before[1], after[0] - before[0])
    misalignment = abs(_wrap_angle(start_yaw - tangent))
    if misalignment > math.pi / 2.0:
        traced, along = traced.reversed(), traced.length - along
        misalignment = math.pi - misalignment
    if misalignment > START_YAW_TOLERANCE:
        fail(f'start yaw {math.degrees(start_yaw):.1f} deg is across the line '
             f'(line direction there {math.degrees(tangent):.1f} deg)')
    count = max(3, round(traced.length / SAMPLE_SPACING))
    x, y, _ = traced.pose_at(along + np.arange(count) * (traced.length / count))
    line_width = meta.line_width
    if line_width is None:
        line_width = round(float(area) * res * res / traced.length, 4)
    return Track(path.stem, np.stack([x, y], axis=1), line_width, meta.start)


def save_track_yaml(track: Track, path, resolution: float = SAMPLE_SPACING,
                    margin: float = 0.25) -> Path:
    """
    Write ``track`` as a map_server YAML file plus a PNG of the same stem next to it.

    The PNG is :meth:`Track.rasterize` (white floor 255, black line 0, no anti-aliasing);
    the YAML carries ``start`` and ``line_width`` so :func:`load_track_yaml` gives the track
    back within about one pixel. Returns the YAML path.
    """
    if not track.closed:
        raise TrackError(f'track {track.name!r}: only closed tracks can be saved as YAML')
    path = Path(path)
    image, (origin_x, origin_y) = track.rasterize(resolution, margin)
    # Nanometre rounding keeps the file readable (0.175, not 0.17499999999999982).
    document = {
        'image': path.with_suffix('.png').name,
        'mode': 'trinary',
        'resolution': float(resolution),
        'origin': [round(origin_x, 9), round(origin_y, 9), 0.0],
        'negate': 0,
        'occupied_thresh': 0.65,
        'free_thresh': 0.25,
        'start': [round(float(value), 9) for value in track.start],
        'line_width': track.line_width,
    }
    try:
        Image.fromarray(image, mode='L').save(path.with_suffix('.png'))
        path.write_text(yaml.safe_dump(document, sort_keys=False, default_flow_style=None))
    except OSError as error:
        raise TrackError(f'track file {path}: cannot be written ({error.strerror})') from None
    return path
