"""Every row of Table 2, the corrected, precision and progress variants, episode rules."""

import math

from dqn_agent.config import preset, saved_config
from dqn_agent.reward import (corrected_reward, episode_terminated, EpisodeRules,
                              FORWARD_STEP_M, IDLE_COST, JoinTerms, paper_reward,
                              precision_reward, progress_reward, reward_fn, turn_weight)
from line_follow_contract.actions import Action, PAPER_ACTIONS
import pytest

LEFT, FORWARD, RIGHT = PAPER_ACTIONS
LEFT_INDEX, RIGHT_INDEX = 0, 2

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
    for reward in (paper_reward, corrected_reward, precision_reward, progress_reward):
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
    assert reward_fn('progress') is progress_reward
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


STEP_M = FORWARD_STEP_M
STOP = Action('stop', 0.0, 0.0)
PROGRESS = [
    # (action, error px, ground-truth advance m, reward): driving on pays accuracy x progress
    (FORWARD, 0.0, STEP_M, 1.0), (FORWARD, 40.0, STEP_M, 0.5), (FORWARD, -80.0, STEP_M, 0.0),
    (FORWARD, 0.0, STEP_M / 2, 0.5 - IDLE_COST / 2), (FORWARD, 0.0, 3 * STEP_M, 1.0),
    (FORWARD, 160.0, STEP_M, -1.0),
    # standing still or turning in place costs IDLE_COST, a turn away costs 1 more
    (STOP, 10.0, 0.0, -IDLE_COST), (RIGHT, 50.0, 0.0, -IDLE_COST),
    (LEFT, 50.0, 0.0, -IDLE_COST - 1.0),
    # backwards along the track costs, however close to the line
    (FORWARD, 0.0, -STEP_M, -1.0 - IDLE_COST),
    # without ground truth the command stands in for the progress
    (FORWARD, 40.0, math.nan, 0.5), (RIGHT, 50.0, math.nan, -IDLE_COST),
    (FORWARD, 250.0, STEP_M, -2.0), (STOP, math.nan, 0.0, -2.0),
]


@pytest.mark.parametrize('action, error_px, advance_m, expected', PROGRESS)
def test_progress_reward_values(action, error_px, advance_m, expected):
    seen = math.isfinite(error_px)
    assert progress_reward(action, error_px, seen, advance_m) == pytest.approx(expected)


def test_under_the_progress_reward_parking_always_costs_and_driving_on_the_line_pays():
    for error in (0.0, 5.0, -30.0, 79.0, -150.0, 219.0):
        for action in (STOP, LEFT, RIGHT):
            assert progress_reward(action, error, True, 0.0) <= -IDLE_COST
        for turn in (LEFT, RIGHT):
            # a turn in place can never beat standing still, which never pays
            assert progress_reward(turn, error, True, 0.0) <= progress_reward(
                STOP, error, True, 0.0) < 0.0
    for error in (0.0, 20.0, -60.0, 79.0):
        assert progress_reward(FORWARD, error, True, STEP_M) > 0.0
    # the precision reward it replaces paid 0 for turning in place toward the line
    assert precision_reward(RIGHT, 50.0, True) == 0.0


def test_the_rules_measure_progress_within_an_episode():
    rules = EpisodeRules('progress', PAPER_ACTIONS, max_episode_steps=100)
    rules.start_episode(5.0)
    assert rules.judge(1, 0.0, True, 1, 5.0 + STEP_M).reward == pytest.approx(1.0)
    assert rules.judge(0, 30.0, True, 2, 5.0 + STEP_M).reward == pytest.approx(-IDLE_COST - 1)
    # a step without ground truth falls back on the command, and so does the one after it
    assert rules.judge(1, 40.0, True, 3, None).reward == pytest.approx(0.5)
    assert rules.judge(2, 40.0, True, 4, 9.0).reward == pytest.approx(-IDLE_COST)
    rules.start_episode(0.0)
    assert rules.judge(1, 0.0, True, 1, -STEP_M).reward == pytest.approx(-1 - IDLE_COST)


