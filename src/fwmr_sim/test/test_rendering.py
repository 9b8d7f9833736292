"""
The camera geometry and the two renderers, checked on real renders of the default track.

Renderer agreement measure, at five poses (the start; approaching the sharpest left and the
sharpest right corner; off-centre and skewed on the straight; skewed inside the right corner):
the grey-level (BT.601) mean absolute difference between the 'fast' and the 'tiny' picture is
below 1.5 levels of 255; at least 97 % of the pixels are within 16 levels (the rest are the
line's edges: TinyRenderer samples the texture nearest-neighbour, the fast path bilinearly);
the line's darkness-weighted centre, row by row, is on average within 0.1 px (no geometric
shift between the two); ``measure_line`` finds the line in both with errors within 3 px.
Measured: 0.6 levels, 98.7 % within 16 levels, shift 0.01 px.
"""

import math
import tempfile

from fwmr_sim import robot
from fwmr_sim.rendering import FastFloorRenderer, RENDERERS
from fwmr_sim.simulation import FLOOR_GREY, FwmrSimulation, SimConfig
from line_camera.perception import measure_line, to_gray
import numpy as np
import pytest


def rest_pose(camera, x=0.0, y=0.0, yaw=0.0):
    """Return the camera pose of base_link resting at (x, y, yaw)."""
    rotation = np.array([[math.cos(yaw), -math.sin(yaw), 0.0],
                         [math.sin(yaw), math.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    return camera.pose_in_world(np.array([x, y, robot.WHEEL_RADIUS]), rotation)


def test_camera_sees_only_floor_in_the_documented_footprint():
    config = SimConfig()
    camera = config.camera_model()
    pose = rest_pose(camera)
    width, height = camera.width, camera.height
    corners = [camera.floor_point(pose, u, v) for u in (-0.5, width - 0.5)
               for v in (-0.5, height - 0.5)]
    assert all(corner is not None for corner in corners)
    lens = config.camera_forward
    near = camera.floor_point(pose, (width - 1) / 2.0, height - 0.5)[0] - lens
    far = camera.floor_point(pose, (width - 1) / 2.0, -0.5)[0] - lens
    assert near == pytest.approx(0.026, abs=0.003)
    assert far == pytest.approx(0.384, abs=0.005)
    centre = camera.footprint_centre(pose)
    assert centre == pytest.approx((lens + config.camera_height / math.tan(config.camera_tilt),
                                    0.0), abs=1e-9)
    row = (height - 1) / 2.0
    left, right = (camera.floor_point(pose, u, row) for u in (-0.5, width - 0.5))
    assert left[1] - right[1] == pytest.approx(0.34, abs=0.005)
    assert (left[1] - right[1]) / width == pytest.approx(0.00071, abs=0.00001)


def test_homography_and_ray_casting_agree():
    camera = SimConfig().camera_model()
    pose = rest_pose(camera, 0.3, -0.7, 2.1)
    homography = camera.floor_homography(pose)
    for u, v in ((0.0, 0.0), (479.0, 0.0), (123.4, 200.7), (479.0, 359.0), (240.0, 180.0)):
        x, y = camera.floor_point(pose, u, v)
        projected = homography @ np.array([x, y, 1.0])
        assert projected[:2] / projected[2] == pytest.approx((u, v), abs=1e-6)


def corner_arc_lengths(track):
    """Return the arc lengths 0.15 m before the sharpest left and the sharpest right turn."""
    arc_lengths = np.arange(0.0, track.length, 0.01)
    _, _, yaw_here = track.pose_at(arc_lengths)
    _, _, yaw_ahead = track.pose_at(arc_lengths + 0.35)
    turn = np.angle(np.exp(1j * (yaw_ahead - yaw_here)))
    return arc_lengths[np.argmax(turn)], arc_lengths[np.argmin(turn)]


def row_centroids(frame):
    """
    Return each row's darkness-weighted mean column and which rows show the whole line width.

    Rows where the line touches the image's side edges are left out: there the border cuts it.
    """
    darkness = 255.0 - to_gray(frame)
    darkness[darkness < 30.0] = 0.0
    weight = darkness.sum(axis=1)
    columns = darkness @ np.arange(frame.shape[1])
    inside = (weight > 0.0) & (darkness[:, :3].sum(axis=1) == 0.0) & (
        darkness[:, -3:].sum(axis=1) == 0.0)
    return columns / np.maximum(weight, 1e-9), inside


def mean_line_shift(first, second):
    """
    Return the mean shift (px) of the line from ``first`` to ``second`` across its run.

    Per image row, or per column where the line runs more across than down the image.
    """
    best = None
    for a, b in ((first, second), (first.transpose(1, 0, 2), second.transpose(1, 0, 2))):
        (a_centres, a_rows), (b_centres, b_rows) = row_centroids(a), row_centroids(b)
        rows = a_rows & b_rows
        if best is None or rows.sum() > best[0]:
            best = rows.sum(), np.mean(b_centres[rows] - a_centres[rows])
    assert best[0] > 50, 'too little of the line in view to compare'
    return best[1]


def test_fast_and_tiny_renderers_give_the_same_picture(track, sim):
    x, y, yaw = track.start
    left, right = corner_arc_lengths(track)
    in_curve = track.pose_at(right + 0.15)
    poses = [track.start, track.pose_at(left), track.pose_at(right),
             (x - 0.03 * math.sin(yaw), y + 0.03 * math.cos(yaw), yaw + 0.2),
             (in_curve[0], in_curve[1], in_curve[2] + 0.2)]
    with FwmrSimulation(track, SimConfig(renderer='tiny')) as tiny_sim:
        for pose in poses:
            sim.reset(pose=pose)
            tiny_sim.reset(pose=pose)
            fast_frame, tiny_frame = sim.render(), tiny_sim.render()
            assert fast_frame.shape == tiny_frame.shape == (360, 480, 3)
            difference = np.abs(to_gray(fast_frame).astype(int) - to_gray(tiny_frame))
            assert difference.mean() < 1.5, pose
            assert np.mean(difference <= 16) > 0.97, pose
            assert abs(mean_line_shift(fast_frame, tiny_frame)) < 0.1, pose
            fast_line, tiny_line = measure_line(fast_frame), measure_line(tiny_frame)
            assert fast_line.seen and tiny_line.seen, pose
            assert fast_line.error_px == pytest.approx(tiny_line.error_px, abs=3.0), pose


@pytest.mark.parametrize('renderer', RENDERERS)
def test_a_built_world_keeps_no_temporary_files(track, renderer, tmp_path, monkeypatch):
    # A simulator killed with SIGKILL deletes nothing, so its floor files must be gone by then.
    monkeypatch.setattr(tempfile, 'tempdir', str(tmp_path))
    with FwmrSimulation(track, SimConfig(renderer=renderer)) as simulation:
        assert list(tmp_path.iterdir()) == []
        assert measure_line(simulation.render()).seen


def expected_line_error(camera, pose, offset, line_width):
    """
    Return the paper's error (px) of a straight line ``offset`` m to the robot's right.

    The centre x of the bounding box of the line's two edges as the camera projects them,
    minus the image centre (in continuous pixel coordinates, as the perception counts).
    """
    homography = camera.floor_homography(pose)
    ahead = np.linspace(0.0, 1.0, 20001)
    edges = []
    for edge in (-line_width / 2.0, line_width / 2.0):
        points = np.stack([ahead, np.full_like(ahead, -offset + edge), np.ones_like(ahead)])
        projected = homography @ points
        u, v = projected[:2] / projected[2]
        inside = (v >= -0.5) & (v <= camera.height - 0.5) & (projected[2] > 0.0)
        edges.append(u[inside])
    edges = np.clip(np.concatenate(edges), -0.5, camera.width - 0.5)
    return (edges.min() + edges.max()) / 2.0 + 0.5 - camera.width / 2.0


@pytest.mark.parametrize('offset', (0.0, 0.02, -0.02, 0.05, -0.05))
def test_perception_on_rendered_frames_matches_the_camera_geometry(track, sim, offset):
    # The start lies mid-way along the longest straight, heading along it.
    x, y, yaw = track.start
    sim.reset(pose=(x - offset * math.sin(yaw), y + offset * math.cos(yaw), yaw))
    measurement = measure_line(sim.render())
    assert measurement.seen
    camera = sim.camera
    expected = expected_line_error(camera, rest_pose(camera), offset, track.line_width)
    # Robot left of the line (offset > 0): the line is right of the image centre (> 0).
    assert np.sign(measurement.error_px) == np.sign(round(expected))
    assert measurement.error_px == pytest.approx(expected, abs=3.0)
    if offset == 0.05:
        assert measurement.error_px > 40.0


def test_fast_renderer_shows_plain_floor_beyond_the_raster(sim):
    renderer = FastFloorRenderer(sim.camera, sim.floor)
    frame = renderer.render(rest_pose(sim.camera, 50.0, 50.0))
    assert np.all(frame == FLOOR_GREY)
    assert not measure_line(frame).seen


def test_floor_randomization_is_seeded_per_episode(track):
    with FwmrSimulation(track, SimConfig(randomize_floor=True)) as sim:
        sim.reset(seed=1)
        first = sim.render()
        sim.reset(seed=1)
        assert np.array_equal(sim.render(), first)
        sim.reset(seed=2)
        second = sim.render()
        sim.reset()
        third = sim.render()
    assert not np.array_equal(first, second)
    assert not np.array_equal(second, third)
    assert measure_line(first).seen and measure_line(second).seen and measure_line(third).seen


def test_floor_is_the_same_every_episode_by_default(sim):
    sim.reset(seed=1)
    first = sim.render()
    sim.reset(seed=2)
    assert np.array_equal(sim.render(), first)
