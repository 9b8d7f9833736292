"""The message codecs, on message objects alone: stamps, line error and track error."""

import math

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PointStamped
from line_follow_contract.message_codecs import (decode_line_error, decode_track_error,
                                                 encode_line_error, encode_track_error,
                                                 LineError, stamp_from_ns, stamp_to_ns,
                                                 TrackError)
import pytest
from std_msgs.msg import Header


def header(nanoseconds: int = 12_300_000_001) -> Header:
    return Header(stamp=stamp_from_ns(nanoseconds), frame_id='camera_optical')


@pytest.mark.parametrize('nanoseconds', [0, 1, 999_999_999, 1_000_000_000, 12_300_000_001,
                                         2**31 * 1_000_000_000 - 1])
def test_stamps_round_trip_through_integer_nanoseconds(nanoseconds):
    stamp = stamp_from_ns(nanoseconds)
    assert 0 <= stamp.nanosec < 1_000_000_000
    assert stamp_to_ns(stamp) == nanoseconds


def test_a_stamp_counts_seconds_and_nanoseconds():
    assert stamp_to_ns(Time(sec=3, nanosec=250)) == 3_000_000_250


def test_a_seen_line_error_keeps_error_position_and_header():
    msg = encode_line_error(header(), -42.5, 197.5, True)
    assert (msg.point.x, msg.point.y, msg.point.z) == (-42.5, 197.5, 1.0)
    assert msg.header.frame_id == 'camera_optical'
    assert decode_line_error(msg) == LineError(12_300_000_001, True, -42.5, 197.5)


def test_a_lost_line_is_encoded_as_nan_and_zero_whatever_the_values():
    msg = encode_line_error(header(), 10.0, 250.0, False)
    assert math.isnan(msg.point.x) and math.isnan(msg.point.y) and msg.point.z == 0.0
    decoded = decode_line_error(msg)
    assert not decoded.seen and not decoded.malformed
    assert math.isnan(decoded.error_px) and math.isnan(decoded.position_px)


@pytest.mark.parametrize('z, x, seen, malformed', [
    (1.0, 5.0, True, False),
    (0.6, 5.0, True, False),
    (0.5, 5.0, False, False),
    (0.0, 5.0, False, False),
    (1.0, math.nan, False, True),
    (1.0, math.inf, False, True),
    (1.0, -math.inf, False, True),
])
def test_seen_means_z_above_one_half_and_a_finite_error(z, x, seen, malformed):
    msg = PointStamped(header=header())
    msg.point.x, msg.point.y, msg.point.z = x, 240.0, z
    decoded = decode_line_error(msg)
    assert (decoded.seen, decoded.malformed) == (seen, malformed)
    assert (decoded.error_px == x) if seen else math.isnan(decoded.error_px)


def test_track_error_round_trips_cross_track_progress_and_laps():
    msg = encode_track_error(header(5), -0.012, 3.5, 2)
    assert (msg.point.x, msg.point.y, msg.point.z) == (-0.012, 3.5, 2.0)
    assert decode_track_error(msg) == TrackError(5, -0.012, 3.5, 2.0)
