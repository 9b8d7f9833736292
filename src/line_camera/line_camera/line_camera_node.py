"""
The perception node: camera frames in; the line error, the DQN state and a debug view out.

Subscribes ``/camera/image_raw`` (sensor QoS, a short queue so that a flood drops frames instead
of growing memory). For every readable frame publishes, with the frame's own header, the state
first (what a lockstep trainer waits for):

* ``/line_error`` (``geometry_msgs/PointStamped``): ``point.x`` the paper's error
  ``X_setpoint - X_feedback`` in px of a 480-px-wide frame (NaN when lost), ``point.y`` the
  setpoint x (NaN when lost), ``point.z`` 1.0 when the line is seen, 0.0 when lost;
* ``/line_camera/moment_error`` (same layout): the image-moment error ``centroid_x -
  X_feedback``, ``point.y`` the centroid x; what the VNS baseline servoes on; only while
  someone subscribes;
* ``/line_camera/state`` (``sensor_msgs/Image`` mono8, 84 x 84): the DQN state;
* ``/line_camera/debug_image`` (rgb8): the frame with the rectangle, setpoint and feedback
  drawn, only while someone subscribes (drawing costs more than measuring).

A frame that cannot be read (unsupported encoding, inconsistent sizes) is skipped; each kind of
error is logged when first seen and then at most once per ``error_log_interval`` with a count.
"""

import math
import sys
import time
from typing import Callable, Dict, List, Optional

from geometry_msgs.msg import PointStamped
from line_camera.image_conversion import (image_to_mono, image_to_rgb, ImageConversionError,
                                          ndarray_to_image)
from line_camera.node_runner import run_node
from line_camera.parameters import declare_parameters
from line_camera.perception import (annotate, LineMeasurement, LinePerception,
                                    PerceptionConfig)
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data, QoSProfile
from sensor_msgs.msg import Image
from std_msgs.msg import Header

NODE_NAME = 'line_camera'
IMAGE_TOPIC = 'camera/image_raw'
LINE_ERROR_TOPIC = 'line_error'
MOMENT_ERROR_TOPIC = 'line_camera/moment_error'
STATE_TOPIC = 'line_camera/state'
DEBUG_TOPIC = 'line_camera/debug_image'
ERROR_QOS = QoSProfile(depth=10)

_PERCEPTION = PerceptionConfig()
# name: (default, description, (low, high) or None)
PARAMETERS = {
    'threshold': (_PERCEPTION.threshold, "line threshold: 'otsu' (follows the frame's own "
                  "brightness) or 'fixed' (pixels darker than fixed_threshold)", None),
    'fixed_threshold': (_PERCEPTION.fixed_threshold, "grey level of the 'fixed' threshold",
                        (0, 255)),
    'min_contrast': (_PERCEPTION.min_contrast, 'no line unless the floor is brighter than the '
                     'line by this fraction of the floor level (Weber contrast)', (0.0, 0.99)),
    'min_contrast_levels': (_PERCEPTION.min_contrast_levels, 'no line unless the floor is '
                            'brighter than the line by this many grey levels', (0.0, 255.0)),
    'min_blob_area': (_PERCEPTION.min_blob_area, 'smallest line component (px of a '
                      '480-px-wide frame); smaller dark specks are ignored', (1, 1_000_000)),
    'roi_top': (_PERCEPTION.roi_top, 'first row searched for the line, fraction of the height '
                '(0 = top)', (0.0, 1.0)),
    'roi_bottom': (_PERCEPTION.roi_bottom, 'end of the rows searched, fraction of the height '
                   '(1 = bottom)', (0.0, 1.0)),
    'reference_width': (_PERCEPTION.reference_width, 'errors are reported in px of a frame '
                        'this wide (the paper: 480)', (1, 100_000)),
    'state_size': (_PERCEPTION.state_size, 'side of the square mono8 DQN state (px)', (8, 1024)),
    'downscale': (_PERCEPTION.downscale, 'detect the line at 1/downscale of the resolution '
                  '(edges quantised to downscale px)', (1, 16)),
    'queue_depth': (2, 'frames queued for processing; older ones are dropped', (1, 5)),
    'error_log_interval': (5.0, 'seconds between two log lines about one kind of bad frame',
                           (0.1, 3600.0)),
}
PERCEPTION_PARAMETERS = ('threshold', 'fixed_threshold', 'min_contrast', 'min_contrast_levels',
                         'min_blob_area', 'roi_top', 'roi_bottom', 'reference_width',
                         'state_size', 'downscale')


