"""
The one ``sensor_msgs/Image`` <-> numpy adapter of the workspace.

Reads are zero-copy where the layout allows (``np.frombuffer`` over the message's buffer, then
strided views that skip the ``step`` padding); writes assign ``bytes`` to ``Image.data``, never
a list (a list of 518 400 ints costs ~30 ms, ``bytes`` ~0.15 ms).

Supported encodings: ``rgb8``, ``bgr8``, ``rgba8``, ``bgra8``, ``mono8`` and the 16-bit
``mono16`` / ``16UC1`` (either byte order, as ``is_bigendian`` says). Anything else, and a
message whose sizes disagree with each other, raises :class:`ImageConversionError`; its
``kind`` names the problem so callers can count and throttle each kind of bad frame.
"""

import sys
from typing import Optional

import cv2
import numpy as np
from sensor_msgs.msg import Image
from std_msgs.msg import Header

# encoding -> channels; every 8-bit encoding has one byte per channel.
CHANNELS_8BIT = {'rgb8': 3, 'bgr8': 3, 'rgba8': 4, 'bgra8': 4, 'mono8': 1}
ENCODINGS_16BIT = ('mono16', '16UC1')
SUPPORTED_ENCODINGS = tuple(CHANNELS_8BIT) + ENCODINGS_16BIT

TO_RGB = {'bgr8': cv2.COLOR_BGR2RGB, 'rgba8': cv2.COLOR_RGBA2RGB, 'bgra8': cv2.COLOR_BGRA2RGB,
          'mono8': cv2.COLOR_GRAY2RGB}
TO_MONO = {'rgb8': cv2.COLOR_RGB2GRAY, 'bgr8': cv2.COLOR_BGR2GRAY,
           'rgba8': cv2.COLOR_RGBA2GRAY, 'bgra8': cv2.COLOR_BGRA2GRAY}

NATIVE_BIG_ENDIAN = sys.byteorder == 'big'


class ImageConversionError(ValueError):
    """
    A message that cannot be read as an image, or an array that cannot become one.

    ``kind`` is one of ``'unsupported_encoding'``, ``'zero_size'``, ``'bad_step'``,
    ``'data_size'``, ``'bad_array'``, or for a DQN state ``'wrong_encoding'``, ``'wrong_size'``.
    """

    def __init__(self, kind: str, message: str):
        super().__init__(message)
        self.kind = kind


def _layout(encoding: str) -> tuple:
    """Return ``(channels, bytes per channel)`` of an encoding or raise for an unknown one."""
    if encoding in CHANNELS_8BIT:
        return CHANNELS_8BIT[encoding], 1
    if encoding in ENCODINGS_16BIT:
        return 1, 2
    raise ImageConversionError(
        'unsupported_encoding',
        f'unsupported image encoding {encoding!r}; supported: {", ".join(SUPPORTED_ENCODINGS)}')


def image_to_ndarray(msg: Image) -> np.ndarray:
    """
    Return the pixels of ``msg`` as an array in the message's own channel order.

    8-bit encodings give ``(H, W, C)`` uint8 (``(H, W)`` for mono8); mono16 / 16UC1 give
    ``(H, W)`` uint16 in native byte order (a copy only when the message's order differs).
    The result is a view of the message's buffer where possible: copy it before keeping it
    beyond the message's life if the message may be reused.
    """
    channels, depth = _layout(msg.encoding)
    height, width, step = msg.height, msg.width, msg.step
    if height == 0 or width == 0:
        raise ImageConversionError(
            'zero_size', f'{msg.encoding} image has zero size ({width} x {height})')
    row_bytes = width * channels * depth
    if step < row_bytes:
        raise ImageConversionError(
            'bad_step', f'{msg.encoding} image {width} x {height}: step {step} is smaller than '
            f'width * bytes per pixel = {row_bytes}')
    if len(msg.data) != step * height:
        raise ImageConversionError(
            'data_size', f'{msg.encoding} image {width} x {height}, step {step}: data has '
            f'{len(msg.data)} bytes, expected step * height = {step * height}')
    rows = np.frombuffer(msg.data, dtype=np.uint8).reshape(height, step)[:, :row_bytes]
    if depth == 2:
        pixels = rows.view('>u2' if msg.is_bigendian else '<u2')
        return pixels.astype(np.uint16, copy=False)
    if channels == 1:
        return rows
    return rows.reshape(height, width, channels)


