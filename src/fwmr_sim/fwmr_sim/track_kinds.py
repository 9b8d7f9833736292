"""
Procedural tracks of distinct kinds, each from a seed (``'zigzag:N'``, ``'hairpin:N'``, ...).

The kinds: ``'zigzag:N'``, ``'hairpin:N'``, ``'schain:N'``, ``'straights:N'``, ``'acute:N'``.

Each kind lays a closed lap from drawing commands (straights, circular arcs, true corners);
two of its straights are left open and solved for so that the lap closes exactly. Every arc
has a radius of at least :data:`MIN_RADIUS` (what a robot at 0.2 m/s and 0.5 rad/s can turn);
sharper turns are true corners, taken by turning in place. A candidate whose line crosses
itself or comes within :data:`CLEARANCE` of another part is redrawn from the same random
stream, so a seed always gives the same track. Core module: numpy only.
"""

import math
from typing import Callable

from fwmr_sim.track import DEFAULT_LINE_WIDTH, Track, TrackError
from fwmr_sim.track_pieces import Pieces, self_intersects, too_close, track_from_pieces
import numpy as np

MIN_RADIUS = 0.4
CLEARANCE = 0.25
# The two solved straights must come out at least this long (m).
_MIN_SOLVED = 0.4
_CHECK_SPACING = 0.02
_MAX_ATTEMPTS = 200
_QUARTER = math.pi / 2.0

# A command: ('line', length or None to solve), ('arc', radius, signed angle: + left) or
# ('corner', signed angle).
Command = tuple


def _lay(commands: list[Command]) -> Pieces | None:
    """
    Lay the commands from the origin heading east; None if they cannot close.

    The two ``('line', None)`` straights get the lengths that bring the end back to the
    origin (solved as a 2 x 2 linear system); they must be at least ``_MIN_SOLVED`` long.
    """
    def walk(lengths: list[float]):
        x = y = heading = 0.0
        pieces, open_headings, solved = [], [], iter(lengths)
        for command in commands:
            if command[0] == 'corner':
                heading += command[1]
                continue
            if command[0] == 'line':
                length = command[1]
                if length is None:
                    open_headings.append(heading)
                    length = next(solved)
                pieces.append((x, y, heading, length, 0.0))
                x += length * math.cos(heading)
                y += length * math.sin(heading)
                continue
            radius, angle = command[1], command[2]
            curvature = math.copysign(1.0 / radius, angle)
            end = heading + angle
            pieces.append((x, y, heading, radius * abs(angle), curvature))
            x += (math.sin(end) - math.sin(heading)) / curvature
            y += (math.cos(heading) - math.cos(end)) / curvature
            heading = end
        return pieces, open_headings, (x, y, heading)

    _, headings, (x, y, heading) = walk([0.0, 0.0])
    if abs(math.remainder(heading, 2.0 * math.pi)) > 1e-9 or len(headings) != 2:
        raise TrackError('a track kind must turn one full circle with two solved straights')
    directions = np.array([[math.cos(h) for h in headings], [math.sin(h) for h in headings]])
    if abs(np.linalg.det(directions)) < 1e-6:
        return None
    lengths = np.linalg.solve(directions, [-x, -y])
    if lengths.min() < _MIN_SOLVED:
        return None
    pieces, _, _ = walk(lengths.tolist())
    columns = np.array([piece for piece in pieces if piece[3] > 1e-9]).T
    return Pieces(*columns)


def _u_turn(side: float, separation: float) -> list[Command]:
    """
    Return a 180 degree turn onto a line ``separation`` m to one ``side`` (+1: left).

    Lines closer than 2 * MIN_RADIUS need a keyhole: a swing out by ``alpha``, then
    180 + 2 * alpha deg the other way, then ``alpha`` back, all at MIN_RADIUS, which lands
    2 * MIN_RADIUS * (2 cos(alpha) - 1) to the side.
    """
    alpha = math.acos((separation / (2.0 * MIN_RADIUS) + 1.0) / 2.0)
    return [('arc', MIN_RADIUS, -side * alpha),
            ('arc', MIN_RADIUS, side * (math.pi + 2.0 * alpha)),
            ('arc', MIN_RADIUS, -side * alpha)]


def _zigzag(rng: np.random.Generator) -> list[Command]:
    """Draw a loop whose one side is a staircase of true 90 degree corners, left and right."""
    radius = rng.uniform(MIN_RADIUS, 0.6)
    steps = int(rng.integers(2, 5))
    across = rng.uniform(0.5, 0.9, steps + 1)
    down = rng.uniform(0.5, 0.9, steps)
    commands = [('line', None), ('arc', radius, _QUARTER),
                ('line', float(down.sum()) + rng.uniform(0.4, 0.8)), ('arc', radius, _QUARTER)]
    for step in range(steps):
        commands += [('line', float(across[step])), ('corner', _QUARTER),
                     ('line', float(down[step])), ('corner', -_QUARTER)]
    return commands + [('line', float(across[-1])), ('corner', _QUARTER), ('line', None),
                       ('arc', radius, _QUARTER)]


