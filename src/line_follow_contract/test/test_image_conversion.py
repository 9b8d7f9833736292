"""The Image <-> ndarray adapter, on message objects alone (no DDS)."""

import sys

import cv2
from line_follow_contract.image_conversion import (image_to_mono, image_to_ndarray,
                                                   image_to_rgb, ImageConversionError,
                                                   ndarray_to_image, state_to_ndarray)
import numpy as np
import pytest
from sensor_msgs.msg import Image
from std_msgs.msg import Header

HEIGHT, WIDTH = 5, 7


@pytest.fixture
def rgb():
    """Return a small rgb image whose every byte differs from its neighbours."""
    return np.random.default_rng(1).integers(0, 256, (HEIGHT, WIDTH, 3), dtype=np.uint8)


def padded_message(pixels: np.ndarray, encoding: str, padding: int,
                   big_endian: bool = False) -> Image:
    """Build a message by hand with ``padding`` junk bytes at the end of every row."""
    height, width = pixels.shape[:2]
    if pixels.dtype == np.uint16:
        pixels = pixels.astype('>u2' if big_endian else '<u2')
    rows = pixels.reshape(height, -1).view(np.uint8)
    junk = np.full((height, padding), 0xAB, dtype=np.uint8)
    data = np.hstack([rows, junk])
    return Image(height=height, width=width, encoding=encoding, is_bigendian=big_endian,
                 step=data.shape[1], data=data.tobytes())


@pytest.mark.parametrize('encoding, channels', [('rgb8', 3), ('bgr8', 3), ('rgba8', 4),
                                                ('bgra8', 4), ('mono8', 1)])
@pytest.mark.parametrize('padding', [0, 3])
def test_8bit_encodings_read_back_exactly_with_and_without_padding(encoding, channels, padding):
    shape = (HEIGHT, WIDTH) if channels == 1 else (HEIGHT, WIDTH, channels)
    pixels = np.random.default_rng(2).integers(0, 256, shape, dtype=np.uint8)
    result = image_to_ndarray(padded_message(pixels, encoding, padding))
    assert result.dtype == np.uint8
    np.testing.assert_array_equal(result, pixels)


@pytest.mark.parametrize('encoding', ['mono16', '16UC1'])
@pytest.mark.parametrize('big_endian', [False, True])
@pytest.mark.parametrize('padding', [0, 2, 3])
def test_16bit_encodings_honour_byte_order_and_padding(encoding, big_endian, padding):
    pixels = np.random.default_rng(3).integers(0, 65536, (HEIGHT, WIDTH), dtype=np.uint16)
    msg = padded_message(pixels, encoding, padding, big_endian)
    result = image_to_ndarray(msg)
    assert result.dtype == np.uint16 and result.dtype.isnative
    np.testing.assert_array_equal(result, pixels)
    np.testing.assert_array_equal(image_to_mono(msg), (pixels >> 8).astype(np.uint8))


def test_read_is_a_view_of_the_message_buffer(rgb):
    msg = padded_message(rgb, 'rgb8', 5)
    result = image_to_ndarray(msg)
    assert np.shares_memory(result, np.frombuffer(msg.data, dtype=np.uint8))


def test_rgb_and_mono_views_of_every_encoding(rgb):
    gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    for encoding, pixels in (('rgb8', rgb), ('bgr8', rgb[:, :, ::-1]),
                             ('rgba8', np.dstack([rgb, np.full(rgb.shape[:2], 9, np.uint8)])),
                             ('bgra8', np.dstack([rgb[:, :, ::-1],
                                                  np.full(rgb.shape[:2], 9, np.uint8)]))):
        msg = padded_message(np.ascontiguousarray(pixels), encoding, 1)
        np.testing.assert_array_equal(image_to_rgb(msg), rgb, err_msg=encoding)
        # OpenCV's integer grey conversion may round differently from channel order to order.
        assert np.abs(image_to_mono(msg).astype(int) - gray).max() <= 1, encoding
    mono = padded_message(gray, 'mono8', 2)
    np.testing.assert_array_equal(image_to_mono(mono), gray)
    np.testing.assert_array_equal(image_to_rgb(mono), np.dstack([gray] * 3))


@pytest.mark.parametrize('encoding, shape, dtype', [
    ('rgb8', (HEIGHT, WIDTH, 3), np.uint8), ('bgra8', (HEIGHT, WIDTH, 4), np.uint8),
    ('mono8', (HEIGHT, WIDTH), np.uint8), ('mono16', (HEIGHT, WIDTH), np.uint16)])
def test_ndarray_to_image_round_trips_with_header(encoding, shape, dtype):
    pixels = np.random.default_rng(4).integers(0, np.iinfo(dtype).max, shape, dtype=dtype)
    header = Header(frame_id='camera_optical')
    header.stamp.sec, header.stamp.nanosec = 12, 345
    msg = ndarray_to_image(pixels, encoding, header)
    assert msg.header == header
    assert (msg.height, msg.width, msg.encoding) == (HEIGHT, WIDTH, encoding)
    assert msg.step * msg.height == len(msg.data) == pixels.nbytes
    assert bool(msg.is_bigendian) == (dtype == np.uint16 and sys.byteorder == 'big')
    np.testing.assert_array_equal(image_to_ndarray(msg), pixels)


