"""Tests of domain randomization: the floor_appearance parts and their use in the simulation."""

from fwmr_sim import floor_appearance
from fwmr_sim.builtin_tracks import builtin_track
from fwmr_sim.simulation import FLOOR_GREY, FwmrSimulation, LINE_GREY, SimConfig
from fwmr_sim.track_yaml import load_track_yaml, save_track_yaml
from line_camera.perception import measure_line
import numpy as np
from PIL import Image
import pytest
import yaml

PARTS = ('randomize_line_width', 'randomize_floor', 'randomize_lighting', 'randomize_camera',
         'randomize_motion')


def test_shade_floor_maps_line_and_floor_levels_into_their_ranges():
    image = np.array([[LINE_GREY, FLOOR_GREY]], dtype=np.uint8)
    low_line, high_line = floor_appearance.LINE_SHADE_RANGE
    low_floor, high_floor = floor_appearance.FLOOR_SHADE_RANGE
    for seed in range(20):
        shaded = floor_appearance.shade_floor(image, (LINE_GREY, FLOOR_GREY),
                                              np.random.default_rng(seed))
        assert shaded.dtype == np.uint8
        line, floor = shaded[0]
        assert low_line - 0.5 <= line <= high_line + 0.5
        assert low_floor - 0.5 <= floor <= high_floor + 0.5


def test_texture_and_lighting_are_seeded_and_bounded():
    first = floor_appearance.texture_offsets((300, 500), 0.002, np.random.default_rng(4))
    again = floor_appearance.texture_offsets((300, 500), 0.002, np.random.default_rng(4))
    other = floor_appearance.texture_offsets((300, 500), 0.002, np.random.default_rng(5))
    assert first.shape == (300, 500) and first.dtype == np.float32
    assert np.array_equal(first, again) and not np.array_equal(first, other)
    floor = np.full((300, 500), 120, dtype=np.uint8)
    textured = floor_appearance.add_texture(floor, 0.002, np.random.default_rng(4))
    assert np.array_equal(textured, np.clip(np.rint(120.0 + first), 0, 255))
    gain = floor_appearance.lighting_gain(480, 360, np.random.default_rng(4))
    assert gain.shape == (360, 480, 3) and gain.dtype == np.uint8
    low, high = floor_appearance.GAIN_RANGE
    spread = 1.0 + floor_appearance.MAX_GRADIENT / 2.0
    assert 128 * low / spread - 1 <= gain.min() <= gain.max() <= 128 * high * spread + 1
    frame = np.full((360, 480, 3), 100, dtype=np.uint8)
    lit = floor_appearance.apply_lighting(frame, gain)
    assert lit.dtype == np.uint8 and np.allclose(lit, 100.0 * gain / 128.0, atol=1.0)


def test_every_part_off_paints_the_plain_floor(track):
    with FwmrSimulation(track, SimConfig()) as sim:
        painted, origin = track.rasterize(0.002, 0.75, FLOOR_GREY, LINE_GREY, antialias=True)
        assert np.array_equal(sim.floor.image, painted)
        assert sim.floor.origin == origin
        first = sim.render()
        sim.reset(seed=9)
        assert np.array_equal(sim.render(), first)


def episode(track, part, seed):
    """Return the frame and pose after a reset with ``seed`` and a few steps."""
    with FwmrSimulation(track, SimConfig(**{part: True})) as sim:
        sim.reset(seed=seed)
        for _ in range(5):
            sim.step(0.2, 0.3)
        return sim.render(), sim.pose


@pytest.mark.parametrize('part', PARTS)
def test_each_part_is_seeded_and_changes_the_world(track, part):
    frame, pose = episode(track, part, 3)
    again_frame, again_pose = episode(track, part, 3)
    other_frame, other_pose = episode(track, part, 4)
    assert np.array_equal(frame, again_frame) and pose == again_pose
    if part == 'randomize_motion':
        assert pose != other_pose
    else:
        assert not np.array_equal(frame, other_frame)
    assert measure_line(frame).seen


def test_line_width_spans_its_range(track):
    dark = []
    with FwmrSimulation(track, SimConfig(randomize_line_width=True)) as sim:
        for seed in range(8):
            sim.reset(seed=seed)
            dark.append(int(np.count_nonzero(sim.render()[..., 0] < 128)))
    assert max(dark) > 2.0 * min(dark)


def test_floor_parts_need_the_fast_renderer():
    for part in ('randomize_line_width', 'randomize_floor'):
        with pytest.raises(ValueError, match="need renderer 'fast'"):
            SimConfig(renderer='tiny', **{part: True})


def test_a_track_files_own_image_is_the_floor(tmp_path, track):
    saved = save_track_yaml(builtin_track('oval'), tmp_path / 'oval.yaml', resolution=0.004)
    plain = load_track_yaml(saved)
    picture = np.array(Image.open(saved.with_suffix('.png')))
    document = yaml.safe_load(saved.read_text())
    x, y, yaw = document['start']
    # A grey stain, lighter than the line threshold, 0.24 m ahead of the start, 5 cm left.
    stain_x = x + 0.24 * np.cos(yaw) - 0.05 * np.sin(yaw)
    stain_y = y + 0.24 * np.sin(yaw) + 0.05 * np.cos(yaw)
    col = round((stain_x - document['origin'][0]) / 0.004)
    row = picture.shape[0] - round((stain_y - document['origin'][1]) / 0.004)
    picture[row - 8:row + 8, col - 8:col + 8] = 150
    Image.fromarray(picture).save(saved.with_suffix('.png'))
    stained = load_track_yaml(saved)
    assert stained.floor is not None and stained.floor.resolution == 0.004
    assert np.allclose(stained.centreline, plain.centreline)
    frames = []
    for loaded in (plain, stained):
        with FwmrSimulation(loaded, SimConfig()) as sim:
            frames.append(sim.render())
    # The stain is 6.4 cm square: about 90 x 90 camera pixels at the image centre.
    grey = [np.count_nonzero(np.abs(frame[..., 0].astype(int) - 150) < 10) for frame in frames]
    assert grey[1] - grey[0] > 4000
    assert measure_line(frames[1]).seen
