#!/usr/bin/env python3
"""
Cost of the line perception per 480 x 360 frame: median and p95 over 1000 frames.

    python benchmarks/perception_benchmark.py [--frames 1000]

Measures, on synthetic rgb frames (straight lines, corners both ways, noise; 50 different frames
in turn): ``measure_line``, ``preprocess_state``, ``image_to_ndarray`` of an rgb8 message, the
two together as ``LinePerception.process``, and the whole ``LineCameraNode`` image callback
(conversion, perception, building and publishing the four messages) with no subscriber
matched, i.e. without DDS transport.
"""

import argparse
import platform
import time

import cv2
from line_camera.line_camera_node import LineCameraNode
from line_camera.perception import (LinePerception, measure_line, PerceptionConfig,
                                    preprocess_state)
from line_camera.synthetic import line_frame, vertical_line
from line_follow_contract.image_conversion import image_to_ndarray, ndarray_to_image
import numpy as np
import rclpy
from std_msgs.msg import Header


def frames(count: int = 50) -> list:
    """Return ``count`` different 480 x 360 rgb frames."""
    rng = np.random.default_rng(0)
    result = []
    for index in range(count):
        x = float(rng.uniform(60, 420))
        kind = index % 3
        if kind == 0:
            points = vertical_line(x)
        else:
            side = 1 if kind == 1 else -1
            corner_y = float(rng.uniform(60, 250))
            points = [(x, 370), (x, corner_y), (x + side * 300, corner_y - 40)]
        result.append(line_frame(points, line_width=int(rng.integers(25, 55)),
                                 floor_level=int(rng.integers(150, 235)),
                                 line_level=int(rng.integers(10, 60)), noise_sigma=4.0,
                                 seed=index))
    return result


def timed(function, inputs, repetitions: int) -> np.ndarray:
    """Return the wall time (s) of ``function(inputs[i % len])`` for each repetition."""
    for item in inputs[:10]:
        function(item)  # warm-up
    times = np.empty(repetitions)
    for index in range(repetitions):
        item = inputs[index % len(inputs)]
        started = time.perf_counter()
        function(item)
        times[index] = time.perf_counter() - started
    return times


def main() -> None:
    """Print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--frames', type=int, default=1000, help='frames timed per figure')
    options = parser.parse_args()
    images = frames()
    header = Header(frame_id='camera_optical')
    messages = [ndarray_to_image(image, 'rgb8', header) for image in images]
    config = PerceptionConfig()
    perception = LinePerception(config)
    rclpy.init()
    node = LineCameraNode()
    try:
        figures = [
            ('measure_line (rgb in)', timed(lambda f: measure_line(f, config), images,
                                            options.frames)),
            ('preprocess_state (rgb in)', timed(preprocess_state, images, options.frames)),
            ('LinePerception.process (both)', timed(perception.process, images,
                                                    options.frames)),
            ('image_to_ndarray (rgb8 msg)', timed(image_to_ndarray, messages, options.frames)),
            ('node callback, no DDS', timed(node.on_image, messages, options.frames)),
        ]
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    print(f'perception per 480x360 frame, {options.frames} frames each '
          f'({platform.processor() or platform.machine()}, OpenCV {cv2.__version__}, '
          f'{cv2.getNumThreads()} OpenCV threads, downscale {config.downscale})')
    print(f'{"":32s} {"median":>10s} {"p95":>10s}')
    for name, times in figures:
        median, p95 = np.percentile(times, [50, 95]) * 1e3
        print(f'{name:32s} {median:8.3f} ms {p95:8.3f} ms')


if __name__ == '__main__':
    main()
