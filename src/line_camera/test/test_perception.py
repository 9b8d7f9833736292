"""The line error and the DQN state on synthetic frames with known geometry."""

import dataclasses
import math

import cv2
from line_camera.perception import (annotate, LineMeasurement, LinePerception, measure_line,
                                    PerceptionConfig, preprocess_state)
from line_camera.synthetic import add_specks, line_frame, vertical_line
import numpy as np
import pytest

CONFIG = PerceptionConfig()
# The rectangle's edges fall on multiples of ``downscale`` source columns: its centre is within
# downscale / 2 px of the line's true centre (pixel column c has centre c + 0.5).
TOLERANCE_PX = CONFIG.downscale / 2.0


def true_error(centre_column: float, width: int = 480) -> float:
    """Return the error of a line centred on pixel column ``centre_column``, 480-px scale."""
    return (centre_column + 0.5 - width / 2.0) * 480.0 / width


@pytest.mark.parametrize('centre', [20, 100, 180, 239, 240, 241, 300, 333, 460])
def test_error_of_a_straight_line_is_its_offset_from_the_centre(centre):
    measurement = measure_line(line_frame(vertical_line(centre)))
    assert measurement.seen
    assert measurement.feedback_x == 240.0
    assert measurement.error_px == pytest.approx(true_error(centre), abs=TOLERANCE_PX)
    assert measurement.setpoint_x == pytest.approx(centre + 0.5, abs=TOLERANCE_PX)
    assert measurement.error_px == measurement.setpoint_x - measurement.feedback_x
    x, y, w, h = measurement.rect
    assert (y, h) == (0, 360)
    assert x <= centre - 19 and x + w >= centre + 20 and w <= 44
    # A straight band's centroid is its centre too.
    assert measurement.centroid_x == pytest.approx(centre + 0.5, abs=TOLERANCE_PX)