class ThrottledErrorLog:
    """
    Count errors by kind and log each kind at most once per interval.

    The first error of a kind is logged at once; later ones are counted and the count is
    logged with the latest message once ``interval`` seconds have passed since the last line.
    """

    def __init__(self, log: Callable[[str], None], interval: float,
                 clock: Callable[[], float] = time.monotonic):
        self._log = log
        self._interval = interval
        self._clock = clock
        self._last_logged: Dict[str, float] = {}
        self._unlogged: Dict[str, int] = {}

    def report(self, kind: str, message: str) -> None:
        """Count one error of ``kind``; log it if this kind has been quiet long enough."""
        count = self._unlogged.get(kind, 0) + 1
        now = self._clock()
        last = self._last_logged.get(kind)
        if last is not None and now - last < self._interval:
            self._unlogged[kind] = count
            return
        if last is None:
            self._log(f'skipping bad frame ({kind}): {message}')
        else:
            self._log(f'skipped {count} bad frame(s) ({kind}) in the last {now - last:.1f} s; '
                      f'latest: {message}')
        self._last_logged[kind] = now
        self._unlogged[kind] = 0


def error_message(header: Header, error_px: float, x: float, seen: bool) -> PointStamped:
    """Return a ``/line_error``-layout message: x error, y position, z seen (1.0 / 0.0)."""
    msg = PointStamped(header=header)
    msg.point.x = error_px if seen else math.nan
    msg.point.y = x if seen else math.nan
    msg.point.z = 1.0 if seen else 0.0
    return msg


class LineCameraNode(Node):
    """Line perception: /camera/image_raw in; /line_error, the DQN state, a debug image out."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        values = declare_parameters(self, PARAMETERS)
        self.perception = LinePerception(
            PerceptionConfig(**{name: values[name] for name in PERCEPTION_PARAMETERS}))
        self._bad_frames = ThrottledErrorLog(self.get_logger().warning,
                                             values['error_log_interval'])
        self.frames_processed = 0
        self.frames_skipped = 0
        self._error_pub = self.create_publisher(PointStamped, LINE_ERROR_TOPIC, ERROR_QOS)
        self._moment_pub = self.create_publisher(PointStamped, MOMENT_ERROR_TOPIC, ERROR_QOS)
        self._state_pub = self.create_publisher(Image, STATE_TOPIC, qos_profile_sensor_data)
        self._debug_pub = self.create_publisher(Image, DEBUG_TOPIC, qos_profile_sensor_data)
        image_qos = QoSProfile(depth=values['queue_depth'],
                               history=qos_profile_sensor_data.history,
                               reliability=qos_profile_sensor_data.reliability,
                               durability=qos_profile_sensor_data.durability)
        self.create_subscription(Image, IMAGE_TOPIC, self.on_image, image_qos)

    def on_image(self, msg: Image) -> Optional[LineMeasurement]:
        """Measure one frame and publish the results; return the measurement (None: skipped)."""
        try:
            gray = image_to_mono(msg)
        except ImageConversionError as error:
            self.frames_skipped += 1
            self._bad_frames.report(error.kind, str(error))
            return None
        measurement, state = self.perception.process(gray)
        # What a lockstep controller waits for goes out first; the feature most graphs do not
        # use only when someone listens (every message costs the lockstep loop time).
        self._state_pub.publish(ndarray_to_image(state, 'mono8', msg.header))
        self._error_pub.publish(error_message(msg.header, measurement.error_px,
                                              measurement.setpoint_x, measurement.seen))
        if self._moment_pub.get_subscription_count() > 0:
            self._moment_pub.publish(error_message(msg.header, measurement.centroid_error_px,
                                                   measurement.centroid_x, measurement.seen))
        if self._debug_pub.get_subscription_count() > 0:
            debug = annotate(image_to_rgb(msg), measurement, self.perception.config)
            self._debug_pub.publish(ndarray_to_image(debug, 'rgb8', msg.header))
        self.frames_processed += 1
        return measurement


def main(args: Optional[List[str]] = None) -> int:
    """Run the perception node until Ctrl-C; exit 1 with one error line on a bad setting."""
    return run_node(NODE_NAME, LineCameraNode, args, summary=LineCameraNode.__doc__,
                    parameters=PARAMETERS)


if __name__ == '__main__':
    sys.exit(main())
