"""
Marks drawn into the state image: what the robot just did, and where it last saw the line.

A single 84x84 frame does not tell the network which way it was turning, nor, once the line
is out of view (past an acute join), on which side the line left it. Both decide the right
action there. ``StateMarks`` (``DqnConfig.state_marks``) draws them as black ``MARK`` x
``MARK`` blocks:

* the previous action on the top rows, at a column given by its turn rate: left edge for a
  full left turn, centre for straight on, right edge for a full right turn (so the ``wide``
  set's forward-and-turn actions share the mark of their turn);
* while the line is out of view (lost, or the rectangle's error beyond 220 px), on the next
  rows, at the left or right edge: the side the rectangle last leaned to by more than 80 px.

Both are mirror-true: the mirror image of a marked state is the mirrored state marked with the
mirrored action and side, so mirror augmentation stays right. Black, because the floor of the
state is light grey (230-238): white marks, 20 grey levels above it, were not seen by the
network (Q moved by at most 0.02 with the side mark; docs/benchmarks.md, 2026-12-24).
"""

import math
from typing import Any, Sequence

from line_follow_contract.actions import Action, TURN_RATE
import numpy as np

from .reward import MAX_ERROR_PX

MARK = 6
MARK_SHADE = 0
# The rectangle's error (px) beyond which the line counts as leaning to one side.
SIDE_LEAN_PX = 80.0


class StateMarks:
    """The marks of one robot's episode: ``reset`` at every episode, ``mark`` every frame."""

    def __init__(self, actions: Sequence[Action], size: int) -> None:
        # An odd state has an odd centre column: an odd-wide mark keeps the centre mark
        # mirror-true there.
        self.width = MARK - size % 2
        free = size - self.width
        self._columns = [free // 2 - round(free // 2 * _turn_share(action)) for action in actions]
        self._right_edge = free
        self._side = 0

    def reset(self) -> None:
        """Forget the side of the previous episode."""
        self._side = 0

    def mark(self, state: np.ndarray, measurement: Any, previous_action: int | None) -> np.ndarray:
        """
        Return ``state`` with the marks of this frame (a copy when anything is drawn).

        ``measurement`` has ``seen`` and ``error_px`` (the rectangle's); ``previous_action``
        is the index of the action that led to this frame, None on an episode's first frame.
        """
        error = float(measurement.error_px)
        seen = bool(measurement.seen) and math.isfinite(error)
        if seen and abs(error) > SIDE_LEAN_PX:
            self._side = -1 if error < 0.0 else 1
        show_side = self._side != 0 and not (seen and abs(error) <= MAX_ERROR_PX)
        if previous_action is None and not show_side:
            return state
        marked = np.array(state, dtype=np.uint8, copy=True)
        if previous_action is not None:
            column = self._columns[previous_action]
            marked[..., :self.width, column:column + self.width] = MARK_SHADE
        if show_side:
            column = 0 if self._side < 0 else self._right_edge
            marked[..., self.width:2 * self.width, column:column + self.width] = MARK_SHADE
        return marked


def _turn_share(action: Action) -> float:
    """Return the action's turn rate as a share of a full turn, -1 (right) to 1 (left)."""
    return max(-1.0, min(1.0, action.angular_z / TURN_RATE))
