"""
Track specs: the strings a command line or a parameter uses to name a track.

``'default'`` or another built-in name, ``'seed:N'``, a procedural kind with its seed
(``'zigzag:N'``, ``'hairpin:N'``, ``'schain:N'``, ``'straights:N'``, ``'acute:N'``), a track
YAML path, each optionally prefixed with ``'reversed:'``. Core module: no ROS.
"""

from functools import partial
from pathlib import Path
from typing import Callable

from fwmr_sim.builtin_tracks import builtin_track, BUILTIN_TRACK_SPECS, BUILTIN_TRACKS
from fwmr_sim.map_file import MAX_PATH_CHARS
from fwmr_sim.track import Track, TrackError
from fwmr_sim.track_generator import generate_track
from fwmr_sim.track_kinds import kind_track, TRACK_KINDS
from fwmr_sim.track_yaml import LOAD_TIMEOUT_S, load_track_yaml

SEEDED_TRACKS: dict[str, Callable[[int], Track]] = {
    'seed': generate_track, **{kind: partial(kind_track, kind) for kind in TRACK_KINDS}}
"""The ``name:N`` track specs: the seeded generator and the procedural kinds."""


def _seeded(spec: str) -> str | None:
    """Return the name of the seeded track a spec names (``'zigzag'`` for 'zigzag:3')."""
    name = spec.partition(':')[0]
    return name if ':' in spec and name in SEEDED_TRACKS else None


def track_spec_file(spec: str) -> Path | None:
    """Return the track YAML path a track spec names; None for built-ins and ``name:N``."""
    spec = str(spec).strip()
    while spec.startswith('reversed:'):
        spec = spec.removeprefix('reversed:').strip()
    if spec in BUILTIN_TRACK_SPECS or _seeded(spec):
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

    ``'default'`` or another built-in name, ``'seed:N'`` (``generate_track(N)``), a
    procedural kind ``'kind:N'`` (``kind_track(kind, N)``), or a path to a track YAML file;
    a ``'reversed:'`` prefix on any of them gives the reversed track.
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
    name = _seeded(spec)
    if name:
        text = spec[len(name) + 1:].strip()
        if not (text.isascii() and text.isdigit()):
            raise TrackError(f'bad track spec {spec!r}: {name}:N needs a non-negative integer N')
        return SEEDED_TRACKS[name](int(text))
    path = track_spec_file(spec)
    if path is not None:
        return load_track_yaml(path, confined=confined, timeout_s=timeout_s)
    raise TrackError(f'unknown track {spec!r}: give a built-in name '
                     f'({", ".join(BUILTIN_TRACKS)}), '
                     f'{", ".join(name + ":N" for name in SEEDED_TRACKS)} or a track YAML '
                     'path, optionally prefixed with reversed:')
