"""The state marks: where they go, when the side shows, and that they are mirror-true."""

import math
from types import SimpleNamespace

from dqn_agent.state_marks import MARK, MARK_SHADE, StateMarks
from line_follow_contract.actions import action_set, mirror_action_index, PAPER_ACTIONS
import numpy as np
import pytest

LEFT, FORWARD, RIGHT = 0, 1, 2
FLOOR = 233


def seen(error_px: float) -> SimpleNamespace:
    """Return a measurement of a line seen at ``error_px``."""
    return SimpleNamespace(seen=True, error_px=error_px)


LOST = SimpleNamespace(seen=False, error_px=math.nan)


def floor(size: int = 84) -> np.ndarray:
    """Return a state of bare floor."""
    return np.full((size, size), FLOOR, dtype=np.uint8)


def marked_blocks(state: np.ndarray) -> list[tuple[int, int]]:
    """Return the (row, column) of the top-left corner of every block of marks."""
    rows, columns = np.nonzero(state == MARK_SHADE)
    corners = {(row, column) for row, column in zip(rows, columns)
               if (row - 1, column) not in zip(rows, columns)}
    return sorted((row, column) for row, column in corners
                  if column == 0 or state[row, column - 1] != MARK_SHADE)


def test_the_previous_action_is_marked_left_centre_or_right_on_the_top_rows():
    marks = StateMarks(PAPER_ACTIONS, 84)
    state = floor()
    assert marks.mark(state, seen(0.0), None) is state
    for action, column in ((LEFT, 0), (FORWARD, 39), (RIGHT, 84 - MARK)):
        marked = marks.mark(state, seen(0.0), action)
        assert marked_blocks(marked) == [(0, column)]
        block = marked[:MARK, column:column + MARK]
        assert (block == MARK_SHADE).all() and block.size == MARK * MARK
        # only the block changed, on a copy
        assert (marked != state).sum() == MARK * MARK and (state == FLOOR).all()


def test_the_side_shows_while_the_line_is_out_of_view_and_an_episode_forgets_it():
    marks = StateMarks(PAPER_ACTIONS, 84)
    # lost before the line ever leaned: no side to show
    assert marked_blocks(marks.mark(floor(), LOST, None)) == []
    # a lean of 80 px or less is no side; more than 80 px is
    marks.mark(floor(), seen(-80.0), FORWARD)
    assert marked_blocks(marks.mark(floor(), LOST, None)) == []
    marks.mark(floor(), seen(-150.0), FORWARD)
    assert marked_blocks(marks.mark(floor(), LOST, None)) == [(MARK, 0)]
    # beyond 220 px the line counts as out of view; within it the side is not drawn
    assert marked_blocks(marks.mark(floor(), seen(230.0), None)) == [(MARK, 84 - MARK)]
    assert marked_blocks(marks.mark(floor(), seen(200.0), None)) == []
    assert marked_blocks(marks.mark(floor(), LOST, LEFT)) == [(0, 0), (MARK, 84 - MARK)]
    marks.reset()
    assert marked_blocks(marks.mark(floor(), LOST, None)) == []


@pytest.mark.parametrize('size', [84, 85, 20])
@pytest.mark.parametrize('set_name', ['paper', 'wide'])
def test_the_marks_are_mirror_true(size, set_name):
    actions = action_set(set_name)
    rng = np.random.default_rng(size)
    for action in range(len(actions)):
        for error in (-150.0, 30.0, 140.0):
            direct, mirrored = StateMarks(actions, size), StateMarks(actions, size)
            state = rng.integers(100, 255, (size, size), dtype=np.uint8)
            direct.mark(state, seen(error), None)
            mirrored.mark(state[:, ::-1], seen(-error), None)
            marked = direct.mark(state, LOST, action)
            flipped = mirrored.mark(state[:, ::-1], LOST,
                                    mirror_action_index(actions, action))
            np.testing.assert_array_equal(marked[:, ::-1], flipped)


def test_turns_of_the_wide_set_are_marked_between_the_centre_and_the_edges():
    actions = action_set('wide')
    marks = StateMarks(actions, 84)
    columns = {action.name: marked_blocks(marks.mark(floor(), seen(0.0), index))[0][1]
               for index, action in enumerate(actions)}
    by_turn = sorted(actions, key=lambda action: -action.angular_z)
    assert [columns[action.name] for action in by_turn] == sorted(columns.values())
    assert min(columns.values()) == 0 and max(columns.values()) == 84 - MARK
