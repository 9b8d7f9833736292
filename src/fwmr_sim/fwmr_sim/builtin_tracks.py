"""
Shapes of the built-in tracks, as data.

Each track is a counter-clockwise polygon whose corners are rounded with the given fillet
radius (0 keeps a sharp corner); :func:`builtin_track` turns a spec into a
:class:`~fwmr_sim.track.Track` (straights and circular arcs, sampled at 5 mm) that starts in
the middle of its longest straight. Coordinates are metres in the world frame (x east,
y north).
"""

from typing import NamedTuple

from fwmr_sim.track import DEFAULT_LINE_WIDTH, Track, TrackError
from fwmr_sim.track_pieces import filleted_polygon, track_from_pieces
import numpy as np


class PolygonTrackSpec(NamedTuple):
    """A closed track given as a filleted polygon."""

    description: str
    vertices: tuple[tuple[float, float], ...]
    radii: tuple[float, ...]


BUILTIN_TRACK_SPECS: dict[str, PolygonTrackSpec] = {
    'default': PolygonTrackSpec(
        description=(
            'complex paper-like map, 3.6 x 2.8 m: long straights, two sharp 90 deg corners, '
            'corners both ways and an S-bend, counter-clockwise'),
        vertices=(
            (-1.8, -1.4), (1.8, -1.4), (1.8, 0.0), (0.9, 0.0),
            (0.9, 1.4), (0.0, 1.4), (-0.5, 0.6), (-1.8, 0.6)),
        radii=(0.35, 0.0, 0.05, 0.25, 0.3, 0.35, 0.35, 0.2)),
    'oval': PolygonTrackSpec(
        description='stadium oval, 3.2 x 1.8 m: two 1.4 m straights and two half circles',
        vertices=((-1.6, -0.9), (1.6, -0.9), (1.6, 0.9), (-1.6, 0.9)),
        radii=(0.9, 0.9, 0.9, 0.9)),
    'square': PolygonTrackSpec(
        description='2.5 m square with four sharp 90 deg corners',
        vertices=((-1.25, -1.25), (1.25, -1.25), (1.25, 1.25), (-1.25, 1.25)),
        radii=(0.0, 0.0, 0.0, 0.0)),
    'slalom': PolygonTrackSpec(
        description=(
            '3.6 x 2.4 m loop whose top side zig-zags: three S-bends with 53 and 106 deg '
            'turns both ways'),
        vertices=(
            (-1.8, -1.2), (1.8, -1.2), (1.8, 1.2), (1.0, 1.2),
            (0.4, 0.4), (-0.2, 1.2), (-0.8, 0.4), (-1.8, 0.4)),
        radii=(0.3, 0.3, 0.3, 0.25, 0.2, 0.2, 0.25, 0.3)),
}

BUILTIN_TRACKS: dict[str, str] = {
    name: spec.description for name, spec in BUILTIN_TRACK_SPECS.items()}
"""Built-in track names with a one-line description; ``'default'`` is the paper-like map."""


def builtin_track(name: str, line_width: float = DEFAULT_LINE_WIDTH) -> Track:
    """Return the built-in track ``name`` (see :data:`BUILTIN_TRACKS`)."""
    spec: PolygonTrackSpec | None = BUILTIN_TRACK_SPECS.get(name)
    if spec is None:
        raise TrackError(f'unknown built-in track {name!r}; built-ins: '
                         f'{", ".join(BUILTIN_TRACKS)}')
    pieces = filleted_polygon(np.array(spec.vertices, dtype=np.float64),
                              np.array(spec.radii, dtype=np.float64))
    return track_from_pieces(name, pieces, line_width)
