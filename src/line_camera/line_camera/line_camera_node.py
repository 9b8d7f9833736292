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

from dataclasses import dataclass
import sys
from typing import List, Optional

from geometry_msgs.msg import PointStamped
from line_camera.perception import (annotate, LineMeasurement, LinePerception,
                                    PerceptionConfig)
from line_follow_contract.image_conversion import (image_to_mono, image_to_rgb,
                                                   ImageConversionError, ndarray_to_image)
from line_follow_contract.message_codecs import encode_line_error
from line_follow_contract.parameters import declare
from line_follow_contract.runtime import run_node, ThrottledErrorLog
from line_follow_contract.settings import parameter_table, setting, Settings
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data, QoSProfile
from sensor_msgs.msg import Image

NODE_NAME = 'line_camera'
IMAGE_TOPIC = 'camera/image_raw'
LINE_ERROR_TOPIC = 'line_error'
MOMENT_ERROR_TOPIC = 'line_camera/moment_error'
STATE_TOPIC = 'line_camera/state'
DEBUG_TOPIC = 'line_camera/debug_image'
ERROR_QOS = QoSProfile(depth=10)


@dataclass(frozen=True)
class LineCameraSettings(Settings):
    """The node's own settings; the perception's are ``PerceptionConfig``."""

    queue_depth: int = setting(2, 'frames queued for processing; older ones are dropped', 1, 5)
    error_log_interval: float = setting(
        5.0, 'seconds between two log lines about one kind of bad frame', 0.1, 3600.0)


PARAMETERS = parameter_table(PerceptionConfig, LineCameraSettings)


class LineCameraNode(Node):
    """Line perception: /camera/image_raw in; /line_error, the DQN state, a debug image out."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self.perception = LinePerception(declare(self, PerceptionConfig))
        settings = declare(self, LineCameraSettings)
        self._bad_frames = ThrottledErrorLog(self.get_logger().warning,
                                             settings.error_log_interval)
        self.frames_processed = 0
        self.frames_skipped = 0
        self._error_pub = self.create_publisher(PointStamped, LINE_ERROR_TOPIC, ERROR_QOS)
        self._moment_pub = self.create_publisher(PointStamped, MOMENT_ERROR_TOPIC, ERROR_QOS)
        self._state_pub = self.create_publisher(Image, STATE_TOPIC, qos_profile_sensor_data)
        self._debug_pub = self.create_publisher(Image, DEBUG_TOPIC, qos_profile_sensor_data)
        image_qos = QoSProfile(depth=settings.queue_depth,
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
        self._error_pub.publish(encode_line_error(msg.header, measurement.error_px,
                                                  measurement.setpoint_x, measurement.seen))
        if self._moment_pub.get_subscription_count() > 0:
            self._moment_pub.publish(encode_line_error(
                msg.header, measurement.centroid_error_px, measurement.centroid_x,
                measurement.seen))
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
