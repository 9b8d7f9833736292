"""
The paper's Table 2 reward, its corrected, precision and progress variants, the episode rules.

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
  But a turn toward the line pays 0 however long it lasts: turning in place forever costs
  nothing, and a policy that parks where driving on looks risky loses nothing by it.
* ``progress`` (the default): pays for what the robot achieves, measured in the simulator.
  A step earns ``a * (1 - |e| / 80)`` (the accuracy term floored at -1), where ``a`` is the
  progress along the track's centreline in that step in units of one F0.2 step (2 cm), clipped
  to [-1, 1]; a step backwards along the track costs ``|a|`` whatever the error. Every step
  also costs ``IDLE_COST * (1 - max(a, 0))``, the share of it not spent driving on, and a
  turn away from the line costs up to -1 more (its turn share), as in ``precision``. So
  standing still or turning in place costs ``IDLE_COST`` per step, never 0, and following the
  line the wrong way (after a U-turn, or onto a neighbouring line) costs instead of paying.
  Progress is training-time ground truth only (``/ground_truth/track_error`` in the graph,
  ``GroundTruth`` in process); a policy never sees it. Without it for a step (a ground-truth
  message that did not arrive) ``a`` is the commanded forward share of the action.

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
# The progress of one F0.2 step at the simulator's default control period of 0.1 s.
FORWARD_STEP_M = FORWARD_SPEED * 0.1
# What a step not spent driving on costs under ``progress``. The reward-alignment benchmark
# needs more than 0.11 for standing still to score below even a 120 px dead band (which drives
# 82% of its steps, badly); a 90-degree turn in place (31 steps) then costs about 8, as much as
# four frames off the line.
IDLE_COST = 0.25
# Which error the reward scores while the line is in view (EpisodeRules' reward_error).
REWARD_ERRORS = ('rectangle', 'moment')

# (previous action, signed error px, line seen, ground-truth progress of the step in m or NaN)
RewardFunction = Callable[[Action, float, bool, float], float]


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


def _table2_reward(prev_action: Action, error_px: float, seen: bool, corrected: bool) -> float:
    """Table 2, as written or ``corrected`` (turns pay in the 80-220 px bands only toward)."""
    if episode_terminated(error_px, seen):
        return TERMINAL_REWARD
    error = abs(error_px)
    if error <= 80.0:
        return _blend(prev_action, 1.0, -0.5)
    if not corrected:
        return 0.5 if error <= 120.0 else _blend(prev_action, -1.0, 0.5)
    turn_reward = 0.5 if turns_toward_line(prev_action, error_px) else -1.0
    forward_reward = 0.5 if error <= 120.0 else -1.0
    return _blend(prev_action, forward_reward, turn_reward)


def paper_reward(prev_action: Action, error_px: float, seen: bool,
                 advance_m: float = math.nan) -> float:
    """Table 2 of the paper as written (it reads the image only: ``advance_m`` is unused)."""
    return _table2_reward(prev_action, error_px, seen, corrected=False)


def corrected_reward(prev_action: Action, error_px: float, seen: bool,
                     advance_m: float = math.nan) -> float:
    """Table 2 with turns rewarded (+0.5) only toward the line; a turn away costs -1."""
    return _table2_reward(prev_action, error_px, seen, corrected=True)


def _accuracy(error_px: float) -> float:
    """Return ``1 - |e| / 80``, floored at -1: 1 on the line, 0 at 80 px."""
    return max(1.0 - abs(error_px) / 80.0, -1.0)


def precision_reward(prev_action: Action, error_px: float, seen: bool,
                     advance_m: float = math.nan) -> float:
    """Forward earns ``1 - |e|/80`` (>= -1); a turn toward the line 0, away -1."""
    if episode_terminated(error_px, seen):
        return TERMINAL_REWARD
    turn_reward = 0.0 if turns_toward_line(prev_action, error_px) else -1.0
    return _blend(prev_action, _accuracy(error_px), turn_reward)


def progress_reward(prev_action: Action, error_px: float, seen: bool,
                    advance_m: float = math.nan) -> float:
    """Progress along the track times accuracy; standing or turning in place costs IDLE_COST."""
    if episode_terminated(error_px, seen):
        return TERMINAL_REWARD
    forward = max(prev_action.linear_x, 0.0) / FORWARD_SPEED
    turn = abs(prev_action.angular_z) / TURN_RATE
    if math.isfinite(advance_m):
        advance = min(max(advance_m / FORWARD_STEP_M, -1.0), 1.0)
    else:
        advance = min(forward, 1.0)
    driving = advance * _accuracy(error_px) if advance > 0.0 else advance
    idle = IDLE_COST * (1.0 - max(advance, 0.0))
    away = 0.0
    if turn > 0.0 and not turns_toward_line(prev_action, error_px):
        away = turn / (forward + turn)
    return driving - idle - away


REWARDS: dict[str, RewardFunction] = {
    'paper': paper_reward,
    'corrected': corrected_reward,
    'precision': precision_reward,
    'progress': progress_reward,
}


def reward_fn(name: str) -> RewardFunction:
    """Return the reward function called ``name`` (one of REWARDS)."""
    try:
        return REWARDS[name]
    except KeyError:
        raise ValueError(f'unknown reward {name!r}; choose one of {", ".join(REWARDS)}') from None


@dataclass(frozen=True)
class JoinTerms:
    """
    The reward terms for acute joins (``EpisodeRules``), each at its neutral value by default.

    The field names are ``DqnConfig``'s: ``JoinTerms.from_config(config)`` takes them over.
    """

    off_line_reward: float = TERMINAL_REWARD
    reward_error: str = 'rectangle'
    turn_reversal_cost: float = 0.0
    off_line_shaping: float = 0.0
    gamma: float = 0.99

    def __post_init__(self) -> None:
        if self.reward_error not in REWARD_ERRORS:
            raise ValueError(f'unknown reward_error {self.reward_error!r}; choose one of '
                             f'{", ".join(REWARD_ERRORS)}')

    @classmethod
    def from_config(cls, config) -> 'JoinTerms':
        """Return the terms of a ``DqnConfig`` (or anything with its field names)."""
        return cls(**{name: getattr(config, name) for name in cls.__dataclass_fields__})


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

    ``judge`` scores the previous action on the current error and the step's ground-truth
    progress. Off the line (lost, or |error| > 220 px) every frame costs ``off_line_reward``
    (the reward's -2 by default); the episode terminates once the robot has been off the line
    for more than ``lost_line_patience`` frames in a row (0: at the first such frame, the
    paper's rule), so a policy can learn to find the line again. It also terminates once the
    ground-truth progress has fallen ``wrong_way_distance`` metres below the episode's best
    (0: never): the robot turned round, at a join or onto a neighbouring line. A frame of a
    line followed backwards looks like one followed forwards, so every backward step kept in
    the replay memory teaches that ordinary frames cost; ending the episode there keeps them
    out and charges the turn round itself. The frame that ends the episode always costs -2.
    Termination takes precedence over truncation (``max_episode_steps`` reached). Call
    ``start_episode`` at every reset.

    Three terms (``JoinTerms``) help a policy through acute joins, where the line leaves the
    view (each off at its default):

    * ``reward_error='moment'``: the reward scores the image moment's error instead of the
      rectangle's while the line is in view (whether the robot is off the line is still the
      rectangle's call). The rectangle's error jumps by 100 px when a second leg enters the
      view; the moment moves smoothly, so driving into the join stops looking like a mistake.
    * ``turn_reversal_cost``: subtracted from a turn that reverses the turn before it, so
      dithering left-right in front of a join costs.
    * ``off_line_shaping``: potential-based shaping on the training-time ground truth,
      ``k * (|x_prev| - gamma * |x|)`` with ``x`` the cross-track distance in m, paid on the
      steps that start or end off the line only. Potential-based, it leaves the optimal
      policy unchanged (Ng et al., 1999) while telling a search which way the line is.
    """

    def __init__(self, reward: str, actions: Sequence[Action], max_episode_steps: int,
                 lost_line_patience: int = 0, terms: JoinTerms = JoinTerms(),
                 wrong_way_distance: float = 0.0) -> None:
        self.reward = reward_fn(reward)
        self.actions = tuple(actions)
        self.max_episode_steps = max_episode_steps
        self.lost_line_patience = lost_line_patience
        self.terms = terms
        self.wrong_way_distance = wrong_way_distance
        self._off_line = 0
        self._progress_m = math.nan
        self._best_progress_m = math.nan
        self._cross_track_m = math.nan
        self._previous_action: int | None = None

    @classmethod
    def from_config(cls, config, actions: Sequence[Action]) -> 'EpisodeRules':
        """Return the rules a ``DqnConfig`` (or anything with its field names) asks for."""
        return cls(config.reward, actions, config.max_episode_steps, config.lost_line_patience,
                   JoinTerms.from_config(config), config.wrong_way_distance)

    def start_episode(self, progress_m: float | None = None,
                      cross_track_m: float | None = None) -> None:
        """Begin an episode at ground-truth progress and cross-track distance (None: unknown)."""
        self._off_line = 0
        self._progress_m = self._best_progress_m = _known(progress_m)
        self._cross_track_m = _known(cross_track_m)
        self._previous_action = None

    def judge(self, action_index: int, error_px: float, seen: bool, episode_steps: int,
              progress_m: float | None = None, moment_error_px: float = math.nan,
              cross_track_m: float | None = None) -> StepOutcome:
        """Score ``actions[action_index]`` given the error it led to, at step ``episode_steps``."""
        progress = _known(progress_m)
        # NaN when either end is unknown: the reward then falls back on the command.
        advance_m, self._progress_m = progress - self._progress_m, progress
        action, terms = self.actions[action_index], self.terms
        off_line = episode_terminated(error_px, seen)
        scored_error = error_px
        if terms.reward_error == 'moment' and not off_line and math.isfinite(moment_error_px):
            scored_error = moment_error_px
        reward = self.reward(action, scored_error, seen, advance_m)
        was_off_line = self._off_line > 0
        self._off_line = self._off_line + 1 if off_line else 0
        ends = self._off_line > self.lost_line_patience
        if off_line and not ends:
            reward = terms.off_line_reward
        previous = self._previous_action
        self._previous_action = action_index
        if previous is not None and action.angular_z * self.actions[previous].angular_z < 0.0:
            reward -= terms.turn_reversal_cost
        previous_cross_track, self._cross_track_m = self._cross_track_m, _known(cross_track_m)
        if terms.off_line_shaping and (off_line or was_off_line):
            # Unknown ground truth at either end (NaN) pays nothing.
            shaping = abs(previous_cross_track) - terms.gamma * abs(self._cross_track_m)
            if math.isfinite(shaping):
                reward += terms.off_line_shaping * shaping
        if ends:
            return StepOutcome(reward, True, False, self._off_line_reason(error_px, seen))
        backwards_m = self._backwards_m(progress)
        if self.wrong_way_distance and backwards_m >= self.wrong_way_distance:
            return StepOutcome(TERMINAL_REWARD, True, False,
                               f'wrong way: {backwards_m:.2f} m back from the best progress')
        if episode_steps >= self.max_episode_steps:
            return StepOutcome(reward, False, True, f'{self.max_episode_steps} steps reached')
        return StepOutcome(reward, False, False, '')

    def _backwards_m(self, progress_m: float) -> float:
        """Return how far ``progress_m`` lies below the episode's best (NaN while unknown)."""
        if math.isfinite(progress_m) and not progress_m <= self._best_progress_m:
            self._best_progress_m = progress_m
        return self._best_progress_m - progress_m

    def _off_line_reason(self, error_px: float, seen: bool) -> str:
        lost = not seen or not math.isfinite(error_px)
        reason = 'line lost' if lost else f'|error| {abs(error_px):.0f} px > 220 px'
        return reason + (f' for {self._off_line} steps' if self.lost_line_patience else '')


def _known(value: float | None) -> float:
    """Return ``value`` as a float, NaN for None (a ground-truth value that did not arrive)."""
    return math.nan if value is None else float(value)
