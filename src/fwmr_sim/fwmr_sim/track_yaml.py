"""
Track files: a nav2 map_server YAML plus its image, traced into a track, and written.

:mod:`fwmr_sim.map_file` reads and checks the file, :mod:`fwmr_sim.line_tracing` thins and
walks the line; this module finds the line piece through the start, turns its pixels into a
centreline and keeps the image as the floor. Core module: numpy, OpenCV and Pillow only.
"""

import math
from pathlib import Path
from typing import NamedTuple

import cv2
from fwmr_sim.floor_raster import FloorImage
from fwmr_sim.line_tracing import (coarse_enough, Deadline, prune_ends, smooth_loop, thin,
                                   trace_loop)
from fwmr_sim.map_file import (confined_path, MapYaml, MAX_PATH_CHARS, read_map_image,
                               read_map_yaml)
from fwmr_sim.track import MAX_IMAGE_PIXELS, SAMPLE_SPACING, Track, TrackError, wrap_angle
import numpy as np
from PIL import Image
import yaml

# Seconds a track file may take to load (tracing is linear in the image; this bounds the rest).
LOAD_TIMEOUT_S = 30.0
# How far (m) a YAML start pose may be from the nearest line pixel, and how far its yaw
# from the line's tangent.
START_TOLERANCE = 0.05
START_YAW_TOLERANCE = math.radians(60.0)
# Dead ends of the thinned line up to this many half widths long are sharp corners' spurs.
SPUR_RATIO = 5.0
# Zero pixels around a line piece cut out of its image (thinning and tracing look 1 px out).
_PAD = 2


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


class _Piece(NamedTuple):
    """The line's connected piece through the start, cut out of the mask with a zero border."""

    mask: np.ndarray
    top: int
    left: int
    area: int


def _line_piece(mask: np.ndarray, nearest: tuple[int, int], fail) -> _Piece:
    """Cut out the line piece holding ``nearest``; it must enclose exactly one floor area."""
    _, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8),
                                                           connectivity=8)
    label = labels[nearest]
    left, top, box_width, box_height, area = stats[label]
    piece = np.pad(labels[top:top + box_height, left:left + box_width] == label, _PAD)
    del labels
    # The floor areas the line encloses (4-connected: the dual of the line's 8-connectivity).
    floor_parts, _ = cv2.connectedComponents((~piece).astype(np.uint8), connectivity=4)
    enclosed = floor_parts - 2
    if enclosed < 1:
        fail('the line does not form a closed loop (it encloses no floor)')
    if enclosed > 1:
        fail(f'the line branches or crosses itself (it encloses {enclosed} separate areas of '
             'floor); a track must be one closed line')
    return _Piece(piece, int(top), int(left), int(area))


