"""The /line_error + /line_camera/moment_error -> LineMeasurement adapter, on messages alone."""

import math

from builtin_interfaces.msg import Time
from line_camera.measurement_codec import measurement_from_msgs
from line_camera.perception import LineMeasurement
from line_follow_contract.message_codecs import encode_line_error
from std_msgs.msg import Header

HEADER = Header(stamp=Time(sec=3, nanosec=5), frame_id='camera_optical_frame')


def test_both_messages_give_back_what_line_camera_measured():
    measured = LineMeasurement(seen=True, error_px=-35.0, setpoint_x=205.0, feedback_x=240.0,
                               rect=(180, 200, 50, 160), centroid_x=222.5)
    line = encode_line_error(HEADER, measured.error_px, measured.setpoint_x, True)
    moment = encode_line_error(HEADER, measured.centroid_error_px, measured.centroid_x, True)
    decoded = measurement_from_msgs(line, moment)
    assert (decoded.seen, decoded.error_px, decoded.setpoint_x) == (True, -35.0, 205.0)
    assert (decoded.feedback_x, decoded.centroid_x) == (240.0, 222.5)
    assert decoded.centroid_error_px == measured.centroid_error_px and decoded.rect is None


def test_without_the_moment_or_with_a_lost_line_the_unknowns_are_nan():
    line = encode_line_error(HEADER, 12.0, 252.0, True)
    alone = measurement_from_msgs(line)
    assert alone.seen and alone.error_px == 12.0
    assert math.isnan(alone.centroid_error_px) and math.isnan(alone.feedback_x)
    lost = measurement_from_msgs(encode_line_error(HEADER, math.nan, math.nan, False),
                                 encode_line_error(HEADER, math.nan, math.nan, False))
    assert not lost.seen and math.isnan(lost.error_px) and math.isnan(lost.centroid_error_px)


def test_a_malformed_message_reads_as_a_lost_line():
    line = encode_line_error(HEADER, 12.0, 252.0, True)
    line.point.x = math.inf  # claims seen, carries no error
    moment = encode_line_error(HEADER, 4.0, 244.0, True)
    moment.point.x = math.nan
    decoded = measurement_from_msgs(line, moment)
    assert not decoded.seen and math.isnan(decoded.error_px)
    assert math.isnan(decoded.centroid_x)
