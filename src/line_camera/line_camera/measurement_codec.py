"""Adapter: ``/line_error`` and ``/line_camera/moment_error`` messages to a LineMeasurement."""

import math
from typing import Optional

from geometry_msgs.msg import PointStamped
from line_follow_contract.message_codecs import decode_line_error

from .perception import LineMeasurement


def measurement_from_msgs(line_error: PointStamped,
                          moment_error: Optional[PointStamped] = None) -> LineMeasurement:
    """
    Return the LineMeasurement that line_camera published as these messages of one frame.

    The rectangle (``rect``) is not sent: it is None. Without ``moment_error`` the centroid and
    the feedback x are unknown (NaN); a malformed message reads as a lost line, as
    ``decode_line_error`` reads it.
    """
    line = decode_line_error(line_error)
    feedback_x = centroid_x = math.nan
    if moment_error is not None:
        moment = decode_line_error(moment_error)
        if moment.seen:
            centroid_x = moment.position_px
            feedback_x = moment.position_px - moment.error_px
    return LineMeasurement(seen=line.seen, error_px=line.error_px, setpoint_x=line.position_px,
                           feedback_x=feedback_x, rect=None, centroid_x=centroid_x)
