"""
The seeded track generator: random star-shaped polygons with rounded corners (``'seed:N'``).

Core module: numpy only.
"""

import math

from fwmr_sim.track import DEFAULT_LINE_WIDTH, Track, TrackError
from fwmr_sim.track_pieces import (filleted_polygon, polygon_turns, self_intersects, too_close,
                                   track_from_pieces)
import numpy as np

TRACK_KINDS: dict[str, float] = {'mixed': 0.35, 'smooth': 0.0, 'sharp': 1.0}
"""Generator kinds with their default ``corner_sharpness`` (share of sharp corners)."""

_MAX_TURN = math.radians(120.0)
_MIN_EDGE = 0.4
_MIN_START_STRAIGHT = 0.4
_CHECK_SPACING = 0.02
_MAX_ATTEMPTS = 500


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
    _, lengths, turns = polygon_turns(vertices)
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
        pieces = filleted_polygon(vertices, radii)
        if pieces is None or np.max(np.where(pieces.curvature == 0.0, pieces.length, 0.0)) \
                < _MIN_START_STRAIGHT:
            continue
        coarse = pieces.sample(np.arange(0.0, pieces.length.sum(), _CHECK_SPACING))
        if self_intersects(coarse) or too_close(coarse, _CHECK_SPACING, clearance):
            continue
        return track_from_pieces(f'seed:{seed}', pieces, line_width)
    raise TrackError(f'generate_track: no valid {kind} track for seed {seed} in '
                     f'{_MAX_ATTEMPTS} attempts; relax size, clearance or min_radius')
