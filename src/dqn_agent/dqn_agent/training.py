"""
TrainingSession: the training logic shared by the ROS ``train`` node and in-process training.

The caller owns the environment. Per episode it asks ``next_episode()`` which track, seed and
start to reset to, resets, then feeds every frame to ``on_frame(state, measurement,
ground_truth)`` and executes the returned ``Decision`` until ``decision.episode_over``. The
session computes the reward from the previous action, the current error and the step's
ground-truth progress, decides termination (off the line for more than ``lost_line_patience``
frames) versus truncation (``max_episode_steps``) with ``reward.EpisodeRules``, runs the
agent, logs each episode (``dqn_agent.run_log``), and checkpoints every
``checkpoint_interval`` steps (``save()`` at any time, e.g. on Ctrl-C).

With ``config.robots`` > 1 the caller drives several robots: every call names its ``robot``,
each robot has its own episode, tracks and seeds (``next_episode(robot)``), and
``on_frames`` takes the frames of several robots at once and acts for all of them with one
forward pass. Steps, the replay ratio, checkpoints and evaluations count every robot's steps.

Every ``eval_interval`` steps a held-out evaluation (``dqn_agent.held_out``) drives a snapshot
of the policy one lap of each ``eval_tracks`` track in a child process; its rows go to
``eval.csv`` (``held_out.EVAL_CSV_COLUMNS``) and the best evaluation's snapshot is ``best.pt``
(the bookkeeping is ``dqn_agent.held_out_rounds.HeldOutRounds``).

Why this file is longer than the project's 400 lines: it is one class, the session's state
machine, whose methods share its counters and logs; the parts that stand alone are modules of
their own (``robot_episodes``, ``held_out_rounds``, ``run_log``, ``policy_health``,
``checkpoint``, ``reward``).
"""

from collections import deque
from dataclasses import dataclass
import json
import math
import os
from pathlib import Path
import time
from typing import Any, Callable

from line_camera.vns import VnsController
from line_follow_contract.actions import Action, action_set
import numpy as np

from .agent import DqnAgent, resolve_device
from .checkpoint import check_compatible, CheckpointError, load_checkpoint, save_checkpoint
from .config import DqnConfig, saved_config
from .held_out import EvaluationRound
from .held_out_rounds import HeldOutRounds
from .policy_health import Health, HEALTH_WINDOW, judge_health
from .reward import EpisodeRules
from .robot_episodes import (Episode, episode_draws, episode_seed, EpisodePlan,
                             note_ground_truth, RobotFrame, RobotState)
from .run_dir import BEST_CHECKPOINT, LAST_CHECKPOINT, open_run_dir
from .run_log import RunLog
from .state_marks import StateMarks

AVERAGE_WINDOW = 100
# How this run's networks compute and the timings that chose it (dqn_agent.calibration).
NUMERICS_FILE = 'numerics.json'
# Fields that may differ between a run and its resumption: they do not change what is learned.
RESUME_OVERRIDABLE = ('total_steps', 'checkpoint_interval', 'save_replay', 'torch_threads',
                      'learner', 'numerics', 'eval_interval', 'eval_tracks', 'eval_max_steps',
                      'eval_lost_patience', 'device')
EVAL_DIR = 'eval'
# The demonstrator's dead band: VNS's lowest-RMSE one on the generalization suite (vns.py).
DEMONSTRATION_DEAD_BAND_PX = 10.0
# At the end of a run, how long ``finish_evaluation`` waits for the one still running.
FINAL_EVALUATION_TIMEOUT_S = 600.0


@dataclass(frozen=True)
class Decision:
    """What to do with the frame just seen: a command, or end the episode and reset."""

    action_index: int
    linear_x: float
    angular_z: float
    episode_over: bool
    reason: str = ''


@dataclass(frozen=True)
class Progress:
    """A snapshot for a progress bar."""

    steps: int
    total_steps: int
    episodes: int
    epsilon: float
    mean_reward: float
    steps_per_s: float
    eta_s: float
    loss: float
    evaluation: str = ''


