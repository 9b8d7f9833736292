"""
The graph's message layouts in code: stamps, ``/line_error`` and ``/ground_truth/track_error``.

Every node encodes and decodes these messages here, so the layout described in
docs/ARCHITECTURE.md ("Message conventions") has one implementation:

* a stamp names one frame for the whole run; consumers compare and pair stamps as integer
  nanoseconds (:func:`stamp_to_ns`, :func:`stamp_from_ns`);
* ``/line_error`` and ``/line_camera/moment_error`` (``PointStamped``): ``point.x`` the signed
  error in px of a 480-px-wide frame, ``point.y`` the line's x position (setpoint or centroid),
  ``point.z`` 1.0 when the line is seen, 0.0 when lost. The one rule for "seen" is
  :func:`decode_line_error`'s: ``z > 0.5`` and a finite error;
* ``/ground_truth/track_error`` (``PointStamped``): ``point.x`` the cross-track distance in m,
  ``point.y`` the progress in m since the episode start, ``point.z`` the laps completed.
"""

from dataclasses import dataclass
import math

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PointStamped
from std_msgs.msg import Header

NANOSECONDS_PER_SECOND = 1_000_000_000


def stamp_to_ns(stamp: Time) -> int:
    """Return a ``builtin_interfaces/Time`` as integer nanoseconds."""
    return stamp.sec * NANOSECONDS_PER_SECOND + stamp.nanosec


def stamp_from_ns(nanoseconds: int) -> Time:
    """Return the ``builtin_interfaces/Time`` of integer nanoseconds (>= 0)."""
    return Time(sec=nanoseconds // NANOSECONDS_PER_SECOND,
                nanosec=nanoseconds % NANOSECONDS_PER_SECOND)


@dataclass(frozen=True)
class LineError:
    """
    A decoded ``/line_error`` (or ``/line_camera/moment_error``) message.

    ``error_px`` and ``position_px`` are NaN unless ``seen``. ``malformed``: the message said
    the line is seen but its error is not a finite number (it decodes as lost).
    """

    stamp_ns: int
    seen: bool
    error_px: float
    position_px: float
    malformed: bool = False


def encode_line_error(header: Header, error_px: float, position_px: float,
                      seen: bool) -> PointStamped:
    """Return a ``/line_error``-layout message; a lost line gets NaN error and position."""
    msg = PointStamped(header=header)
    msg.point.x = float(error_px) if seen else math.nan
    msg.point.y = float(position_px) if seen else math.nan
    msg.point.z = 1.0 if seen else 0.0
    return msg


def decode_line_error(msg: PointStamped) -> LineError:
    """Decode a ``/line_error``-layout message; seen means ``z > 0.5`` and a finite error."""
    claimed = msg.point.z > 0.5
    seen = claimed and math.isfinite(msg.point.x)
    return LineError(stamp_to_ns(msg.header.stamp), seen,
                     msg.point.x if seen else math.nan, msg.point.y if seen else math.nan,
                     malformed=claimed and not seen)


@dataclass(frozen=True)
class TrackError:
    """A decoded ``/ground_truth/track_error`` message."""

    stamp_ns: int
    cross_track_m: float
    progress_m: float
    laps: float


def encode_track_error(header: Header, cross_track_m: float, progress_m: float,
                       laps: float) -> PointStamped:
    """Return a ``/ground_truth/track_error`` message (x cross-track, y progress, z laps)."""
    msg = PointStamped(header=header)
    msg.point.x = float(cross_track_m)
    msg.point.y = float(progress_m)
    msg.point.z = float(laps)
    return msg


def decode_track_error(msg: PointStamped) -> TrackError:
    """Decode a ``/ground_truth/track_error`` message."""
    return TrackError(stamp_to_ns(msg.header.stamp), msg.point.x, msg.point.y, msg.point.z)