def _mono16_to_mono8(pixels: np.ndarray) -> np.ndarray:
    return (pixels >> 8).astype(np.uint8)


def image_to_rgb(msg: Image) -> np.ndarray:
    """Return the image as ``(H, W, 3)`` uint8 rgb, whatever its supported encoding."""
    pixels = image_to_ndarray(msg)
    if msg.encoding == 'rgb8':
        return pixels
    if msg.encoding in ENCODINGS_16BIT:
        return cv2.cvtColor(_mono16_to_mono8(pixels), cv2.COLOR_GRAY2RGB)
    return cv2.cvtColor(pixels, TO_RGB[msg.encoding])


def image_to_mono(msg: Image) -> np.ndarray:
    """Return the image as ``(H, W)`` uint8 grey (16-bit images keep their high byte)."""
    pixels = image_to_ndarray(msg)
    if msg.encoding == 'mono8':
        return pixels
    if msg.encoding in ENCODINGS_16BIT:
        return _mono16_to_mono8(pixels)
    return cv2.cvtColor(pixels, TO_MONO[msg.encoding])


def state_to_ndarray(msg: Image, size: int) -> np.ndarray:
    """
    Return a DQN state image (``/line_camera/state``: mono8, ``size`` x ``size``) as uint8.

    Raises ImageConversionError (kind ``wrong_encoding`` or ``wrong_size``) for any other
    image: a network takes its own input size only.
    """
    if msg.encoding != 'mono8':
        raise ImageConversionError('wrong_encoding', f'a DQN state is mono8, not '
                                   f'{msg.encoding[:20]!r}')
    if (msg.width, msg.height) != (size, size):
        raise ImageConversionError('wrong_size', f'a DQN state of {msg.width}x{msg.height} px '
                                   f'(expected {size}x{size}: line_camera state_size and the '
                                   'network must agree)')
    return image_to_ndarray(msg)


def ndarray_to_image(array: np.ndarray, encoding: str,
                     header: Optional[Header] = None) -> Image:
    """
    Return a ``sensor_msgs/Image`` holding ``array`` (rows packed, no padding).

    ``array`` must match ``encoding``: ``(H, W, C)`` uint8 with C channels (``(H, W)`` or
    ``(H, W, 1)`` for mono8), ``(H, W)`` uint16 for mono16 / 16UC1 (written in native order).
    """
    channels, depth = _layout(encoding)
    dtype = np.uint16 if depth == 2 else np.uint8
    if array.ndim == 3 and channels == 1 and array.shape[2] == 1:
        array = array[:, :, 0]
    expected_ndim = 2 if channels == 1 else 3
    if (array.dtype != dtype or array.ndim != expected_ndim
            or (channels > 1 and array.shape[2] != channels)):
        raise ImageConversionError(
            'bad_array', f'cannot write a {array.dtype} array of shape {array.shape} as '
            f'{encoding}: expected {np.dtype(dtype).name} of shape '
            f'{"(H, W)" if channels == 1 else f"(H, W, {channels})"}')
    height, width = array.shape[:2]
    if height == 0 or width == 0:
        raise ImageConversionError('zero_size', f'cannot write an empty {encoding} image')
    msg = Image()
    if header is not None:
        msg.header = header
    msg.height = height
    msg.width = width
    msg.encoding = encoding
    msg.is_bigendian = depth == 2 and NATIVE_BIG_ENDIAN
    msg.step = width * channels * depth
    msg.data = np.ascontiguousarray(array).tobytes()
    return msg