def test_off_the_line_each_frame_costs_and_the_episode_ends_after_the_patience():
    rules = EpisodeRules('progress', PAPER_ACTIONS, max_episode_steps=100,
                         lost_line_patience=3)
    rules.start_episode(0.0)
    searching = [rules.judge(0, math.nan, False, step, 0.0) for step in (1, 2, 3)]
    assert [(outcome.reward, outcome.terminated, outcome.truncated)
            for outcome in searching] == [(-2.0, False, False)] * 3
    # finding the line again starts the count afresh
    assert not rules.judge(0, 100.0, True, 4, 0.0).terminated
    for step in (5, 6, 7):
        assert not rules.judge(0, -230.0, True, step, 0.0).terminated
    ended = rules.judge(0, math.nan, False, 8, 0.0)
    assert (ended.reward, ended.terminated, ended.truncated) == (-2.0, True, False)
    assert ended.reason == 'line lost for 4 steps'
    # the step cap truncates an episode still searching within its patience
    rules.start_episode(0.0)
    capped = rules.judge(0, math.nan, False, 100, 0.0)
    assert (capped.terminated, capped.truncated) == (False, True)
    # and a new episode forgets the frames off the line of the last one
    rules.start_episode(0.0)
    rules.judge(0, math.nan, False, 1, 0.0)
    rules.start_episode(0.0)
    assert not any(rules.judge(0, math.nan, False, step, 0.0).terminated for step in (1, 2, 3))


def test_the_paper_preset_keeps_the_paper_rules_and_a_patience_is_resumed_as_saved():
    paper = preset('paper')
    assert (paper.reward, paper.lost_line_patience) == ('paper', 0)
    rules = EpisodeRules(paper.reward, PAPER_ACTIONS, paper.max_episode_steps,
                         paper.lost_line_patience)
    lost = rules.judge(1, math.nan, False, 1)
    assert (lost.reward, lost.terminated, lost.reason) == (-2.0, True, 'line lost')
    searching = preset('default', reward='progress', lost_line_patience=30)
    assert saved_config(searching.values()).lost_line_patience == 30
    # a run saved before the patience existed resumes with the rule it was trained with
    saved = {name: value for name, value in searching.values().items()
             if name != 'lost_line_patience'}
    assert saved_config(saved).lost_line_patience == 0


def test_falling_back_the_wrong_way_distance_from_the_best_progress_terminates():
    rules = EpisodeRules('progress', PAPER_ACTIONS, max_episode_steps=100,
                         wrong_way_distance=0.2)
    rules.start_episode(4.0)
    for step, progress_m in enumerate((4.5, 5.0, 4.9, 4.81), 1):
        assert not rules.judge(1, 0.0, True, step, progress_m).terminated
    ended = rules.judge(1, 0.0, True, 5, 4.79)
    assert (ended.reward, ended.terminated, ended.truncated) == (-2.0, True, False)
    assert ended.reason == 'wrong way: 0.21 m back from the best progress'
    # a new episode measures from its own start, also one that begins behind the last best
    rules.start_episode(1.0)
    assert not rules.judge(1, 0.0, True, 1, 0.85).terminated
    assert rules.judge(1, 0.0, True, 2, 0.79).terminated
    # unknown ground truth neither ends an episode nor moves its best
    rules.start_episode(None)
    assert not any(rules.judge(1, 0.0, True, step, None).terminated for step in (1, 2))
    assert not rules.judge(1, 0.0, True, 3, 3.0).terminated
    assert rules.judge(1, 0.0, True, 4, 2.75).terminated


def test_without_a_wrong_way_distance_driving_backwards_only_costs():
    rules = EpisodeRules.from_config(preset('default'), PAPER_ACTIONS)
    assert rules.wrong_way_distance == 0.0
    rules.start_episode(10.0)
    backwards = [rules.judge(1, 0.0, True, step, 10.0 - step * STEP_M) for step in (1, 50, 99)]
    assert [(outcome.terminated, outcome.truncated) for outcome in backwards] == [
        (False, False), (False, False), (False, False)]
    assert all(outcome.reward < 0 for outcome in backwards)


def joins_rules(**overrides) -> EpisodeRules:
    """Return the rules of the ``joins`` preset, with ``overrides``."""
    return EpisodeRules.from_config(preset('joins', **overrides), PAPER_ACTIONS)


def test_off_line_frames_cost_the_off_line_reward_and_the_ending_frame_the_terminal_one():
    rules = joins_rules(lost_line_patience=2, turn_reversal_cost=0.0, off_line_shaping=0.0)
    rules.start_episode(0.0)
    searching = [rules.judge(0, math.nan, False, step, 0.0) for step in (1, 2)]
    assert [(outcome.reward, outcome.terminated) for outcome in searching] == [(-0.25, False)] * 2
    ended = rules.judge(0, math.nan, False, 3, 0.0)
    assert (ended.reward, ended.terminated) == (-2.0, True)


