"""
The discrete actions the controllers choose from (body Twists, REP 103: +angular_z turns left).

``'paper'``: the paper's three actions, turn left in place 0.5 rad/s, forward 0.2 m/s, turn
right in place 0.5 rad/s, in that order (the DQN's output indices 0, 1, 2).

``'wide'``: the paper's three (same indices 0-2, so a policy's indices keep their meaning)
plus two forward-and-turn actions, 0.1 m/s with 0.5 rad/s left or right. Half the forward
speed while turning gives a turning radius of 0.2 m (v / w), tight enough for the built-in
tracks' curves while the robot keeps moving; the in-place turns remain for sharp corners and for
finding a lost line. At the full 0.2 m/s the radius would be 0.4 m, wider than those curves.
"""

from dataclasses import dataclass
import math
from typing import Dict, Sequence, Tuple

FORWARD_SPEED = 0.2
TURN_RATE = 0.5
TURNING_FORWARD_SPEED = 0.1


@dataclass(frozen=True)
class Action:
    """One discrete action: a name and the body Twist it commands (m/s, rad/s)."""

    name: str
    linear_x: float
    angular_z: float


PAPER_ACTIONS: Tuple[Action, ...] = (
    Action('L0.5', 0.0, TURN_RATE),
    Action('F0.2', FORWARD_SPEED, 0.0),
    Action('R0.5', 0.0, -TURN_RATE),
)

WIDE_ACTIONS: Tuple[Action, ...] = PAPER_ACTIONS + (
    Action('F0.1L0.5', TURNING_FORWARD_SPEED, TURN_RATE),
    Action('F0.1R0.5', TURNING_FORWARD_SPEED, -TURN_RATE),
)

ACTION_SETS: Dict[str, Tuple[Action, ...]] = {'paper': PAPER_ACTIONS, 'wide': WIDE_ACTIONS}


def action_set(name: str) -> Tuple[Action, ...]:
    """Return the action set called ``name``; ``ValueError`` lists the known ones otherwise."""
    try:
        return ACTION_SETS[name]
    except KeyError:
        raise ValueError(f'unknown action set {name!r}; known: {", ".join(ACTION_SETS)}'
                         ) from None


def mirror_action_index(actions: Sequence[Action], index: int) -> int:
    """
    Return the index of the left/right mirror image of ``actions[index]``.

    The mirror drives at the same forward speed and turns the other way (an action that does
    not turn is its own mirror). Used to augment training with mirrored frames.
    """
    action = actions[index]
    for candidate, other in enumerate(actions):
        if (math.isclose(other.linear_x, action.linear_x, abs_tol=1e-9)
                and math.isclose(other.angular_z, -action.angular_z, abs_tol=1e-9)):
            return candidate
    raise ValueError(f'action {action.name} has no mirror image in this action set')
