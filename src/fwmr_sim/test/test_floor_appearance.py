"""Tests of fwmr_sim.floor_appearance: randomized floor looks."""

from fwmr_sim.builtin_tracks import builtin_track
from fwmr_sim.floor_appearance import randomize_floor
import numpy as np
import pytest


def test_randomize_floor():
    raster, _ = builtin_track('oval').rasterize(0.01, floor_value=200, line_value=20)
    mask = raster == 20
    unchanged = randomize_floor(raster, mask, np.random.default_rng(0), 0.0, 0.0, 0.0)
    assert np.array_equal(unchanged, raster)
    first = randomize_floor(raster, mask, np.random.default_rng(3))
    again = randomize_floor(raster, mask, np.random.default_rng(3))
    other = randomize_floor(raster, mask, np.random.default_rng(4))
    assert first.dtype == np.uint8 and first.shape == raster.shape
    assert np.array_equal(first, again) and not np.array_equal(first, other)
    assert np.mean(first[mask]) + 60 < np.mean(first[~mask])
    assert np.std(first[~mask]) > 2.0
    colour = randomize_floor(np.repeat(raster[..., None], 3, axis=2), mask,
                             np.random.default_rng(3))
    assert colour.shape == raster.shape + (3,)
    assert np.array_equal(colour[..., 1], first)
    with pytest.raises(ValueError):
        randomize_floor(raster, mask[1:], np.random.default_rng(0))