def _hairpin(rng: np.random.Generator) -> list[Command]:
    """Draw a meander of parallel lines about 0.6 m apart joined by keyhole hairpins."""
    count = 2 * int(rng.integers(2, 4))
    separation = rng.uniform(0.55, 0.65)
    length = rng.uniform(1.0, 1.6)
    commands = [('line', None)]
    for line in range(1, count):
        commands += _u_turn(-1.0 if line % 2 else 1.0, separation) + [('line', length)]
    # Below the lower hairpins' bulbs (2 R sin(alpha) + R deep) with room to spare.
    return commands + [('line', rng.uniform(0.9, 1.1)), ('arc', MIN_RADIUS, -_QUARTER),
                       ('line', None), ('arc', MIN_RADIUS, -_QUARTER)]


def _schain(rng: np.random.Generator) -> list[Command]:
    """Draw a loop whose top side is a chain of S-bends (waves left-right-left or the reverse)."""
    corner = rng.uniform(MIN_RADIUS, 0.6)
    commands = [('line', None), ('arc', corner, _QUARTER), ('line', rng.uniform(1.2, 1.6)),
                ('arc', corner, _QUARTER)]
    for _ in range(int(rng.integers(2, 5))):
        radius, angle = rng.uniform(MIN_RADIUS, 0.6), rng.uniform(math.radians(50.0),
                                                                  math.radians(80.0))
        side = 1.0 if rng.uniform() < 0.5 else -1.0
        commands += [('line', rng.uniform(0.2, 0.5)), ('arc', radius, side * angle),
                     ('arc', radius, -2.0 * side * angle), ('arc', radius, side * angle)]
    return commands + [('line', 0.3), ('arc', corner, _QUARTER), ('line', None),
                       ('arc', corner, _QUARTER)]


def _straights(rng: np.random.Generator) -> list[Command]:
    """Draw a long loop of 4-7 m straights; corners round or true, one side shifted sideways."""
    def corner() -> Command:
        if rng.uniform() < 0.5:
            return ('corner', _QUARTER)
        return ('arc', rng.uniform(MIN_RADIUS, 0.7), _QUARTER)

    shift = rng.uniform(math.radians(20.0), math.radians(45.0))
    radius = rng.uniform(0.6, 1.0)
    return [('line', None), corner(), ('line', rng.uniform(1.0, 2.0)), corner(),
            ('line', rng.uniform(2.0, 3.0)), ('arc', radius, shift), ('arc', radius, -shift),
            ('line', rng.uniform(2.0, 3.0)), corner(), ('line', None), corner()]


def _acute(rng: np.random.Generator) -> list[Command]:
    """
    Draw a teardrop: a true corner of 135-155 deg, and an arc meeting a straight at 100-130 deg.

    The join turns at least 25 deg less than the sharp corner, or the straight between
    them would vanish.
    """
    sharp = rng.uniform(135.0, 155.0)
    join = rng.uniform(100.0, sharp - 25.0)
    return [('line', None), ('corner', math.radians(sharp)), ('line', None),
            ('arc', rng.uniform(1.0, 1.6), math.radians(360.0 - sharp - join)),
            ('corner', math.radians(join))]


TRACK_KINDS: dict[str, Callable[[np.random.Generator], list[Command]]] = {
    'zigzag': _zigzag, 'hairpin': _hairpin, 'schain': _schain, 'straights': _straights,
    'acute': _acute}
"""The procedural kinds, by the name a track spec uses (``'zigzag:N'``, ...)."""

# An acute corner brings its two sides close by design: there only crossings are refused.
_CLOSE_BY_DESIGN = frozenset({'acute'})


def kind_track(kind: str, seed: int, line_width: float = DEFAULT_LINE_WIDTH) -> Track:
    """
    Return the track of ``kind`` (one of :data:`TRACK_KINDS`) for ``seed``, named ``kind:seed``.

    The same kind and seed give the same track; it starts mid-way along its longest straight.
    """
    if kind not in TRACK_KINDS:
        raise TrackError(f'unknown track kind {kind!r}; choose one of {", ".join(TRACK_KINDS)}')
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise TrackError(f'track seed must be a non-negative integer, got {seed!r}')
    rng = np.random.default_rng([int(seed), list(TRACK_KINDS).index(kind)])
    for _ in range(_MAX_ATTEMPTS):
        pieces = _lay(TRACK_KINDS[kind](rng))
        if pieces is None:
            continue
        coarse = pieces.sample(np.arange(0.0, pieces.length.sum(), _CHECK_SPACING))
        if self_intersects(coarse) or (kind not in _CLOSE_BY_DESIGN
                                       and too_close(coarse, _CHECK_SPACING, CLEARANCE)):
            continue
        return track_from_pieces(f'{kind}:{seed}', pieces, line_width)
    raise TrackError(f'no valid {kind} track for seed {seed} in {_MAX_ATTEMPTS} attempts')