@pytest.mark.parametrize('width, height', [(640, 480), (320, 240), (960, 360)])
@pytest.mark.parametrize('offset_480', [-150.0, -30.0, 0.0, 90.0])
def test_error_is_scaled_to_a_480_px_frame(width, height, offset_480):
    centre = int(round(width / 2 + offset_480 * width / 480))
    measurement = measure_line(line_frame(vertical_line(centre, height), width, height,
                                          line_width=width // 12))
    assert measurement.feedback_x == 240.0
    scaled_tolerance = TOLERANCE_PX * 480.0 / width + 0.5
    assert measurement.error_px == pytest.approx(true_error(centre, width),
                                                 abs=scaled_tolerance)


def test_the_sign_says_which_side_the_line_is_on():
    assert measure_line(line_frame(vertical_line(400))).error_px > 0.0
    assert measure_line(line_frame(vertical_line(80))).error_px < 0.0


# The paper's Figure 6: (a) the line turns right ahead, (b) left, (c) straight. The rectangle
# covering the line grows toward the corner, so its centre moves toward the corner.
RIGHT_CORNER = [(240, 370), (240, 150), (470, 150)]
LEFT_CORNER = [(480 - x, y) for x, y in RIGHT_CORNER]
RIGHT_CURVE = [(240 + 200 * (1 - math.cos(t)), 370 - 330 * math.sin(t))
               for t in np.linspace(0, math.pi / 2.2, 30)]


@pytest.mark.parametrize('points, side', [(RIGHT_CORNER, 1), (LEFT_CORNER, -1),
                                          (RIGHT_CURVE, 1)])
def test_figure_6_corners_move_the_setpoint_toward_the_corner(points, side):
    measurement = measure_line(line_frame(points))
    x, y, w, h = measurement.rect
    xs = [px for px, _ in points]
    # The rectangle covers the whole visible line, corner included.
    assert x <= max(0, min(xs) - 20) + 2 and x + w >= min(480, max(xs) + 20) - 2
    expected_centre = (max(x, 0) + min(x + w, 480)) / 2.0
    assert measurement.setpoint_x == pytest.approx(expected_centre)
    assert side * measurement.error_px > 60.0
    # The centroid weighs the straight part too: it moves toward the corner less far.
    assert 0.0 < side * measurement.centroid_error_px < side * measurement.error_px


def test_corner_cases_mirror_each_other():
    right = measure_line(line_frame(RIGHT_CORNER))
    left = measure_line(line_frame(LEFT_CORNER))
    assert right.error_px == pytest.approx(-left.error_px, abs=2 * TOLERANCE_PX)


def test_straight_perspective_trapezoid_is_centred():
    frame = np.full((360, 480, 3), 220, np.uint8)
    cv2.fillPoly(frame, [np.array([[215, 360], [265, 360], [250, 0], [230, 0]])], (30, 30, 30))
    assert measure_line(frame).error_px == pytest.approx(0.0, abs=TOLERANCE_PX)


@pytest.mark.parametrize('frame', [
    line_frame([]),
    line_frame([], noise_sigma=12.0),
    line_frame([], floor_level=128, noise_sigma=6.0),
    line_frame([], floor_level=5, noise_sigma=2.0),
    np.zeros((360, 480, 3), np.uint8),
    np.full((360, 480, 3), 255, np.uint8),
], ids=['plain', 'noisy', 'grey-noisy', 'dark-noisy', 'black', 'white'])
def test_a_frame_without_a_line_reports_lost(frame):
    measurement = measure_line(frame)
    assert not measurement.seen
    assert math.isnan(measurement.error_px) and math.isnan(measurement.setpoint_x)
    assert math.isnan(measurement.centroid_x) and measurement.rect is None
    assert measurement.feedback_x == 240.0


def test_specks_alone_are_no_line():
    assert not measure_line(add_specks(line_frame([]), 60, size=5)).seen


def test_specks_beside_the_line_are_ignored():
    clean_frame = line_frame(vertical_line(300))
    specked_frame = add_specks(clean_frame, 80, size=5)
    # Specks touching the line would be part of it: keep them 8 px clear of its edges.
    corridor = slice(300 - 20 - 8, 300 + 20 + 8)
    specked_frame[:, corridor] = clean_frame[:, corridor]
    assert (specked_frame != clean_frame).any()
    clean, specked = measure_line(clean_frame), measure_line(specked_frame)
    assert specked.rect == clean.rect
    assert specked.error_px == clean.error_px


def test_a_line_smaller_than_min_blob_area_is_a_speck():
    stub = line_frame([(240, 200), (240, 208)], line_width=8)  # 8 x 16 px
    assert not measure_line(stub).seen
    assert measure_line(stub, dataclasses.replace(CONFIG, min_blob_area=50)).seen


def scaled_lighting(frame: np.ndarray, factor: float) -> np.ndarray:
    """Return ``frame`` as a brighter or darker scene would show it (clipped at 255)."""
    return np.clip(frame.astype(np.float32) * factor, 0, 255).astype(np.uint8)


def lighting_gradient(frame: np.ndarray) -> np.ndarray:
    """Return ``frame`` lit from the left: 100 % at the left edge, 55 % at the right."""
    ramp = np.linspace(1.0, 0.55, frame.shape[1], dtype=np.float32)[None, :, None]
    return (frame.astype(np.float32) * ramp).astype(np.uint8)


@pytest.mark.parametrize('relight', [
    lambda f: scaled_lighting(f, 0.5), lambda f: scaled_lighting(f, 1.5),
    lambda f: scaled_lighting(f, 0.15), lighting_gradient,
], ids=['x0.5', 'x1.5', 'x0.15', 'gradient'])
def test_lighting_changes_do_not_move_the_error(relight):
    frame = line_frame(vertical_line(170), noise_sigma=4.0)
    reference = measure_line(frame)
    measurement = measure_line(relight(frame))
    assert measurement.seen
    assert measurement.error_px == pytest.approx(reference.error_px, abs=TOLERANCE_PX)


@pytest.mark.parametrize('floor, line', [(128, 30), (90, 20), (230, 110)])
def test_grey_floors_and_grey_lines_are_still_measured(floor, line):
    frame = line_frame(vertical_line(350), floor_level=floor, line_level=line, noise_sigma=4.0)
    measurement = measure_line(frame)
    assert measurement.seen
    assert measurement.error_px == pytest.approx(true_error(350), abs=TOLERANCE_PX)


def test_a_weak_shade_below_the_contrast_floor_is_not_a_line():
    faint = line_frame(vertical_line(300), floor_level=200, line_level=170, noise_sigma=3.0)
    assert not measure_line(faint).seen
    assert measure_line(faint, dataclasses.replace(CONFIG, min_contrast=0.1)).seen


def test_fixed_threshold_finds_only_pixels_darker_than_it():
    frame = line_frame(vertical_line(120), line_level=90)
    fixed = dataclasses.replace(CONFIG, threshold='fixed', fixed_threshold=100)
    measurement = measure_line(frame, fixed)
    assert measurement.error_px == pytest.approx(true_error(120), abs=TOLERANCE_PX)
    darker = dataclasses.replace(fixed, fixed_threshold=90)
    assert not measure_line(frame, darker).seen


def test_region_of_interest_limits_the_rows_searched():
    config = dataclasses.replace(CONFIG, roi_top=0.5)
    measurement = measure_line(line_frame(RIGHT_CORNER), config)
    x, y, w, h = measurement.rect
    assert y >= 180 and y + h <= 360
    # Only the straight part lies below the corner: no shift toward it.
    assert measurement.error_px == pytest.approx(true_error(240), abs=TOLERANCE_PX)
    above = dataclasses.replace(CONFIG, roi_bottom=0.3)
    assert not measure_line(line_frame([(240, 370), (240, 200)]), above).seen


@pytest.mark.parametrize('downscale', [1, 2, 3, 6])
def test_other_work_resolutions_give_the_same_error(downscale):
    config = dataclasses.replace(CONFIG, downscale=downscale)
    measurement = measure_line(line_frame(vertical_line(301)), config)
    assert measurement.error_px == pytest.approx(true_error(301), abs=downscale / 2.0 + 0.5)


def test_grey_and_rgb_inputs_agree():
    frame = line_frame(RIGHT_CORNER, noise_sigma=5.0)
    assert measure_line(frame) == measure_line(cv2.cvtColor(frame, cv2.COLOR_RGB2GRAY))
    assert measure_line(frame) == measure_line(frame[:, :, :1])


@pytest.mark.parametrize('shape', [(1, 1), (1, 7), (7, 1), (2, 3), (5, 5), (1, 1000),
                                   (1000, 1)])
def test_tiny_and_thin_frames_give_a_measurement_and_a_state(shape):
    perception = LinePerception(dataclasses.replace(CONFIG, min_blob_area=1))
    for gray in (np.zeros(shape, np.uint8), np.full(shape, 255, np.uint8),
                 np.random.default_rng(0).integers(0, 256, shape, dtype=np.uint8)):
        measurement, state = perception.process(gray)
        assert measurement.feedback_x == 240.0
        assert state.shape == (84, 84)


@pytest.mark.parametrize('image', [np.zeros((10, 10, 3), np.float32),
                                   np.zeros((10, 10, 4), np.uint8), np.zeros(10, np.uint8)])
def test_images_of_the_wrong_type_are_rejected_clearly(image):
    with pytest.raises(ValueError, match='expected'):
        measure_line(image)


@pytest.mark.parametrize('field, value', [('threshold', 'adaptive'), ('min_contrast', 1.0),
                                          ('min_blob_area', 0), ('roi_top', 0.6),
                                          ('downscale', 0), ('fixed_threshold', 300)])
def test_impossible_settings_are_rejected_naming_the_field(field, value):
    settings = {'roi_bottom': 0.5} if field == 'roi_top' else {}
    with pytest.raises(ValueError, match=field):
        PerceptionConfig(**{field: value}, **settings)


def test_state_is_84x84_grey_resized_with_inter_area():
    frame = line_frame(RIGHT_CORNER, noise_sigma=5.0)
    state = preprocess_state(frame)
    assert state.shape == (84, 84) and state.dtype == np.uint8
    gray = cv2.cvtColor(frame, cv2.COLOR_RGB2GRAY)
    half = cv2.resize(gray, (240, 180), interpolation=cv2.INTER_AREA)
    np.testing.assert_array_equal(state, cv2.resize(half, (84, 84),
                                                    interpolation=cv2.INTER_AREA))
    # The same picture as one INTER_AREA resize from the full frame, up to resampling.
    one_stage = cv2.resize(gray, (84, 84), interpolation=cv2.INTER_AREA)
    difference = np.abs(state.astype(int) - one_stage)
    assert difference.mean() < 1.0 and difference.max() <= 25
    np.testing.assert_array_equal(preprocess_state(gray), state)
    assert preprocess_state(frame, size=42).shape == (42, 42)
    # The line stays dark and the floor light in the state.
    assert state[80, 42] < 60 and state[80, 5] > 180


def test_line_perception_gives_both_outputs_of_one_frame():
    frame = line_frame(LEFT_CORNER, noise_sigma=5.0)
    perception = LinePerception(dataclasses.replace(CONFIG, state_size=64))
    measurement, state = perception.process(frame)
    assert measurement == measure_line(frame, perception.config)
    np.testing.assert_array_equal(state, preprocess_state(frame, 64))


def test_annotate_draws_on_a_copy():
    frame = line_frame(RIGHT_CORNER)
    original = frame.copy()
    measurement = measure_line(frame)
    drawn = annotate(frame, measurement)
    np.testing.assert_array_equal(frame, original)
    assert drawn.shape == frame.shape
    x, y, w, h = measurement.rect
    assert tuple(drawn[y + h // 2, x]) == (0, 255, 0)
    lost = annotate(frame, LineMeasurement(False, math.nan, math.nan, 240.0, None))
    assert not np.array_equal(lost, frame)
