"""LineFollowingTask: the simulator and the line perception in one process."""

import math

from fwmr_sim.builtin_tracks import builtin_track
from fwmr_sim.simulation import SimConfig
from line_camera.perception import measure_line, PerceptionConfig, preprocess_state
from line_error_monitor.task import LineFollowingTask
import numpy as np
import pytest


@pytest.fixture(scope='module')
def task():
    with LineFollowingTask(builtin_track('default'), SimConfig(), PerceptionConfig()) as task:
        yield task


def test_observations_are_the_frame_seen_through_the_perception(task):
    observation = task.reset()
    assert observation.sim_time == 0.0
    assert observation.frame.shape == (360, 480, 3) and observation.frame.dtype == np.uint8
    assert observation.measurement == measure_line(observation.frame)
    np.testing.assert_array_equal(observation.state, preprocess_state(observation.frame))
    assert observation.state.shape == (84, 84)
    assert observation.measurement.seen and abs(observation.measurement.error_px) < 5.0
    assert observation.ground_truth == task.simulation.ground_truth()
    for step in range(1, 4):
        observation = task.step(0.2, 0.0)
        assert observation.sim_time == pytest.approx(0.1 * step)
    assert observation.ground_truth.progress_m == pytest.approx(0.06, rel=0.1)


def test_seeded_random_resets_repeat(task):
    first = task.reset(seed=4, random_start=True)
    second = task.reset(seed=4, random_start=True)
    np.testing.assert_array_equal(first.frame, second.frame)
    assert first.ground_truth == second.ground_truth


def test_non_finite_commands_raise(task):
    task.reset()
    with pytest.raises(ValueError):
        task.step(math.nan, 0.0)