def test_ndarray_to_image_packs_a_non_contiguous_array(rgb):
    view = rgb[:, ::2]
    np.testing.assert_array_equal(image_to_ndarray(ndarray_to_image(view, 'rgb8')), view)


def test_mono8_accepts_a_single_channel_third_axis():
    pixels = np.arange(HEIGHT * WIDTH, dtype=np.uint8).reshape(HEIGHT, WIDTH, 1)
    np.testing.assert_array_equal(image_to_ndarray(ndarray_to_image(pixels, 'mono8')),
                                  pixels[:, :, 0])


def _error_of(call) -> ImageConversionError:
    with pytest.raises(ImageConversionError) as caught:
        call()
    return caught.value


def test_unsupported_encoding_is_named(rgb):
    msg = padded_message(rgb, 'rgb8', 0)
    msg.encoding = 'yuv422'
    error = _error_of(lambda: image_to_ndarray(msg))
    assert error.kind == 'unsupported_encoding'
    assert 'yuv422' in str(error) and 'rgb8' in str(error)
    assert isinstance(error, ValueError)
    assert _error_of(lambda: ndarray_to_image(rgb, 'jpeg')).kind == 'unsupported_encoding'


@pytest.mark.parametrize('height, width', [(0, WIDTH), (HEIGHT, 0), (0, 0)])
def test_zero_size_is_rejected(height, width):
    msg = Image(height=height, width=width, encoding='rgb8', step=width * 3, data=b'')
    error = _error_of(lambda: image_to_ndarray(msg))
    assert error.kind == 'zero_size' and 'zero size' in str(error)


def test_step_smaller_than_a_row_is_rejected(rgb):
    msg = padded_message(rgb, 'rgb8', 0)
    msg.step = WIDTH * 3 - 1
    msg.data = bytes(msg.step * HEIGHT)
    error = _error_of(lambda: image_to_ndarray(msg))
    assert error.kind == 'bad_step' and f'step {WIDTH * 3 - 1}' in str(error)


@pytest.mark.parametrize('change', [-1, -WIDTH * 3, +1])
def test_data_length_must_be_step_times_height(rgb, change):
    msg = padded_message(rgb, 'rgb8', 0)
    msg.data = bytes(len(msg.data) + change)
    error = _error_of(lambda: image_to_ndarray(msg))
    assert error.kind == 'data_size'
    assert f'{HEIGHT * WIDTH * 3 + change} bytes' in str(error)


def test_every_reader_rejects_what_image_to_ndarray_rejects(rgb):
    msg = padded_message(rgb, 'rgb8', 0)
    msg.data = bytes(3)
    for reader in (image_to_rgb, image_to_mono):
        assert _error_of(lambda: reader(msg)).kind == 'data_size'


@pytest.mark.parametrize('array, encoding', [
    (np.zeros((HEIGHT, WIDTH, 3), np.uint8), 'rgba8'),
    (np.zeros((HEIGHT, WIDTH, 3), np.float32), 'rgb8'),
    (np.zeros((HEIGHT, WIDTH), np.uint8), 'rgb8'),
    (np.zeros((HEIGHT, WIDTH), np.uint8), 'mono16'),
    (np.zeros((HEIGHT, WIDTH, 2), np.uint8), 'mono8')])
def test_ndarray_to_image_rejects_arrays_that_do_not_fit_the_encoding(array, encoding):
    error = _error_of(lambda: ndarray_to_image(array, encoding))
    assert error.kind == 'bad_array' and encoding in str(error)


def test_ndarray_to_image_rejects_an_empty_array():
    assert _error_of(lambda: ndarray_to_image(np.zeros((0, 4, 3), np.uint8), 'rgb8')
                     ).kind == 'zero_size'


def test_a_dqn_state_must_be_mono8_of_the_networks_size():
    state = np.arange(64 * 64, dtype=np.uint32).astype(np.uint8).reshape(64, 64)
    assert np.array_equal(state_to_ndarray(ndarray_to_image(state, 'mono8'), 64), state)
    with pytest.raises(ImageConversionError, match='expected 84x84') as wrong_size:
        state_to_ndarray(ndarray_to_image(state, 'mono8'), 84)
    assert wrong_size.value.kind == 'wrong_size'
    rgb = np.zeros((64, 64, 3), np.uint8)
    with pytest.raises(ImageConversionError, match="not 'rgb8'") as wrong_encoding:
        state_to_ndarray(ndarray_to_image(rgb, 'rgb8'), 64)
    assert wrong_encoding.value.kind == 'wrong_encoding'
