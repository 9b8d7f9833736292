"""Tests of fwmr_sim.track: the Track geometry, nearest points, reversal, rasters."""

import math

from fwmr_sim.builtin_tracks import builtin_track
from fwmr_sim.track import Track, TrackError
import numpy as np
import pytest
from track_checks import turning_angles


def circle_track(radius=1.0, count=2000):
    """Counter-clockwise circle around the origin starting at (radius, 0)."""
    angles = np.arange(count) * (2.0 * math.pi / count)
    return Track('circle', np.stack([radius * np.cos(angles), radius * np.sin(angles)], axis=1))


def square_track():
    """Counter-clockwise 2 m square given by its four corners, starting at (-1, -1)."""
    return Track('square4', [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)])


def brute_force_nearest(points, x, y):
    """Return distance from (x, y) to a closed polyline and arc length of the foot, slowly."""
    a = points
    b = np.roll(points, -1, axis=0)
    best = (math.inf, 0.0)
    walked = 0.0
    for (ax, ay), (bx, by) in zip(a, b):
        length = math.hypot(bx - ax, by - ay)
        t = min(1.0, max(0.0, ((x - ax) * (bx - ax) + (y - ay) * (by - ay)) / length ** 2))
        distance = math.hypot(x - ax - t * (bx - ax), y - ay - t * (by - ay))
        if distance < best[0]:
            best = (distance, walked + t * length)
        walked += length
    return best


def test_circle_length_pose_and_wrap():
    track = circle_track()
    assert track.length == pytest.approx(2000 * 2.0 * math.sin(math.pi / 2000), rel=1e-12)
    assert track.start[:2] == pytest.approx((1.0, 0.0))
    assert track.start[2] == pytest.approx(math.pi / 2.0, abs=2e-3)
    x, y, yaw = track.pose_at(track.length / 4.0)
    assert (x, y) == pytest.approx((0.0, 1.0), abs=1e-5)
    assert yaw == pytest.approx(math.pi, abs=2e-3) or yaw == pytest.approx(-math.pi, abs=2e-3)
    assert track.pose_at(track.length + 0.3) == pytest.approx(track.pose_at(0.3))
    assert track.pose_at(-0.3) == pytest.approx(track.pose_at(track.length - 0.3))
    xs, ys, _ = track.pose_at(np.linspace(0.0, track.length, 7))
    assert np.hypot(xs, ys) == pytest.approx(np.ones(7), abs=1e-5)


def test_circle_cross_track_sign_and_progress():
    track = circle_track()
    # Counter-clockwise: the centre is left of the track direction, outside is right.
    assert track.cross_track_error(0.9, 0.0) == pytest.approx(0.1, abs=1e-5)
    assert track.cross_track_error(1.2, 0.0) == pytest.approx(-0.2, abs=1e-5)
    assert track.progress(0.0, 1.3) == pytest.approx(track.length / 4.0, abs=1e-4)
    # Inside the polygon the feet lie beside the vertex (0, -1), 0.5 sin(pi / 2000) away.
    assert track.progress(0.0, -0.5) == pytest.approx(0.75 * track.length, abs=1e-3)
    # Facing against the track the robot's own left is the other side.
    assert track.cross_track_error(0.9, 0.0, yaw=math.pi / 2.0) > 0.0
    assert track.cross_track_error(0.9, 0.0, yaw=-math.pi / 2.0) < 0.0


def test_square_corners_geometry():
    track = square_track()
    assert track.length == pytest.approx(8.0)
    assert track.pose_at(1.0) == pytest.approx((0.0, -1.0, 0.0))
    assert track.pose_at(3.5) == pytest.approx((1.0, 0.5, math.pi / 2.0))
    s, lateral = track.nearest(0.0, -0.8)
    assert (s, lateral) == pytest.approx((1.0, 0.2))
    assert track.nearest(0.0, -1.3) == pytest.approx((1.0, -0.3))
    # Beyond a corner the corner itself is nearest, and it is on the right of the line.
    s, lateral = track.nearest(1.3, -1.4)
    assert s == pytest.approx(2.0)
    assert lateral == pytest.approx(-0.5)
    assert track.cross_track_error(0.0, -0.8, yaw=math.pi) == pytest.approx(-0.2)
    assert track.bounds(0.1) == pytest.approx((-1.1125, -1.1125, 1.1125, 1.1125))


def test_open_track_clamps():
    track = Track('bar', [(0.0, 0.0), (1.0, 0.0), (2.0, 0.0)], closed=False)
    assert track.length == pytest.approx(2.0)
    assert track.pose_at(5.0)[:2] == pytest.approx((2.0, 0.0))
    assert track.pose_at(-1.0)[:2] == pytest.approx((0.0, 0.0))
    assert track.progress(3.0, 0.5) == pytest.approx(2.0)


@pytest.mark.parametrize('centreline', [
    [(0.0, 0.0), (1.0, 0.0)],
    [(0.0, 0.0), (1.0, 0.0), (1.0, 0.0), (0.0, 0.0)],
    [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (1.0, 1.0, 0.0)],
    [(0.0, 0.0), (1.0, math.nan), (1.0, 1.0)],
])
def test_bad_centreline_is_rejected(centreline):
    with pytest.raises(TrackError):
        Track('bad', centreline)


