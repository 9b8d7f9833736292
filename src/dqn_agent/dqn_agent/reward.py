"""
The paper's Table 2 reward, its corrected and precision variants, and the episode rules.

Every reward is keyed on the PREVIOUS action (the one whose outcome is being judged) and the
current signed error ``error_px = X_setpoint - X_feedback`` of a 480-px-wide frame (positive:
the line is right of the image centre, so turning right, ``angular_z < 0``, turns toward it).

Table 2 (|error| in px):

===========  ==================  ======
action       |error|             reward
===========  ==================  ======
F0.2         <= 80               +1
L0.5, R0.5   <= 80               -0.5
any          80 < e <= 120       +0.5
F0.2         120 < e <= 220      -1
L0.5, R0.5   120 < e <= 220      +0.5
any          > 220 or line lost  -2, and the episode terminates
===========  ==================  ======

* ``corrected``: in the rows where a turn earns +0.5 (80-220 px), it does so only when it
  turns toward the line; a turn away costs -1. Otherwise as Table 2. (With Table 2 as written
  an agent learns to dither in place: any turn in those bands pays.)
* ``precision``: rewards accuracy below 80 px, which Table 2 does not see. Going forward earns
  ``1 - |e| / 80`` (1 on the line, 0 at 80 px, floored at -1), a turn toward the line earns 0
  (it costs a step of progress but sets up better forward rewards) and a turn away -1. Because
  a turn never pays more than going forward near the line, dithering in place is never worth
  it, while every pixel of error costs reward on every forward step, so correcting early pays.

Actions that both drive and turn (the ``wide`` set) are scored as a blend of the forward row
and the turn row, weighted by how much of the action is turning:
``w = t / (f + t)`` with ``f = linear_x / 0.2 m/s`` and ``t = |angular_z| / 0.5 rad/s`` (the
paper's F and turn magnitudes); ``w = 0`` is the F0.2 row, ``w = 1`` the L0.5/R0.5 row.
"""

from dataclasses import dataclass
import math
from typing import Callable, Sequence

from line_follow_contract.actions import Action, FORWARD_SPEED, TURN_RATE

MAX_ERROR_PX = 220.0
TERMINAL_REWARD = -2.0

RewardFunction = Callable[[Action, float, bool], float]


def episode_terminated(error_px: float, seen: bool) -> bool:
    """Return True when the line is lost or |error| > 220 px (the -2 row: reset the robot)."""
    return not seen or not math.isfinite(error_px) or abs(error_px) > MAX_ERROR_PX


def turn_weight(action: Action) -> float:
    """Return the share of ``action`` that is turning: 0 = the F0.2 row, 1 = the turn row."""
    forward = max(action.linear_x, 0.0) / FORWARD_SPEED
    turn = abs(action.angular_z) / TURN_RATE
    if forward + turn == 0.0:
        raise ValueError(f'action {action.name} neither drives forward nor turns: no row of '
                         'Table 2 scores it')
    return turn / (forward + turn)


def turns_toward_line(action: Action, error_px: float) -> bool:
    """Return True when ``action`` turns toward the line (line right of centre: turn right)."""
    return action.angular_z * error_px < 0.0


def _blend(action: Action, forward_reward: float, turn_reward: float) -> float:
    weight = turn_weight(action)
    return (1.0 - weight) * forward_reward + weight * turn_reward


def paper_reward(prev_action: Action, error_px: float, seen: bool) -> float:
    """Table 2 of the paper as written."""
    if episode_terminated(error_px, seen):
        return TERMINAL_REWARD
    error = abs(error_px)
    if error <= 80.0:
        return _blend(prev_action, 1.0, -0.5)
    if error <= 120.0:
        return 0.5
    return _blend(prev_action, -1.0, 0.5)


def corrected_reward(prev_action: Action, error_px: float, seen: bool) -> float:
    """Table 2 with turns rewarded (+0.5) only toward the line; a turn away costs -1."""
    if episode_terminated(error_px, seen):
        return TERMINAL_REWARD
    error = abs(error_px)
    if error <= 80.0:
        return _blend(prev_action, 1.0, -0.5)
    turn_reward = 0.5 if turns_toward_line(prev_action, error_px) else -1.0
    forward_reward = 0.5 if error <= 120.0 else -1.0
    return _blend(prev_action, forward_reward, turn_reward)


def precision_reward(prev_action: Action, error_px: float, seen: bool) -> float:
    """Forward earns ``1 - |e|/80`` (>= -1); a turn toward the line 0, away -1."""
    if episode_terminated(error_px, seen):
        return TERMINAL_REWARD
    forward_reward = max(1.0 - abs(error_px) / 80.0, -1.0)
    turn_reward = 0.0 if turns_toward_line(prev_action, error_px) else -1.0
    return _blend(prev_action, forward_reward, turn_reward)


REWARDS: dict[str, RewardFunction] = {
    'paper': paper_reward,
    'corrected': corrected_reward,
    'precision': precision_reward,
}


def reward_fn(name: str) -> RewardFunction:
    """Return the reward function called ``name`` ('paper', 'corrected', 'precision')."""
    try:
        return REWARDS[name]
    except KeyError:
        raise ValueError(f'unknown reward {name!r}; choose one of {", ".join(REWARDS)}') from None


@dataclass(frozen=True)
class StepOutcome:
    """The judgement of one step: its reward and whether (and why) the episode ended."""

    reward: float
    terminated: bool
    truncated: bool
    reason: str


class EpisodeRules:
    """
    Reward and episode end of the line-following task, shared by every trainer.

    ``judge`` scores the previous action on the current error: termination (lost line or
    |error| > 220 px) takes precedence over truncation (``max_episode_steps`` reached).
    """

    def __init__(self, reward: str, actions: Sequence[Action], max_episode_steps: int) -> None:
        self.reward = reward_fn(reward)
        self.actions = tuple(actions)
        self.max_episode_steps = max_episode_steps

    def judge(self, action_index: int, error_px: float, seen: bool,
              episode_steps: int) -> StepOutcome:
        """Score ``actions[action_index]`` given the error it led to, at step ``episode_steps``."""
        reward = self.reward(self.actions[action_index], error_px, seen)
        if not seen or not math.isfinite(error_px):
            return StepOutcome(reward, True, False, 'line lost')
        if abs(error_px) > MAX_ERROR_PX:
            return StepOutcome(reward, True, False, f'|error| {abs(error_px):.0f} px > 220 px')
        if episode_steps >= self.max_episode_steps:
            return StepOutcome(reward, False, True, f'{self.max_episode_steps} steps reached')
        return StepOutcome(reward, False, False, '')
