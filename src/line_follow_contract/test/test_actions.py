"""The action sets, their REP 103 signs and their mirror images."""

from line_follow_contract.actions import (Action, action_set, ACTION_SETS,
                                          mirror_action_index, PAPER_ACTIONS)
import pytest


def test_paper_actions_are_left_forward_right_with_rep103_signs():
    assert PAPER_ACTIONS == (Action('L0.5', 0.0, 0.5), Action('F0.2', 0.2, 0.0),
                             Action('R0.5', 0.0, -0.5))


def test_wide_set_keeps_the_paper_indices_and_adds_forward_turns():
    wide = action_set('wide')
    assert wide[:3] == PAPER_ACTIONS
    extra = wide[3:]
    assert extra and all(a.linear_x > 0.0 and a.angular_z != 0.0 for a in extra)
    assert sorted(a.angular_z for a in extra) == [-0.5, 0.5]
    assert len({a.name for a in wide}) == len(wide)


def test_action_set_by_name_and_unknown_names():
    assert action_set('paper') is ACTION_SETS['paper']
    with pytest.raises(ValueError, match="unknown action set 'fast'.*paper, wide"):
        action_set('fast')


@pytest.mark.parametrize('name', sorted(ACTION_SETS))
def test_mirror_turns_the_other_way_at_the_same_speed(name):
    actions = action_set(name)
    for index, action in enumerate(actions):
        mirror = actions[mirror_action_index(actions, index)]
        assert mirror.linear_x == action.linear_x
        assert mirror.angular_z == -action.angular_z
        assert mirror_action_index(actions, mirror_action_index(actions, index)) == index


def test_paper_mirror_swaps_left_and_right():
    assert [mirror_action_index(PAPER_ACTIONS, i) for i in range(3)] == [2, 1, 0]


def test_an_action_without_mirror_is_an_error():
    lopsided = (Action('L', 0.0, 0.5), Action('F', 0.2, 0.0))
    with pytest.raises(ValueError, match='L has no mirror'):
        mirror_action_index(lopsided, 0)