class TrainingSession:
    """
    Reward, episode bookkeeping, logging and checkpoints around a DqnAgent.

    ``run_dir`` receives ``episodes.csv``, TensorBoard events under ``tensorboard/``, and
    ``last.pt`` / ``best.pt`` (best 100-episode average reward). With ``resume=True`` the
    session continues from ``run_dir/last.pt``; otherwise ``run_dir`` must not hold a run.
    """

    def __init__(self, config: DqnConfig, run_dir: str | os.PathLike, resume: bool = False,
                 device: str | None = None, tensorboard: bool = True,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.config = config
        self.run_dir = open_run_dir(run_dir, resume)
        self.actions: tuple[Action, ...] = tuple(action_set(config.action_set))
        self._robots = [RobotState(EpisodeRules.from_config(config, self.actions),
                                   StateMarks(self.actions, config.state_size)
                                   if config.state_marks else None)
                        for _ in range(config.robots)]
        self._clock = clock
        self.agent = DqnAgent(config, len(self.actions),
                              device=device or resolve_device(config.device))
        (self.run_dir / NUMERICS_FILE).write_text(json.dumps(
            {role: choice.to_dict() for role, choice in self.agent.numerics.items()},
            indent=1) + '\n')
        self.episodes = 0
        self._rewards: deque[float] = deque(maxlen=AVERAGE_WINDOW)
        self._recent: deque[tuple[float, float, float]] = deque(maxlen=HEALTH_WINDOW)
        self._best_average = -math.inf
        self._wall_offset = 0.0
        self._held_out = HeldOutRounds(self.run_dir / EVAL_DIR, config)
        self._notices: list[str] = []
        if resume:
            try:
                self._restore(self.run_dir / LAST_CHECKPOINT)
            except BaseException:
                self.agent.close()
                raise
        self._started = clock()
        self._rate_samples: deque[tuple[float, int]] = deque([(self._started, self.steps)],
                                                             maxlen=30)
        self._next_checkpoint = config.checkpoint_interval * (
            self.steps // config.checkpoint_interval + 1)
        self._held_out.schedule(self.steps)
        self._log = RunLog(self.run_dir, self.episodes,
                           self._held_out.count if config.eval_interval else None,
                           tensorboard, purge_step=self.steps if resume else None,
                           robots=config.robots)

    @property
    def steps(self) -> int:
        """Return the environment steps trained so far."""
        return self.agent.steps

    @property
    def done(self) -> bool:
        """Return True once ``total_steps`` steps are trained."""
        return self.steps >= self.config.total_steps

    @property
    def in_episode(self) -> bool:
        """Return True while robot 0's episode is running (its first frame has been seen)."""
        return self.robot_in_episode(0)

    def robot_in_episode(self, robot: int) -> bool:
        """Return True while the robot's episode is running."""
        return self._robots[robot].episode is not None

    def next_episode(self, robot: int = 0) -> EpisodePlan:
        """Return how to reset the robot's next episode (tracks in turn, seeded starts)."""
        config = self.config
        tracks = config.train_tracks
        state = self._robots[robot]
        own = state.episodes
        draws = episode_draws(config, own, robot)
        join_start = bool(draws.random() < config.join_start_share)
        demonstrated = bool(draws.random() < config.demonstration_share) and (
            not config.demonstration_steps or self.steps < config.demonstration_steps)
        # The plan of the episode about to start: its frames are judged by it.
        state.demonstrator = VnsController(DEMONSTRATION_DEAD_BAND_PX) if demonstrated else None
        state.demonstration_draws = draws if demonstrated else None
        state.plan = EpisodePlan(episode=self.episodes,
                                 track=tracks[(robot + own) % len(tracks)],
                                 seed=episode_seed(config, own, robot),
                                 random_start=config.random_start, join_start=join_start,
                                 demonstrated=demonstrated)
        return state.plan

    def on_frame(self, state: np.ndarray, measurement: Any,
                 ground_truth: Any | None = None, robot: int = 0) -> Decision:
        """
        Take the next frame and return what to do.

        ``state`` is the uint8 DQN input (``config.state_shape``), ``measurement`` a
        LineMeasurement (``seen``, ``error_px``, ``centroid_error_px``: NaN where unknown),
        ``ground_truth`` a GroundTruth (``progress_m``, ``laps``, ``cross_track_m``) or None.
        The first frame after a reset begins an episode; a decision with ``episode_over`` asks
        the caller to reset.
        """
        return self.on_frames([RobotFrame(robot, state, measurement, ground_truth)])[0]

    def on_frames(self, frames: list[RobotFrame]) -> list[Decision | None]:
        """
        Take the frames of several robots (one each) and return each one's decision.

        The robots act with one forward pass. Once ``total_steps`` are trained, the frames
        left get None (no step is taken from them).
        """
        decisions: list[Decision | None] = [None] * len(frames)
        acting: list[tuple[int, np.ndarray]] = []
        ended: list[tuple[int, Any]] = []
        for index, frame in enumerate(frames):
            if self.done:
                break
            outcome, stack = self._observe(frame)
            if stack is not None:
                acting.append((index, stack))
            else:
                ended.append((index, outcome))
        network_acting = [(index, stack) for index, stack in acting
                          if self._robots[frames[index].robot].demonstrator is None]
        actions = dict(zip([index for index, _ in network_acting], self.agent.choose(
            [frames[index].robot for index, _ in network_acting],
            [stack for _, stack in network_acting]) if network_acting else []))
        for index, _ in acting:
            frame = frames[index]
            if index not in actions:
                actions[index] = self.agent.follow(frame.robot, self._demonstrate(frame))
            decisions[index] = self._command(self._robots[frame.robot], actions[index])
        self._checkpoint_and_evaluate()
        for index, outcome in ended:
            self._finish_episode(frames[index].robot, outcome.terminated, outcome.truncated,
                                 outcome.reason)
            decisions[index] = Decision(-1, 0.0, 0.0, True, outcome.reason)
        return decisions

    def _observe(self, frame: RobotFrame) -> tuple[Any, np.ndarray | None]:
        """Judge a robot's frame and store its transition; return the outcome and its stack."""
        ground_truth = frame.ground_truth
        progress_m = None if ground_truth is None else ground_truth.progress_m
        cross_track_m = None if ground_truth is None else ground_truth.cross_track_m
        stream, robot = frame.robot, self._robots[frame.robot]
        measurement = frame.measurement
        starting = robot.episode is None
        state = frame.state
        if robot.marks is not None:
            if starting:
                robot.marks.reset()
            state = robot.marks.mark(state, measurement, None if starting else robot.last_action)
        if starting:
            robot.episode = Episode(demonstrated=robot.demonstrator is not None,
                                    plan=robot.plan)
            note_ground_truth(robot.episode, ground_truth)
            robot.rules.start_episode(progress_m, cross_track_m)
            return None, self.agent.observe(state, stream=stream)
        episode = robot.episode
        episode.steps += 1
        episode.forward_actions += self.actions[robot.last_action].linear_x > 0.0
        outcome = robot.rules.judge(robot.last_action, float(measurement.error_px),
                                    bool(measurement.seen), episode.steps, progress_m,
                                    float(measurement.centroid_error_px), cross_track_m)
        episode.reward += outcome.reward
        note_ground_truth(episode, ground_truth)
        return outcome, self.agent.observe(
            state, (outcome.reward, outcome.terminated, outcome.truncated), stream)

    def _demonstrate(self, frame: RobotFrame) -> int:
        """Return the demonstrator's action for a robot's frame, at epsilon_end exploration."""
        robot = self._robots[frame.robot]
        action = robot.demonstrator.decide(frame.measurement)
        if robot.demonstration_draws.random() < self.config.epsilon_end:
            action = int(robot.demonstration_draws.integers(len(self.actions)))
        return action

    def _checkpoint_and_evaluate(self) -> None:
        """Save and start a held-out evaluation when their intervals have passed."""
        if self.steps >= self._next_checkpoint:
            self._next_checkpoint += self.config.checkpoint_interval
            self.save()
        self._held_out.start_when_due(self.steps, self.wall_time_s, self._payload)

    def abort_episode(self, reason: str = 'cut off', robot: int = 0) -> None:
        """
        End the robot's running episode without a last transition (e.g. a stall).

        It is logged with terminated = truncated = 0, and ``reason`` goes to TensorBoard.
        """
        if self._robots[robot].episode is None:
            return
        self.agent.abandon_episode(robot)
        self._log.cut_off(self.episodes, reason, self.steps)
        self._finish_episode(robot, False, False, reason)

    def _command(self, robot: RobotState, action: int) -> Decision:
        robot.last_action = action
        chosen = self.actions[action]
        return Decision(action, chosen.linear_x, chosen.angular_z, False)

    def _finish_episode(self, index: int, terminated: bool, truncated: bool,
                        end: str) -> None:
        robot = self._robots[index]
        episode, robot.episode = robot.episode, None
        robot.demonstrator = robot.demonstration_draws = robot.plan = None  # planned anew
        robot.episodes += 1
        self._rewards.append(episode.reward)
        forward_share = episode.forward_actions / max(episode.steps, 1)
        if not episode.demonstrated:  # the health is the network's
            self._recent.append((forward_share, episode.progress_m, episode.laps))
        stats = self.agent.stats
        row = {
            'episode': self.episodes, 'robot': index,
            # Empty where the caller reset without asking next_episode.
            'track': episode.plan.track if episode.plan else '',
            'seed': episode.plan.seed if episode.plan else '',
            'demonstrated': int(episode.demonstrated), 'total_steps': self.steps,
            'n_step': episode.steps,
            'reward': episode.reward, 'average_reward': self.average_reward,
            'forward_share': forward_share, 'progress_m': episode.progress_m,
            'laps': episode.laps, 'terminated': int(terminated), 'truncated': int(truncated),
            'end': end, 'epsilon': self.agent.epsilon, 'loss': stats.last_loss,
            'wall_time_s': self.wall_time_s,
        }
        self.episodes += 1
        self._collect_evaluation()
        self._log.episode(row, self.steps, stats.mean_q, self.progress().steps_per_s)

    @property
    def average_reward(self) -> float:
        """Return the mean reward of the last 100 episodes (NaN before the first)."""
        return float(np.mean(self._rewards)) if self._rewards else math.nan

    @property
    def wall_time_s(self) -> float:
        """Return the training wall time, including earlier runs of a resumed session."""
        return self._wall_offset + self._clock() - self._started

    def progress(self) -> Progress:
        """Return steps, episodes, epsilon, mean reward, steps/s and ETA."""
        now = self._clock()
        if now - self._rate_samples[-1][0] >= 1.0:
            self._rate_samples.append((now, self.steps))
        then, steps_then = self._rate_samples[0]
        rate = (self.steps - steps_then) / (now - then) if now > then else 0.0
        remaining = max(self.config.total_steps - self.steps, 0)
        eta = remaining / rate if rate > 0 else math.inf
        return Progress(self.steps, self.config.total_steps, self.episodes, self.agent.epsilon,
                        self.average_reward, rate, eta, self.agent.stats.last_loss,
                        self.last_evaluation.summary() if self.last_evaluation else '')

    @property
    def evaluating(self) -> int | None:
        """Return the step of the held-out evaluation still running, or None."""
        evaluator = self._held_out.evaluator
        return evaluator.running_step if evaluator is not None else None

    @property
    def last_evaluation(self) -> EvaluationRound | None:
        """Return the latest held-out evaluation logged, or None."""
        return self._held_out.last

    @property
    def first_all_lapped(self) -> tuple[int, float] | None:
        """Return (steps, wall time) of the first evaluation with every track lapped."""
        return self._held_out.first_all_lapped

    def finish_evaluation(self, timeout_s: float = FINAL_EVALUATION_TIMEOUT_S) -> None:
        """
        Log the running evaluation and the one still due, each waited for up to ``timeout_s``.

        At the end of a run: the last policy is evaluated even when its evaluation fell due
        while the one before still ran.
        """
        self._collect_evaluation(timeout_s)
        self._held_out.start_when_due(self.steps, self.wall_time_s, self._payload)
        self._collect_evaluation(timeout_s)

    def take_notices(self) -> list[str]:
        """Return (and forget) the lines the session has for the user: evaluation results."""
        notices, self._notices = self._notices, []
        return notices

    def _collect_evaluation(self, timeout_s: float = 0.0) -> None:
        """Log a finished evaluation; keep its snapshot as best.pt when it ranks first."""
        notice = self._held_out.collect(self._log, self.run_dir / BEST_CHECKPOINT, timeout_s)
        if notice:
            self._notices.append(notice)

    @property
    def health(self) -> Health:
        """Return forward share and progress of recent episodes, and a warning if degenerate."""
        return judge_health(self._recent, self.agent.epsilon)

    def save(self) -> Path:
        """
        Write ``last.pt`` atomically.

        ``best.pt`` is the best held-out evaluation's snapshot, or, without evaluations
        (``eval_interval`` 0), the checkpoint of the best 100-episode average reward.
        """
        payload = self._payload()
        path = save_checkpoint(self.run_dir / LAST_CHECKPOINT, payload)
        if (not self.config.eval_interval and len(self._rewards) >= HEALTH_WINDOW
                and self.average_reward > self._best_average):
            self._best_average = self.average_reward
            payload['session']['best_average'] = self._best_average
            save_checkpoint(self.run_dir / BEST_CHECKPOINT, payload)
        return path

    def _payload(self) -> dict:
        """Return a checkpoint of the session as it is now."""
        return {
            'config': self.config.values(),
            'actions': [[action.name, action.linear_x, action.angular_z]
                        for action in self.actions],
            'network': {'in_channels': self.config.frame_stack, 'n_actions': len(self.actions),
                        'size': self.agent.online.size},
            'agent': self.agent.get_state(include_replay=self.config.save_replay),
            'session': {
                'episodes': self.episodes,
                'robot_episodes': [robot.episodes for robot in self._robots],
                'rewards': list(self._rewards),
                'recent': [list(item) for item in self._recent],
                'best_average': self._best_average,
                'wall_time_s': self.wall_time_s,
                'evaluation': self._held_out.state(),
            },
        }

    def _restore(self, path: Path) -> None:
        payload = load_checkpoint(path)
        check_compatible(payload, path, [action.name for action in self.actions],
                         self.config.frame_stack)
        saved = saved_config(payload['config']).values()
        differing = [name for name, value in self.config.values().items()
                     if name not in RESUME_OVERRIDABLE and saved[name] != value]
        if differing:
            raise CheckpointError(
                f'checkpoint {path} was trained with other settings: ' + ', '.join(
                    f'{name}={saved[name]!r} (now {getattr(self.config, name)!r})'
                    for name in differing) + "; resume with the run's own config "
                '(load_run_config)')
        try:
            self.agent.set_state(payload['agent'])
            session = payload['session']
            self.episodes = int(session['episodes'])
            # Runs of one robot before robots existed: its episodes are the run's.
            for robot, count in zip(self._robots,
                                    session.get('robot_episodes', [self.episodes])):
                robot.episodes = int(count)
            self._rewards.extend(float(value) for value in session['rewards'])
            self._recent.extend(tuple(item) for item in session['recent'])
            self._best_average = float(session['best_average'])
            self._wall_offset = float(session['wall_time_s'])
            self._held_out.restore(session.get('evaluation', {}))
        except (KeyError, TypeError, ValueError, RuntimeError) as error:
            raise CheckpointError(f'checkpoint {path} cannot be resumed: {error}') from None

    def close(self) -> None:
        """Stop the learner and a running evaluation, flush the logs (``save()`` saves)."""
        self._held_out.close()
        self.agent.close()
        self._log.close()
