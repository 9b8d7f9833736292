"""
Randomized looks of the simulated world, for domain randomization in training.

Each function is one switchable part (``SimConfig.randomize_*``) and draws only from the
generator it is given, so a seed gives the same looks. Floor parts change the floor raster
once per episode (no cost per step); :func:`lighting_gain` makes a gain map that
:func:`apply_lighting` multiplies into every camera frame. Core module: numpy and OpenCV only.
"""

import math

import cv2
import numpy as np

LINE_WIDTH_RANGE = (0.012, 0.05)
"""Line widths (m) a randomized episode draws from."""
FLOOR_SHADE_RANGE = (150.0, 250.0)
LINE_SHADE_RANGE = (0.0, 90.0)
# Blotches of about this size (m) and a standard deviation of up to this many grey levels.
BLOTCH_SIZE = 0.05
BLOTCH_NOISE = 12.0
GRAIN_NOISE = 6.0
MAX_STAINS = 6
STAIN_RADIUS = (0.02, 0.15)
STAIN_DEPTH = (-70.0, 30.0)
GAIN_RANGE = (0.7, 1.3)
# Brightness changes by up to this fraction from one image corner to the opposite one.
MAX_GRADIENT = 0.4
_GRAIN_TILE = 256
# The gain map's fixed point: 128 is a gain of 1 (the largest gain, 1.56, fits a uint8).
_GAIN_ONE = 128.0


def shade_floor(image: np.ndarray, levels: tuple[float, float],
                rng: np.random.Generator) -> np.ndarray:
    """
    Return a copy of a uint8 grey floor raster with new line and floor shades.

    ``levels`` are the raster's (line, floor) grey levels; the map from them to a line shade
    drawn from :data:`LINE_SHADE_RANGE` and a floor shade from :data:`FLOOR_SHADE_RANGE` is
    linear, so anti-aliased edges and a file's own texture keep their look.
    """
    line, floor = levels
    new_line, new_floor = rng.uniform(*LINE_SHADE_RANGE), rng.uniform(*FLOOR_SHADE_RANGE)
    scale = (new_floor - new_line) / max(1.0, floor - line)
    # One saturating uint8 pass: a float copy of a 5-megapixel floor costs ten times more.
    return cv2.addWeighted(image, scale, image, 0.0, new_line - scale * line)


def texture_offsets(shape: tuple[int, int], resolution: float,
                    rng: np.random.Generator) -> np.ndarray:
    """
    Return (H, W) float32 grey-level offsets: blotches, stains and grain, for a raster.

    Blotches about :data:`BLOTCH_SIZE` m across and up to :data:`MAX_STAINS` round stains
    (dark or light, :data:`STAIN_RADIUS` m) are drawn on a coarse grid and scaled up; the
    grain is one random tile repeated from a random offset, so the cost is one resize and
    one add over the raster.
    """
    height, width = shape
    cell = max(1.0, BLOTCH_SIZE / resolution)
    coarse_shape = (math.ceil(height / cell) + 2, math.ceil(width / cell) + 2)
    coarse = rng.normal(0.0, rng.uniform(0.0, BLOTCH_NOISE), coarse_shape).astype(np.float32)
    for _ in range(int(rng.integers(0, MAX_STAINS + 1))):
        centre = (int(rng.integers(0, coarse_shape[1])), int(rng.integers(0, coarse_shape[0])))
        radius = max(1, round(rng.uniform(*STAIN_RADIUS) / (cell * resolution)))
        cv2.circle(coarse, centre, radius, float(rng.uniform(*STAIN_DEPTH)), -1)
    coarse = cv2.GaussianBlur(coarse, (0, 0), 1.0)
    offsets = cv2.resize(coarse, (width, height), interpolation=cv2.INTER_LINEAR)
    tile = rng.normal(0.0, rng.uniform(0.0, GRAIN_NOISE),
                      (_GRAIN_TILE, _GRAIN_TILE)).astype(np.float32)
    shift = rng.integers(0, _GRAIN_TILE, 2)
    reps = (math.ceil(height / _GRAIN_TILE) + 1, math.ceil(width / _GRAIN_TILE) + 1)
    offsets += np.tile(tile, reps)[shift[0]:shift[0] + height, shift[1]:shift[1] + width]
    return offsets


def add_texture(image: np.ndarray, resolution: float, rng: np.random.Generator) -> np.ndarray:
    """Return a uint8 floor raster plus :func:`texture_offsets`, rounded and saturated."""
    offsets = texture_offsets(image.shape, resolution, rng)
    return cv2.add(image, offsets, dtype=cv2.CV_8U)


def lighting_gain(width: int, height: int, rng: np.random.Generator) -> np.ndarray:
    """
    Return an (H, W, 3) uint8 gain map in 1/128ths: a lighting gain and a smooth gradient.

    The gain is drawn from :data:`GAIN_RANGE`; the gradient runs in a random direction and
    changes brightness by up to :data:`MAX_GRADIENT` across the image. Fixed point, because
    a uint8 multiply costs a tenth of a float one on every frame.
    """
    angle = rng.uniform(0.0, 2.0 * math.pi)
    slope = rng.uniform(0.0, MAX_GRADIENT) / math.hypot(width, height)
    cols = (np.arange(width, dtype=np.float32) - (width - 1) / 2.0) * math.cos(angle)
    rows = (np.arange(height, dtype=np.float32) - (height - 1) / 2.0) * math.sin(angle)
    ramp = 1.0 + slope * (rows[:, None] + cols[None, :])
    gain = np.rint(_GAIN_ONE * rng.uniform(*GAIN_RANGE) * ramp).astype(np.uint8)
    return np.repeat(gain[..., None], 3, axis=2)


def apply_lighting(frame: np.ndarray, gain: np.ndarray) -> np.ndarray:
    """Return an (H, W, 3) uint8 frame multiplied by a :func:`lighting_gain` map."""
    return cv2.multiply(frame, gain, scale=1.0 / _GAIN_ONE)
