"""
The simulator core with real PyBullet physics: motion, limits, determinism, ground truth.

Motion tolerance: over 2 s of a constant command, distance and heading change are within 5 %
of what the commanded Twist integrates to (straight, in-place turns both ways, an arc), at
several headings.
"""

import math

from fwmr_sim.simulation import FwmrSimulation, JOIN_START_RANGE, SimConfig
from fwmr_sim.track import Track
import numpy as np
import pytest

MOTION_TOLERANCE = 0.05
HEADINGS = tuple(math.pi * k / 4.0 for k in range(-4, 4))


def wrap(angle: float) -> float:
    return math.atan2(math.sin(angle), math.cos(angle))


def drive(sim, linear_x, angular_z, seconds):
    """Drive a constant command; return (distance m, heading change rad, poses)."""
    poses = [sim.pose]
    for _ in range(round(seconds / sim.config.control_period)):
        sim.step(linear_x, angular_z)
        poses.append(sim.pose)
    turned = sum(wrap(b[2] - a[2]) for a, b in zip(poses, poses[1:]))
    distance = math.hypot(poses[-1][0] - poses[0][0], poses[-1][1] - poses[0][1])
    return distance, turned, poses


@pytest.mark.parametrize('yaw', HEADINGS)
def test_straight_line_matches_the_command(sim, yaw):
    sim.reset(pose=(0.3, -0.2, yaw))
    distance, turned, poses = drive(sim, 0.2, 0.0, 2.0)
    assert distance == pytest.approx(0.4, rel=MOTION_TOLERANCE)
    assert abs(turned) < 0.02
    heading = math.atan2(poses[-1][1] - poses[0][1], poses[-1][0] - poses[0][0])
    assert abs(wrap(heading - yaw)) < 0.02
    assert sim.body_state().linear_velocity[0] == pytest.approx(0.2, rel=MOTION_TOLERANCE)


@pytest.mark.parametrize('yaw', HEADINGS)
@pytest.mark.parametrize('angular_z', (0.5, -0.5))
def test_turn_in_place_matches_the_command(sim, yaw, angular_z):
    sim.reset(pose=(0.3, -0.2, yaw))
    distance, turned, _ = drive(sim, 0.0, angular_z, 2.0)
    assert turned == pytest.approx(2.0 * angular_z, rel=MOTION_TOLERANCE)
    assert distance < 0.05


def test_arc_matches_the_command(sim):
    sim.reset(pose=(0.3, -0.2, 0.4))
    distance, turned, _ = drive(sim, 0.2, 0.5, 2.0)
    assert turned == pytest.approx(1.0, rel=MOTION_TOLERANCE)
    radius = 0.2 / 0.5
    assert distance == pytest.approx(2.0 * radius * math.sin(0.5), rel=MOTION_TOLERANCE)


def test_huge_commands_are_clipped_to_the_speed_limits(sim):
    sim.reset(pose=(0.0, 0.0, 0.0))
    drive(sim, 1e12, 0.0, 1.0)
    assert sim.body_state().linear_velocity[0] == pytest.approx(
        sim.config.max_linear_speed, rel=MOTION_TOLERANCE)
    sim.reset(pose=(0.0, 0.0, 0.0))
    _, turned, _ = drive(sim, 0.0, -1e12, 1.0)
    assert sim.body_state().angular_velocity[2] == pytest.approx(
        -sim.config.max_angular_speed, rel=0.1)


@pytest.mark.parametrize('command', [(math.nan, 0.0), (0.1, math.inf), (-math.inf, math.nan)])
def test_non_finite_commands_raise_and_change_nothing(sim, command):
    sim.reset()
    sim.step(0.2, 0.0)
    before = (sim.pose, sim.sim_time)
    with pytest.raises(ValueError):
        sim.step(*command)
    assert (sim.pose, sim.sim_time) == before


def test_a_step_advances_exactly_one_control_period(track):
    config = SimConfig(control_period=0.05, physics_rate=60.0)
    assert config.substeps == 3
    with FwmrSimulation(track, config) as sim:
        for _ in range(7):
            sim.step(0.1, 0.0)
        assert sim.sim_time == pytest.approx(0.35, abs=1e-12)
        assert sim.steps == 7
        distance, _, _ = drive(sim, 0.1, 0.0, 1.0)
        assert distance == pytest.approx(0.1, rel=MOTION_TOLERANCE)
        sim.reset()
        assert sim.sim_time == 0.0


def trajectory(sim, seed, commands):
    sim.reset(seed=seed, random_start=True)
    poses = [sim.pose]
    for linear_x, angular_z in commands:
        sim.step(linear_x, angular_z)
        poses.append(sim.pose)
    return np.array(poses)


def test_same_seed_and_commands_give_the_same_trajectory(sim, track):
    commands = np.random.default_rng(1).uniform((-0.2, -2.0), (0.5, 2.0), size=(40, 2))
    first = trajectory(sim, 11, commands)
    trajectory(sim, 12, commands[::-1])
    again = trajectory(sim, 11, commands)
    with FwmrSimulation(track) as fresh:
        fresh_run = trajectory(fresh, 11, commands)
    np.testing.assert_array_equal(first, again)
    np.testing.assert_array_equal(first, fresh_run)
    other_seed = trajectory(sim, 13, commands)
    assert np.abs(other_seed - first).max() > 0.01