def test_the_moment_error_is_scored_while_the_line_is_in_view_and_the_rectangle_decides_off():
    rectangle = joins_rules(reward_error='rectangle', turn_reversal_cost=0.0)
    moment = joins_rules(turn_reversal_cost=0.0)
    for rules in (rectangle, moment):
        rules.start_episode(0.0)
    # the rectangle jumped to 108 px (a second leg in view); the moment says 10 px
    assert rectangle.judge(1, 108.0, True, 1, STEP_M, 10.0).reward == pytest.approx(
        1.0 * (1 - 108 / 80))
    assert moment.judge(1, 108.0, True, 1, STEP_M, 10.0).reward == pytest.approx(1 - 10 / 80)
    # beyond 220 px the robot is off the line whatever the moment says
    off = moment.judge(1, 230.0, True, 2, 2 * STEP_M, 5.0)
    assert off.reward == -0.25
    # an unknown moment (NaN: not received) falls back on the rectangle
    assert moment.judge(1, 40.0, True, 3, 3 * STEP_M).reward == pytest.approx(0.5)


def test_a_turn_that_reverses_the_last_one_costs_and_an_episode_starts_without_one():
    rules = joins_rules(off_line_shaping=0.0)
    rules.start_episode(0.0)
    toward_left = rules.judge(LEFT_INDEX, -50.0, True, 1, 0.0, -50.0).reward
    rules.start_episode(0.0)
    rules.judge(RIGHT_INDEX, 50.0, True, 1, 0.0, 50.0)
    reversed_turn = rules.judge(LEFT_INDEX, -50.0, True, 2, 0.0, -50.0).reward
    assert reversed_turn == pytest.approx(toward_left - 1.0)
    # forward between two turns is no reversal, nor is the same turn again
    rules.judge(1, -50.0, True, 3, 0.0, -50.0)
    assert rules.judge(RIGHT_INDEX, 50.0, True, 4, 0.0, 50.0).reward == pytest.approx(
        toward_left)
    assert rules.judge(RIGHT_INDEX, 50.0, True, 5, 0.0, 50.0).reward == pytest.approx(
        toward_left)


def test_off_line_shaping_pays_for_coming_back_toward_the_line_only_off_the_line():
    rules = joins_rules(turn_reversal_cost=0.0)
    plain = joins_rules(turn_reversal_cost=0.0, off_line_shaping=0.0)
    for each in (rules, plain):
        each.start_episode(0.0, 0.01)
    on_line = [each.judge(1, 10.0, True, 1, STEP_M, 10.0, 0.02).reward for each in (rules, plain)]
    assert on_line[0] == on_line[1]
    # the line is lost: the cross-track distance grows, then shrinks
    away = [each.judge(0, math.nan, False, 2, STEP_M, math.nan, 0.05).reward
            for each in (rules, plain)]
    assert away[0] == pytest.approx(away[1] + 50.0 * (0.02 - 0.99 * 0.05))
    back = [each.judge(0, math.nan, False, 3, STEP_M, math.nan, 0.03).reward
            for each in (rules, plain)]
    assert back[0] == pytest.approx(back[1] + 50.0 * (0.05 - 0.99 * 0.03)) and back[0] > back[1]
    # the step that finds the line again still pays; unknown ground truth pays nothing
    found = [each.judge(1, 20.0, True, 4, STEP_M, 20.0, 0.01).reward for each in (rules, plain)]
    assert found[0] == pytest.approx(found[1] + 50.0 * (0.03 - 0.99 * 0.01))
    lost = [each.judge(0, math.nan, False, 5, STEP_M, math.nan, None).reward
            for each in (rules, plain)]
    assert lost[0] == lost[1]


def test_the_join_terms_refuse_an_unknown_reward_error_and_take_the_configs_values():
    assert JoinTerms.from_config(preset('joins')) == JoinTerms(-0.25, 'moment', 1.0, 50.0, 0.99)
    assert JoinTerms.from_config(preset('default')) == JoinTerms()
    with pytest.raises(ValueError, match='reward_error'):
        JoinTerms(reward_error='centroid')
