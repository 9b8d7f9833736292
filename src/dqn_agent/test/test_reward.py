"""Every row of the paper's Table 2, the corrected and precision variants, episode rules."""

import math

from dqn_agent.reward import (corrected_reward, episode_terminated, EpisodeRules,
                              paper_reward, precision_reward, reward_fn, turn_weight)
from line_follow_contract.actions import Action, PAPER_ACTIONS
import pytest

LEFT, FORWARD, RIGHT = PAPER_ACTIONS

# (previous action, signed error px, expected reward): Table 2 row by row, both signs,
# both edges of each band.
TABLE_2 = [
    # F0.2, error <= 80: +1
    (FORWARD, 0.0, 1.0), (FORWARD, 80.0, 1.0), (FORWARD, -80.0, 1.0), (FORWARD, 35.0, 1.0),
    # L0.5 / R0.5, error <= 80: -0.5
    (LEFT, 0.0, -0.5), (RIGHT, 80.0, -0.5), (LEFT, -80.0, -0.5), (RIGHT, -10.0, -0.5),
    # any action, 80 < error <= 120: +0.5
    (FORWARD, 80.5, 0.5), (LEFT, 120.0, 0.5), (RIGHT, -120.0, 0.5), (FORWARD, -100.0, 0.5),
    (LEFT, -81.0, 0.5), (RIGHT, 81.0, 0.5),
    # F0.2, 120 < error <= 220: -1
    (FORWARD, 120.5, -1.0), (FORWARD, 220.0, -1.0), (FORWARD, -220.0, -1.0),
    # L0.5 / R0.5, 120 < error <= 220: +0.5 (whichever way: the flaw)
    (LEFT, 150.0, 0.5), (RIGHT, 150.0, 0.5), (LEFT, -220.0, 0.5), (RIGHT, -121.0, 0.5),
    # any action, error > 220: -2
    (FORWARD, 220.5, -2.0), (LEFT, -300.0, -2.0), (RIGHT, 240.0, -2.0),
]


@pytest.mark.parametrize('action, error_px, expected', TABLE_2)
def test_paper_reward_is_table_2(action, error_px, expected):
    assert paper_reward(action, error_px, True) == expected


@pytest.mark.parametrize('action', PAPER_ACTIONS)
def test_lost_line_is_the_worst_case(action):
    for reward in (paper_reward, corrected_reward, precision_reward):
        assert reward(action, math.nan, False) == -2.0
        assert reward(action, 0.0, False) == -2.0
    assert episode_terminated(math.nan, False)
    assert episode_terminated(221.0, True)
    assert episode_terminated(-221.0, True)
    assert not episode_terminated(220.0, True)
    assert not episode_terminated(0.0, True)


# Positive error: the line is right of centre, so R0.5 (angular_z < 0) turns toward it.
CORRECTED = [
    (RIGHT, 100.0, 0.5), (LEFT, 100.0, -1.0), (LEFT, -100.0, 0.5), (RIGHT, -100.0, -1.0),
    (RIGHT, 200.0, 0.5), (LEFT, 200.0, -1.0), (LEFT, -130.0, 0.5), (RIGHT, -130.0, -1.0),
    # rows without a turn bonus stay as Table 2
    (FORWARD, 10.0, 1.0), (FORWARD, 100.0, 0.5), (FORWARD, -150.0, -1.0),
    (LEFT, 40.0, -0.5), (RIGHT, 40.0, -0.5), (FORWARD, 230.0, -2.0),
]


@pytest.mark.parametrize('action, error_px, expected', CORRECTED)
def test_corrected_rewards_turns_only_toward_the_line(action, error_px, expected):
    assert corrected_reward(action, error_px, True) == expected


PRECISION = [
    (FORWARD, 0.0, 1.0), (FORWARD, 20.0, 0.75), (FORWARD, -40.0, 0.5), (FORWARD, 80.0, 0.0),
    (FORWARD, 120.0, -0.5), (FORWARD, -200.0, -1.0), (RIGHT, 50.0, 0.0), (LEFT, -150.0, 0.0),
    (LEFT, 50.0, -1.0), (RIGHT, -5.0, -1.0), (RIGHT, 221.0, -2.0),
]


@pytest.mark.parametrize('action, error_px, expected', PRECISION)
def test_precision_reward_values(action, error_px, expected):
    assert precision_reward(action, error_px, True) == pytest.approx(expected)


def test_precision_reward_prefers_small_errors_and_never_pays_dithering():
    errors = [0.0, 10.0, 20.0, 40.0, 79.0]
    forward = [precision_reward(FORWARD, error, True) for error in errors]
    assert forward == sorted(forward, reverse=True)
    for error in errors:
        best_turn = max(precision_reward(turn, error, True) for turn in (LEFT, RIGHT))
        assert best_turn < precision_reward(FORWARD, error, True)


def test_wide_actions_blend_the_forward_and_turn_rows():
    half_turn_right = Action('F0.2R0.25', 0.2, -0.25)
    weight = turn_weight(half_turn_right)
    assert weight == pytest.approx(1.0 / 3.0)
    assert turn_weight(FORWARD) == 0.0
    assert turn_weight(LEFT) == 1.0
    assert paper_reward(half_turn_right, 10.0, True) == pytest.approx(
        (1 - weight) * 1.0 + weight * -0.5)
    assert paper_reward(half_turn_right, 100.0, True) == pytest.approx(0.5)
    assert corrected_reward(half_turn_right, 150.0, True) == pytest.approx(
        (1 - weight) * -1.0 + weight * 0.5)
    assert corrected_reward(half_turn_right, -150.0, True) == pytest.approx(
        (1 - weight) * -1.0 + weight * -1.0)
    with pytest.raises(ValueError, match='neither drives'):
        turn_weight(Action('stop', 0.0, 0.0))


def test_reward_fn_names():
    assert reward_fn('paper') is paper_reward
    assert reward_fn('corrected') is corrected_reward
    assert reward_fn('precision') is precision_reward
    with pytest.raises(ValueError, match='unknown reward'):
        reward_fn('nope')


def test_episode_rules_terminate_before_they_truncate():
    rules = EpisodeRules('paper', PAPER_ACTIONS, max_episode_steps=10)
    running = rules.judge(1, 10.0, True, episode_steps=9)
    assert (running.reward, running.terminated, running.truncated) == (1.0, False, False)
    capped = rules.judge(1, 10.0, True, episode_steps=10)
    assert (capped.terminated, capped.truncated) == (False, True)
    assert '10 steps' in capped.reason
    far = rules.judge(0, -250.0, True, episode_steps=10)
    assert (far.reward, far.terminated, far.truncated) == (-2.0, True, False)
    lost = rules.judge(2, math.nan, False, episode_steps=3)
    assert (lost.reward, lost.terminated, lost.reason) == (-2.0, True, 'line lost')