def test_random_starts_lie_on_the_line(sim, track):
    config = sim.config
    sim.reset(seed=5)
    starts = []
    for _ in range(20):
        sim.reset(random_start=True)
        x, y, yaw = sim.pose
        arc_length, lateral = track.nearest(x, y)
        assert abs(lateral) <= config.start_lateral_noise + 0.005
        assert abs(wrap(yaw - track.pose_at(arc_length)[2])) <= config.start_yaw_noise + 0.05
        starts.append(arc_length)
    # Spread along the whole loop, not clustered at the start.
    assert np.ptp(starts) > track.length / 2.0
    sim.reset()
    assert sim.pose == pytest.approx(track.start, abs=1e-6)


def test_a_start_before_the_join_lies_on_the_line_before_it_and_elsewhere_is_random():
    teardrop = Track('teardrop', [(0.0, 0.0), (3.0, 0.0), (0.0, 0.6)])
    with FwmrSimulation(teardrop, SimConfig()) as sim:
        distances = []
        for seed in range(12):
            sim.reset(seed=seed, random_start=True, before_join=True)
            x, y, yaw = sim.pose
            arc_length, lateral = teardrop.nearest(x, y)
            assert abs(lateral) < 1e-6
            assert yaw == pytest.approx(teardrop.pose_at(arc_length)[2], abs=1e-6)
            distances.append(teardrop.join_s - arc_length)
        assert min(distances) >= JOIN_START_RANGE[0] - 1e-6
        assert max(distances) <= JOIN_START_RANGE[1] + 1e-6
        assert np.ptp(distances) > 0.5
        # deterministic for a seed
        sim.reset(seed=3, before_join=True)
        first = sim.pose
        sim.reset(seed=3, before_join=True)
        assert sim.pose == pytest.approx(first)


def test_before_join_on_a_track_without_one_is_the_start_it_would_be_without(sim, track):
    assert track.join_s is None
    for random_start in (False, True):
        sim.reset(seed=4, random_start=random_start)
        expected = sim.pose
        sim.reset(seed=4, random_start=random_start, before_join=True)
        assert sim.pose == pytest.approx(expected)


def test_progress_is_signed_and_continuous_across_the_seam(sim, track):
    sim.reset()
    assert sim.ground_truth().progress_m == 0.0
    drive(sim, 0.2, 0.0, 1.0)
    truth = sim.ground_truth()
    assert truth.progress_m == pytest.approx(0.2, rel=MOTION_TOLERANCE)
    assert truth.laps == 0 and truth.lap_fraction == pytest.approx(0.2 / track.length, rel=0.05)
    # The start is arc length 0: backwards crosses the seam to arc length ~ length.
    sim.reset()
    drive(sim, -0.2, 0.0, 1.0)
    assert sim.ground_truth().progress_m == pytest.approx(-0.2, rel=MOTION_TOLERANCE)
    assert sim.ground_truth().laps == 0


def circle_track(radius: float = 0.5) -> Track:
    angles = np.linspace(0.0, 2.0 * math.pi, 629, endpoint=False)
    points = np.stack([radius * np.sin(angles), radius * (1.0 - np.cos(angles))], axis=1)
    return Track('circle', points, start=(0.0, 0.0, 0.0))


def test_a_full_lap_counts_and_cross_track_follows_the_line():
    track = circle_track()
    with FwmrSimulation(track) as sim:
        speed, progress = 0.3, []
        while sim.ground_truth().progress_m < 1.1 * track.length:
            x, y, yaw = sim.pose
            arc_length, lateral = track.nearest(x, y)
            heading_error = wrap(yaw - track.pose_at(arc_length)[2])
            sim.step(speed, speed / 0.5 - 4.0 * lateral - 2.0 * heading_error)
            progress.append(sim.ground_truth().progress_m)
            assert sim.steps < 200, 'the lap takes too long'
        truth = sim.ground_truth()
        assert truth.laps == 1
        assert truth.lap_fraction == pytest.approx(truth.progress_m / track.length)
        steps = np.diff(progress)
        assert steps.min() > 0.0 and steps.max() < 2.0 * speed * sim.config.control_period
        # On the line, the camera footprint lies ahead along the tangent: outside this
        # left-turning circle, so right of the line (negative) by sqrt(R^2 + L^2) - R.
        ahead = sim.config.camera_forward + (sim.config.camera_height
                                             / math.tan(sim.config.camera_tilt))
        assert truth.cross_track_m == pytest.approx(-(math.hypot(0.5, ahead) - 0.5), abs=0.02)


def test_config_rejects_bad_values():
    with pytest.raises(ValueError, match='control_period'):
        SimConfig(control_period=0.0)
    with pytest.raises(ValueError, match='renderer'):
        SimConfig(renderer='opengl')
    with pytest.raises(ValueError, match='horizon'):
        SimConfig(camera_tilt=0.4, camera_vertical_fov=1.0)
    with pytest.raises(ValueError, match='randomize_floor'):
        SimConfig(renderer='tiny', randomize_floor=True)
