"""
Floor appearance: randomized looks of a floor raster, for robustness training.

Core module: numpy and OpenCV only.
"""

import math

import cv2
import numpy as np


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
