"""LineFollowingEnv: the Gymnasium contract over the real simulator and perception."""

from dqn_agent.config import DqnConfig
from dqn_agent.env import LineFollowingEnv
from gymnasium.utils.env_checker import check_env
import numpy as np
import pytest


PATIENCE = 5


@pytest.fixture(scope='module')
def env():
    """Return one environment on the default track (building a world takes a while)."""
    environment = LineFollowingEnv('default', DqnConfig(max_episode_steps=60,
                                                        lost_line_patience=PATIENCE))
    yield environment
    environment.close()


def test_passes_the_gymnasium_env_checker(env):
    check_env(env, skip_render_check=True)


def test_spaces_and_info(env):
    observation, info = env.reset(seed=1)
    assert env.observation_space.shape == (1, 84, 84)
    assert observation.shape == (1, 84, 84) and observation.dtype == np.uint8
    assert env.action_space.n == 3
    assert info['seen'] and abs(info['error_px']) < 100
    assert set(info) == {'error_px', 'seen', 'progress_m', 'laps', 'cross_track_m'}


def test_same_seed_same_start_and_random_starts_differ(env):
    first, _ = env.reset(seed=5)
    again, _ = env.reset(seed=5)
    other, _ = env.reset(seed=6)
    assert np.array_equal(first, again)
    assert not np.array_equal(first, other)


def test_forward_on_the_line_is_truncated_at_the_step_cap():
    config = DqnConfig(max_episode_steps=5, random_start=False, reward='corrected')
    with_cap = LineFollowingEnv('default', config)
    try:
        with_cap.reset(seed=0)
        results = [with_cap.step(1) for _ in range(5)]
    finally:
        with_cap.close()
    assert [result[3] for result in results] == [False] * 4 + [True]
    assert not any(result[2] for result in results)
    assert results[0][1] == 1.0  # F0.2 near the line: Table 2's +1
    assert results[-1][4]['progress_m'] > 0.05
    assert 'steps reached' in results[-1][4]['reason']


def test_turning_in_place_loses_the_line_and_terminates_after_the_patience(env):
    env.reset(seed=2)
    off_line_rewards = []
    for step in range(200):
        _, reward, terminated, truncated, info = env.step(0)
        if not info['seen'] or abs(info['error_px']) > 220:
            off_line_rewards.append(reward)
        if terminated or truncated:
            break
    assert terminated and not truncated
    # Every frame off the line costs -2; the one after the patience ends the episode.
    assert off_line_rewards == [-2.0] * (PATIENCE + 1)
    assert info['reason'].endswith(f'for {PATIENCE + 1} steps')
    assert info['seen'] == ('error_px' in info)
    assert step < 29 + PATIENCE


def test_frame_stack_observations():
    stacked = LineFollowingEnv('default', DqnConfig(frame_stack=3))
    try:
        observation, _ = stacked.reset(seed=0)
        assert observation.shape == (3, 84, 84)
        assert np.array_equal(observation[0], observation[2])  # first frame repeated
        moved, *_ = stacked.step(1)
        assert np.array_equal(moved[1], observation[2])
    finally:
        stacked.close()