def test_bad_width_and_start_are_rejected():
    with pytest.raises(TrackError, match='line_width'):
        Track('bad', [(0, 0), (1, 0), (1, 1)], line_width=0.0)
    with pytest.raises(TrackError, match='start'):
        Track('bad', [(0, 0), (1, 0), (1, 1)], start=(0.0, math.inf, 0.0))
    with pytest.raises(TrackError, match='start'):
        Track('bad', [(0, 0), (1, 0), (1, 1)], start=(0.0, 0.0))


def test_centreline_is_read_only_copy():
    points = np.array([(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)])
    track = Track('tri', points)
    points[0] = (5.0, 5.0)
    assert track.centreline[0] == pytest.approx((0.0, 0.0))
    with pytest.raises(ValueError):
        track.centreline[0, 0] = 1.0


def test_nearest_matches_brute_force():
    track = builtin_track('default')
    rng = np.random.default_rng(7)
    xmin, ymin, xmax, ymax = track.bounds(1.5)
    # Many points near the line, some anywhere, some off the search grid.
    s = rng.uniform(0.0, track.length, 80)
    x, y, yaw = track.pose_at(s)
    offset = rng.normal(0.0, 0.05, 80)
    queries = np.concatenate([
        np.stack([x - np.sin(yaw) * offset, y + np.cos(yaw) * offset], axis=1),
        np.stack([rng.uniform(xmin, xmax, 30), rng.uniform(ymin, ymax, 30)], axis=1)])
    points = track.centreline
    arrays = track.nearest(queries[:, 0], queries[:, 1])
    for index, (qx, qy) in enumerate(queries):
        distance, along = brute_force_nearest(points, qx, qy)
        s_found, lateral = track.nearest(qx, qy)
        assert abs(lateral) == pytest.approx(distance, abs=1e-9)
        fx, fy, _ = track.pose_at(s_found)
        assert math.hypot(fx - qx, fy - qy) == pytest.approx(distance, abs=1e-9)
        assert s_found == pytest.approx(along, abs=1e-6) or distance > 0.3
        assert (arrays[0][index], arrays[1][index]) == pytest.approx((s_found, lateral))


def test_reversed_swaps_direction():
    track = builtin_track('default')
    back = track.reversed()
    assert back.name == 'reversed:default'
    assert back.length == pytest.approx(track.length)
    assert back.start[:2] == pytest.approx(track.start[:2])
    assert abs(math.remainder(back.start[2] - track.start[2] - math.pi, 2.0 * math.pi)) < 1e-9
    # Driving along the original direction: progress grows here, shrinks on the reversed.
    x0, y0, _ = track.pose_at(1.0)
    x1, y1, _ = track.pose_at(1.2)
    assert track.progress(x1, y1) - track.progress(x0, y0) == pytest.approx(0.2)
    assert back.progress(x1, y1) - back.progress(x0, y0) == pytest.approx(-0.2)
    assert back.progress(x0, y0) == pytest.approx(track.length - 1.0)
    probe = (x0, y0 + 0.05)
    assert track.cross_track_error(*probe) == pytest.approx(-back.cross_track_error(*probe))
    twice = back.reversed()
    assert twice.name == 'default'
    assert np.array_equal(twice.centreline, track.centreline)
    assert np.sum(turning_angles(track.centreline)) == pytest.approx(2.0 * math.pi)
    assert np.sum(turning_angles(back.centreline)) == pytest.approx(-2.0 * math.pi)


def test_rasterize_paints_line_with_its_width():
    track = builtin_track('square')
    resolution = 0.005
    image, (origin_x, origin_y) = track.rasterize(resolution, margin=0.25,
                                                  floor_value=200, line_value=10)
    height, width = image.shape
    assert set(np.unique(image)) == {10, 200}
    assert (origin_x, origin_y) == pytest.approx(track.bounds(0.25)[:2])
    assert width * resolution == pytest.approx(2.5 + 0.025 + 0.5, abs=resolution)

    def pixel(x, y):
        return image[height - 1 - int((y - origin_y) / resolution),
                     int((x - origin_x) / resolution)]

    for s in np.linspace(0.0, track.length, 40, endpoint=False):
        x, y, _ = track.pose_at(s)
        assert pixel(x, y) == 10
    assert pixel(0.0, 0.0) == 200
    assert pixel(0.0, -1.25 + 0.05) == 200
    column = image[:, int((0.3 - origin_x) / resolution)]
    assert np.count_nonzero(column == 10) == 2 * round(0.025 / resolution)
    smooth, _ = track.rasterize(resolution, antialias=True)
    assert len(np.unique(smooth)) > 2


def test_rasterize_rejects_huge_raster():
    with pytest.raises(TrackError, match='megapixel'):
        builtin_track('oval').rasterize(1e-5)


def test_a_join_is_the_middle_of_a_turn_of_more_than_120_degrees_within_20_cm():
    # A thin triangle: its 169-degree corner at (3, 0) is a join; the 90- and 101-degree ones
    # are not.
    triangle = Track('teardrop', [(0.0, 0.0), (3.0, 0.0), (0.0, 0.6)])
    assert triangle.join_s == pytest.approx(3.0, abs=0.01)
    assert triangle.reversed().join_s == pytest.approx(triangle.length - 3.0, abs=0.01)
    assert square_track().join_s is None
    assert circle_track(radius=0.1).join_s is None
