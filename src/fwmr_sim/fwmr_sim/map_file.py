"""
A map_server YAML document and its image, read and checked before any tracing.

Every problem raises :class:`~fwmr_sim.track.TrackError` naming the file, in bounded time and
memory whatever the file holds (no YAML aliases, sizes checked before decoding), because a
track file may come from an untrusted peer. Core module: numpy, PyYAML and Pillow only.
"""

import math
from pathlib import Path
from typing import NamedTuple
import warnings

from fwmr_sim.track import MAX_IMAGE_PIXELS, TrackError
import numpy as np
from PIL import Image, UnidentifiedImageError
import yaml

# Pillow's own guard refuses larger images on every decoding path, ours included.
Image.MAX_IMAGE_PIXELS = MAX_IMAGE_PIXELS
MAX_YAML_BYTES = 1 << 20
# Longer names are no paths (PATH_MAX); error messages quote names up to this long.
MAX_PATH_CHARS = 4096


class MapYaml(NamedTuple):
    """What a track YAML file says: its image, placement, line threshold, start, width."""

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


def read_map_yaml(path: Path, confined: bool) -> MapYaml:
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
    if confined and not confined_path(Path(image), path.parent):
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
    return MapYaml(image=(path.parent / image).resolve(), resolution=resolution,
                   origin=pose('origin', (2, 3)), negate=bool(negate),
                   occupied_thresh=occupied, start=pose('start', (3,)),
                   line_width=line_width)


def read_map_image(path: Path, image_path: Path) -> np.ndarray:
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


def confined_path(path: Path, folder: Path) -> bool:
    """Tell whether ``path`` is relative, has no ``..`` and stays in ``folder``, links followed."""
    return (not path.is_absolute() and '..' not in path.parts
            and (folder / path).resolve().is_relative_to(folder.resolve()))
