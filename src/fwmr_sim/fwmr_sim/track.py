"""
Line tracks for the simulator: the :class:`Track` geometry (the line, its start, rasters).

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

Where tracks come from: :mod:`fwmr_sim.builtin_tracks` (named shapes),
:mod:`fwmr_sim.track_generator` (``'seed:N'``), :mod:`fwmr_sim.track_yaml` (map_server
files) and :mod:`fwmr_sim.track_specs` (the spec strings naming any of them).

Core module: numpy and OpenCV only; no ROS.
"""

from dataclasses import dataclass
from functools import cached_property
import math

import cv2
from fwmr_sim.floor_raster import FloorImage, LineBand
from fwmr_sim.segment_grid import CHUNK_ELEMENTS, SegmentGrid, Segments
import numpy as np

DEFAULT_LINE_WIDTH = 0.025
SAMPLE_SPACING = 0.005
# A join: the centreline turns by more than JOIN_TURN within JOIN_SPAN (an acute meeting of a
# curve and a straight, where the line leaves the camera's view).
JOIN_TURN = math.radians(120.0)
JOIN_SPAN = 0.2
# Track images are decoded whole; beyond this a header is a decompression bomb, not a map.
MAX_IMAGE_PIXELS = 40_000_000
# The search grid covers the track's bounds grown by this much (m).
_GRID_MARGIN = 1.0
_RASTER_SHIFT = 4


class TrackError(ValueError):
    """A track could not be built, generated or loaded; the message says why in one line."""


