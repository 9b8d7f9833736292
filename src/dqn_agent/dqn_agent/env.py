"""
A Gymnasium environment of the line-following task, built from the same cores as training.

``LineFollowingEnv`` wraps ``line_error_monitor.task.LineFollowingTask`` (simulator +
perception), the action set and ``EpisodeRules`` (reward, termination, truncation), so a policy
trained here by any library sees exactly what the ``train`` node's agent sees.
"""

from typing import Any

from fwmr_sim.track_specs import resolve_track
import gymnasium
from gymnasium import spaces
from line_error_monitor.task import LineFollowingTask
from line_follow_contract.actions import action_set
import numpy as np

from .config import DqnConfig
from .replay import FrameStack
from .reward import EpisodeRules
from .state_marks import StateMarks


class LineFollowingEnv(gymnasium.Env):
    """
    Follow a black line with the camera: observations are stacked square uint8 frames.

    Observation ``Box(0, 255, (frame_stack, state_size, state_size), uint8)``, action
    ``Discrete(n)`` over the config's action set. ``terminated``: the line is lost or |error|
    > 220 px for more than ``lost_line_patience`` frames in a row (``EpisodeRules``);
    ``truncated``:
    ``max_episode_steps`` reached. ``info`` holds ``seen``, ``error_px`` (only while the line
    is seen: no NaN, so infos compare equal), ``progress_m``, ``laps``, ``cross_track_m`` and,
    at an episode's end, ``reason``. ``reset(seed=...)``
    follows the Gymnasium contract (same seed, same start pose); starts are random along the
    track when ``config.random_start``. With ``config.state_marks`` the frames carry the
    marks of ``dqn_agent.state_marks``, as in training.
    """

    metadata = {'render_modes': ['rgb_array'], 'render_fps': 10}

    def __init__(self, track: Any = 'default', config: DqnConfig | None = None,
                 sim_config: Any | None = None, perception_config: Any | None = None,
                 render_mode: str | None = None) -> None:
        self.config = config or DqnConfig()
        if render_mode is not None and render_mode not in self.metadata['render_modes']:
            raise ValueError(f'render_mode {render_mode!r} is not one of '
                             f'{self.metadata["render_modes"]}')
        self.render_mode = render_mode
        self.actions = tuple(action_set(self.config.action_set))
        self.rules = EpisodeRules.from_config(self.config, self.actions)
        self.marks = (StateMarks(self.actions, self.config.state_size)
                      if self.config.state_marks else None)
        self.task = LineFollowingTask(resolve_track(track) if isinstance(track, str) else track,
                                      sim_config, self.config.perception(perception_config))
        self.observation_space = spaces.Box(
            0, 255, (self.config.frame_stack, *self.config.state_shape), dtype=np.uint8)
        self.action_space = spaces.Discrete(len(self.actions))
        self._frames = FrameStack(self.config.frame_stack)
        self._episode_steps = 0
        self._last = None

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; ``seed`` seeds this and every later episode's start pose."""
        super().reset(seed=seed)
        task_seed = int(self.np_random.integers(2**31 - 1))
        self._last = self.task.reset(seed=task_seed, random_start=self.config.random_start)
        self._episode_steps = 0
        truth = self._last.ground_truth
        self.rules.start_episode(truth.progress_m, truth.cross_track_m)
        if self.marks is not None:
            self.marks.reset()
        return self._frames.reset(self._state(None)), self._info()

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Drive one control period with ``actions[action]``; return the Gymnasium 5-tuple."""
        if not self.action_space.contains(action):
            raise ValueError(f'action {action!r} is not in {self.action_space}')
        chosen = self.actions[int(action)]
        self._last = self.task.step(chosen.linear_x, chosen.angular_z)
        self._episode_steps += 1
        measurement = self._last.measurement
        truth = self._last.ground_truth
        outcome = self.rules.judge(int(action), float(measurement.error_px),
                                   bool(measurement.seen), self._episode_steps,
                                   truth.progress_m, float(measurement.centroid_error_px),
                                   truth.cross_track_m)
        info = self._info()
        if outcome.terminated or outcome.truncated:
            info['reason'] = outcome.reason
        return (self._frames.push(self._state(int(action))), float(outcome.reward),
                outcome.terminated, outcome.truncated, info)

    def _state(self, previous_action: int | None) -> np.ndarray:
        """Return the last frame's state, with the config's state marks."""
        if self.marks is None:
            return self._last.state
        return self.marks.mark(self._last.state, self._last.measurement, previous_action)

    def _info(self) -> dict[str, Any]:
        truth, measurement = self._last.ground_truth, self._last.measurement
        info = {'seen': bool(measurement.seen), 'progress_m': float(truth.progress_m),
                'laps': float(truth.laps), 'cross_track_m': float(truth.cross_track_m)}
        if measurement.seen:
            info['error_px'] = float(measurement.error_px)
        return info

    def render(self) -> np.ndarray | None:
        """Return the last camera frame (rgb uint8) in ``rgb_array`` mode."""
        if self.render_mode == 'rgb_array' and self._last is not None:
            return self._last.frame
        return None

    def close(self) -> None:
        """Release the simulator."""
        self.task.close()