def _centreline_pixels(piece: _Piece, start: tuple[float, float], heading: float,
                       resolution: float, deadline: Deadline, fail) -> np.ndarray:
    """
    Return the (N, 2) image (row, col) of the line's thinned loop from near ``start``.

    ``start`` is the start's image (row, col), ``heading`` its yaw in the image (radians,
    counter-clockwise from the columns' direction).
    """
    pixels, scale, half_width = coarse_enough(piece.mask, _PAD)
    skeleton, branches = prune_ends(thin(pixels, deadline), deadline)
    if not skeleton.any():
        fail('the line does not form a closed loop')
    for length, roots in branches:
        # Thinning leaves a spur toward every sharp outer corner, as long as the line's half
        # width there divided by sin(corner angle / 2): down to a corner of 23 degrees it is
        # at most SPUR_RATIO half widths. Longer dead ends are branches of the line.
        if length > SPUR_RATIO * float(half_width[roots].max()) + 1.0:
            fail(f'the line branches or crosses itself (a dead end '
                 f'{length * scale * resolution:.3f} m long); a track must be one closed line')
    skeleton_rows, skeleton_cols = np.nonzero(skeleton)
    piece_row = (start[0] - piece.top - (scale - 1) / 2.0) / scale + _PAD
    piece_col = (start[1] - piece.left - (scale - 1) / 2.0) / scale + _PAD
    first = int(np.argmin(np.hypot(skeleton_rows - piece_row, skeleton_cols - piece_col)))
    loop = trace_loop(skeleton, (int(skeleton_rows[first]), int(skeleton_cols[first])),
                      (-math.sin(heading), math.cos(heading)), deadline)
    if loop is None:
        fail('the line does not form a closed loop')
    off_loop = np.ones(skeleton.shape, dtype=np.uint8)
    off_loop[tuple(np.array(loop).T)] = 0
    distance = cv2.distanceTransform(off_loop, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    if np.any(skeleton & (distance > 1.5)):
        fail('the line branches or crosses itself (the skeleton has pixels off the traced '
             'loop); a track must be one closed line')
    # Back to the image's pixels: a coarse pixel's centre is the middle of the ones it covers.
    return ((np.array(loop, dtype=np.float64) - _PAD) * scale + (scale - 1) / 2.0
            + (piece.top, piece.left))


def _image_to_world(meta: MapYaml, height: int) -> np.ndarray:
    """Return the 3 x 3 matrix from image (row, col, 1) of pixel centres to world (x, y, 1)."""
    res = meta.resolution
    origin_x, origin_y, origin_yaw = meta.origin
    cos_o, sin_o = math.cos(origin_yaw), math.sin(origin_yaw)
    # Pixel (row, col) has its centre at (col + 0.5, height - row - 0.5) * res in the map.
    to_map = np.array([[0.0, res, 0.5 * res], [-res, 0.0, (height - 0.5) * res],
                       [0.0, 0.0, 1.0]])
    rotate = np.array([[cos_o, -sin_o, origin_x], [sin_o, cos_o, origin_y], [0.0, 0.0, 1.0]])
    return rotate @ to_map


def _floor_image(grey: np.ndarray, mask: np.ndarray, meta: MapYaml,
                 image_to_world: np.ndarray) -> FloorImage | None:
    """
    Return the map image as the floor, turned to the world's axes if ``origin`` has a yaw.

    A turned image is resampled at its own resolution over its bounding box (bilinear for
    the grey levels, nearest for the line mask; the floor's median edge shade around it).
    None where that box would be over MAX_IMAGE_PIXELS: the floor is then painted.
    """
    res = meta.resolution
    if meta.origin[2] == 0.0:
        return FloorImage(grey, meta.origin[:2], res, mask)
    height, width = grey.shape
    corners = image_to_world @ np.array([[-0.5, -0.5, height - 0.5, height - 0.5],
                                         [-0.5, width - 0.5, -0.5, width - 0.5],
                                         [1.0, 1.0, 1.0, 1.0]])
    low, high = corners[:2].min(axis=1), corners[:2].max(axis=1)
    # The epsilon keeps a quarter turn of an exact raster from gaining a pixel.
    cols, rows = (int(math.ceil(extent / res - 1e-6)) for extent in high - low)
    if cols * rows > MAX_IMAGE_PIXELS:
        return None
    # Turned pixel (col, row) -> world -> image (row, col), then swapped to OpenCV's (x, y).
    turned_to_world = np.array([[res, 0.0, low[0] + 0.5 * res],
                                [0.0, -res, low[1] + (rows - 0.5) * res], [0.0, 0.0, 1.0]])
    to_image = (np.linalg.inv(image_to_world) @ turned_to_world)[[1, 0]]
    edge = np.concatenate([grey[0], grey[-1], grey[:, 0], grey[:, -1]])
    image = cv2.warpAffine(grey, to_image, (cols, rows),
                           flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                           borderMode=cv2.BORDER_CONSTANT, borderValue=float(np.median(edge)))
    line = cv2.warpAffine(mask.astype(np.uint8), to_image, (cols, rows),
                          flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
                          borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return FloorImage(image, (float(low[0]), float(low[1])), res, line.astype(bool))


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
    point nearest ``start`` in the direction of its yaw, smoothed and resampled at 5 mm:
    the centreline, for ground truth, progress and laps. The image itself, its grey levels
    at its resolution and origin, is the track's :class:`~fwmr_sim.track.FloorImage`: the
    floor the simulated camera sees (see :func:`_floor_image` for a turned map).
    ``confined``: the YAML path must be relative and inside the working directory, and the
    image inside the YAML's folder (links followed), for a path an untrusted peer names.
    Loading takes at most about ``timeout_s``. Every problem raises :class:`TrackError`
    naming the file, before the image is decoded where possible.
    """
    if len(str(path)) > MAX_PATH_CHARS:
        raise TrackError(f'track file path of {len(str(path))} characters: longer than a path '
                         f'can be ({MAX_PATH_CHARS})')
    path = Path(path)
    if confined and not confined_path(path, Path.cwd()):
        raise TrackError(f'track file {path}: refused, a track set at run time must be a '
                         "relative path inside the simulator's working directory")
    deadline = Deadline(path, timeout_s)
    meta = read_map_yaml(path, confined)

    def fail(problem: str):
        raise TrackError(f'track file {path}: {problem}')

    grey = read_map_image(path, meta.image)
    if meta.negate:
        mask = grey > 255.0 * meta.occupied_thresh
    else:
        mask = grey < 255.0 * (1.0 - meta.occupied_thresh)
    if not mask.any():
        fail(f'no line in {meta.image.name}: no pixel is darker than occupied_thresh '
             f'{meta.occupied_thresh}')
    res = meta.resolution
    image_to_world = _image_to_world(meta, grey.shape[0])
    start_x, start_y, start_yaw = meta.start
    start_row, start_col, _ = np.linalg.solve(image_to_world, [start_x, start_y, 1.0])
    nearest, distance = _start_pixel(mask, start_row, start_col, START_TOLERANCE / res + 1.0)
    if distance * res > START_TOLERANCE:
        how_far = f'{distance * res:.3f} m' if nearest else f'more than {START_TOLERANCE} m'
        fail(f'start ({start_x}, {start_y}) is {how_far} from the nearest line pixel '
             f'(at most {START_TOLERANCE} m allowed)')
    piece = _line_piece(mask, nearest, fail)
    pixels = _centreline_pixels(piece, (start_row, start_col), start_yaw - meta.origin[2], res,
                                deadline, fail)
    world = smooth_loop(pixels @ image_to_world[:2, :2].T + image_to_world[:2, 2])
    line_width = meta.line_width
    if line_width is None:
        length = float(np.hypot(*(np.roll(world, -1, axis=0) - world).T).sum())
        line_width = round(piece.area * res * res / length, 4)
    floor = _floor_image(np.rint(grey).astype(np.uint8), mask, meta, image_to_world)
    del grey, mask
    track = Track.along_loop(path.stem, world, meta.start, line_width, floor=floor)
    after, before = track.pose_at(0.02), track.pose_at(-0.02)
    tangent = math.atan2(after[1] - before[1], after[0] - before[0])
    if abs(wrap_angle(start_yaw - tangent)) > START_YAW_TOLERANCE:
        fail(f'start yaw {math.degrees(start_yaw):.1f} deg is across the line '
             f'(line direction there {math.degrees(tangent):.1f} deg)')
    return track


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