def wrap_angle(angle):
    """Wrap radians to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True, eq=False)
class Track:
    """
    A line on the floor: centreline polyline, line width and start pose.

    ``centreline`` is an (N, 2) float64 array in metres, world frame; for a closed track
    (the normal case) the first point is not repeated at the end. It is copied, made
    read-only and cleaned of repeated points on construction, so a Track never changes and
    its derived data (arc lengths, search grid) is computed once, lazily. ``start`` is the
    robot's start pose ``(x, y, yaw)``; ``None`` means the first centreline point heading
    along the track. ``floor``: the floor's own picture when the track comes from an image
    (the simulator shows it instead of painting the line); ``None`` paints the centreline.
    """

    name: str
    centreline: np.ndarray
    line_width: float = DEFAULT_LINE_WIDTH
    start: tuple[float, float, float] | None = None
    closed: bool = True
    floor: FloorImage | None = None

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
        object.__setattr__(self, 'start', (start[0], start[1], wrap_angle(start[2])))

    @classmethod
    def along_loop(cls, name: str, points: np.ndarray, start: tuple[float, float, float],
                   line_width: float = DEFAULT_LINE_WIDTH,
                   floor: FloorImage | None = None) -> 'Track':
        """
        Return the closed track along a loop of points, beginning at the one nearest ``start``.

        The loop (unevenly spaced points, such as a line traced in an image) is driven in the
        direction nearer ``start``'s yaw and resampled every :data:`SAMPLE_SPACING` from the
        point nearest ``start``'s (x, y); the track's start pose is ``start``.
        """
        loop = cls(name, points)
        # One query: brute force, without building a search grid for this temporary track.
        segment, t, _ = loop._locate_many(np.array([float(start[0])]),
                                          np.array([float(start[1])]), False)
        along = float(loop._cumulative[segment[0]] + t[0] * loop._segment_lengths[segment[0]])
        before, after = loop.pose_at(along - 0.02), loop.pose_at(along + 0.02)
        tangent = math.atan2(after[1] - before[1], after[0] - before[0])
        if abs(wrap_angle(float(start[2]) - tangent)) > math.pi / 2.0:
            loop, along = loop.reversed(), loop.length - along
        count = max(3, round(loop.length / SAMPLE_SPACING))
        x, y, _ = loop.pose_at(along + np.arange(count) * (loop.length / count))
        return cls(name, np.stack([x, y], axis=1), line_width, start, floor=floor)

    def __repr__(self) -> str:
        return (f'Track(name={self.name!r}, points={len(self.centreline)}, '
                f'length={self.length:.3f}, line_width={self.line_width}, '
                f'start={self.start}, closed={self.closed})')

    @cached_property
    def _segments(self) -> Segments:
        a = self.centreline
        b = np.roll(a, -1, axis=0) if self.closed else a[1:]
        a = a[:len(b)]
        d = b - a
        return Segments(a[:, 0].copy(), a[:, 1].copy(), d[:, 0].copy(), d[:, 1].copy(),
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
    def _grid(self) -> SegmentGrid:
        return SegmentGrid(self._segments, self.bounds(_GRID_MARGIN))

    @property
    def length(self) -> float:
        """Length of the line in metres (including the closing segment of a closed track)."""
        return float(self._cumulative[-1])

    def _wrap_s(self, s):
        if self.closed:
            return np.mod(s, self.length)
        return np.clip(s, 0.0, self.length)

    @cached_property
    def join_s(self) -> float | None:
        """
        Return the arc length of the track's sharpest turn when it is a join, else None.

        The turn at ``s`` is the heading change between ``s - JOIN_SPAN / 2`` and
        ``s + JOIN_SPAN / 2`` (sampled every cm); a join turns more than ``JOIN_TURN``.
        """
        step = 0.01
        s = np.arange(0.0, self.length, step)
        half = JOIN_SPAN / 2.0
        turn = np.abs(wrap_angle(self.pose_at(s + half)[2] - self.pose_at(s - half)[2]))
        sharpest = int(turn.argmax())
        if turn[sharpest] <= JOIN_TURN:
            return None
        # A corner turns as much over every window that holds it: take the middle of them.
        plateau = turn >= turn[sharpest] - 1e-9
        before = after = 0
        while before < len(s) and plateau[(sharpest - before - 1) % len(s)]:
            before += 1
        while after < len(s) and plateau[(sharpest + after + 1) % len(s)]:
            after += 1
        return float(self._wrap_s(s[sharpest] + (after - before) * step / 2.0))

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
                candidates = Segments(*self._grid.packed[:, first:last])
                best = self._nearest_segments(candidates, flat_x[query], flat_y[query])
                segment[query] = self._grid.members[first + best]
        chosen = Segments(*(array[segment] for array in self._segments))
        with np.errstate(invalid='ignore'):  # infinite queries give infinite offsets
            t, d2 = chosen.project(flat_x, flat_y)
            cross = chosen.dx * (flat_y - chosen.ay) - chosen.dy * (flat_x - chosen.ax)
        lateral = np.copysign(np.sqrt(d2), cross)
        return segment.reshape(x.shape), t.reshape(x.shape), lateral.reshape(x.shape)

    @staticmethod
    def _nearest_segments(segments: Segments, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Index into ``segments`` of the segment nearest to each point (chunked brute force)."""
        result = np.empty(x.shape, dtype=np.intp)
        chunk = max(1, CHUNK_ELEMENTS // len(segments.ax))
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
        return Track(name, points, self.line_width, (x, y, yaw + math.pi), self.closed,
                     self.floor)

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
        band = self.line_band(resolution, margin, 0.5 * self.line_width)
        return band.paint(self.line_width, floor_value, line_value, antialias), band.origin

    def line_band(self, resolution: float, margin: float, reach: float) -> LineBand:
        """
        Return the pixels of a :meth:`rasterize` grid near the line, with their distances.

        The grid covers :meth:`bounds` ``(margin)`` at ``resolution`` m/px; the band holds
        every pixel whose centre is within ``reach`` m of the centreline (and a few more).
        Painting it again at another width costs only the band, not the whole raster.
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
        # cv2's thick lines are only roughly as wide as asked; they just mark the band of
        # pixels whose exact distance to the centreline is then computed.
        band = np.zeros((height, width), dtype=np.uint8)
        cols = (self.centreline[:, 0] - xmin) / resolution - 0.5
        rows = height - 0.5 - (self.centreline[:, 1] - ymin) / resolution
        vertices = np.round(np.stack([cols, rows], axis=1) * (1 << _RASTER_SHIFT))
        cv2.polylines(band, [vertices.astype(np.int32)], self.closed, 1,
                      thickness=2 * math.ceil(reach / resolution) + 3, lineType=cv2.LINE_8,
                      shift=_RASTER_SHIFT)
        band_rows, band_cols = np.nonzero(band)
        _, _, lateral = self._locate_many(xmin + (band_cols + 0.5) * resolution,
                                          ymin + (height - band_rows - 0.5) * resolution)
        return LineBand((height, width), (xmin, ymin), resolution, band_rows, band_cols,
                        np.abs(lateral) / resolution)
