"""
Evaluate a controller on a track in lockstep, in one process (core: no rclpy).

Controllers are plugins (entry-point group ``line_error_monitor.controllers``, each
``name = module:factory`` with ``factory(**options: str) -> Controller``), so this module
imports neither the VNS baseline nor the DQN. The robot drives through
:class:`line_error_monitor.task.LineFollowingTask`, the in-process twin of the ROS graph, so
every run with the same seeds is the same run.

An episode starts at the track's start pose (``reset(seed)``) and ends after ``steps`` control
steps, after ``laps`` laps, or when the line was lost in ``lost_patience`` consecutive frames
(the episode then counts as lost).
"""

from dataclasses import dataclass, field, replace
from importlib.metadata import entry_points
import math
import time
from typing import Dict, List, Optional, Protocol, Sequence, Tuple

from fwmr_sim.simulation import SimConfig
from fwmr_sim.track import Track
from line_camera.perception import PerceptionConfig
from line_error_monitor.statistics import DEFAULT_MOVING_THRESHOLD_M, TrackingStatistics
from line_error_monitor.task import LineFollowingTask
import numpy as np

ENTRY_POINT_GROUP = 'line_error_monitor.controllers'
DEFAULT_LOST_PATIENCE = 10


class EvaluationError(ValueError):
    """A controller cannot be found, built or driven (bad spec, failing plugin)."""


class Controller(Protocol):
    """
    What the evaluation drives: one command per observed frame.

    A controller with a ``state_size`` attribute (a DQN policy: its network's input side)
    gets the observation's state image made that size.
    """

    def reset(self) -> None:
        """Start a new episode."""

    def act(self, observation) -> Tuple[float, float]:
        """Return ``(linear_x m/s, angular_z rad/s)`` for a :class:`~.task.Observation`."""


def parse_controller_spec(spec: str) -> Tuple[str, Dict[str, str]]:
    """
    Split ``NAME[:key=value,...]`` into the name and its string options.

    Values cannot contain commas; everything after the first ``=`` of an option is its value.
    """
    name, _, option_text = spec.partition(':')
    name = name.strip()
    if not name:
        raise EvaluationError(f'bad controller spec {spec!r}: want NAME[:key=value,...]')
    options = {}
    for item in filter(None, (part.strip() for part in option_text.split(','))):
        key, equals, value = item.partition('=')
        if not equals or not key.strip():
            raise EvaluationError(f'bad controller option {item!r} in {spec!r}: want key=value')
        options[key.strip()] = value.strip()
    return name, options


def available_controllers() -> Dict[str, object]:
    """Return the registered controller entry points by name."""
    return {point.name: point for point in entry_points(group=ENTRY_POINT_GROUP)}


def load_controller(spec: str) -> Controller:
    """Build the controller a ``NAME[:key=value,...]`` spec names (raises EvaluationError)."""
    name, options = parse_controller_spec(spec)
    registered = available_controllers()
    if name not in registered:
        known = ', '.join(sorted(registered)) or 'none installed'
        raise EvaluationError(f'unknown controller {name!r} (registered: {known})')
    try:
        factory = registered[name].load()
        controller = factory(**options)
    except Exception as error:  # a plugin's own failure, reported as one line
        raise EvaluationError(f'controller {spec!r} cannot be built: {error}') from None
    for method in ('reset', 'act'):
        if not callable(getattr(controller, method, None)):
            raise EvaluationError(f'controller {name!r} has no {method}() method')
    return controller


@dataclass
class Trace:
    """Per-step records of an evaluation (one entry per control step, episodes in order)."""

    episode: List[int] = field(default_factory=list)
    time_s: List[float] = field(default_factory=list)
    error_px: List[float] = field(default_factory=list)
    seen: List[bool] = field(default_factory=list)
    x: List[float] = field(default_factory=list)
    y: List[float] = field(default_factory=list)
    yaw: List[float] = field(default_factory=list)
    cross_track_m: List[float] = field(default_factory=list)
    progress_m: List[float] = field(default_factory=list)
    laps: List[int] = field(default_factory=list)

    def arrays(self) -> Dict[str, np.ndarray]:
        """Return every column as a numpy array."""
        return {name: np.asarray(values) for name, values in vars(self).items()}


@dataclass(frozen=True)
class EpisodeOutcome:
    """How one episode went."""

    seed: int
    steps: int
    progress_m: float
    laps: int
    ended: str  # 'steps' (budget used up), 'laps' (target reached) or 'lost'
    lap_time_s: float = math.nan  # sim time at which the first lap was complete


@dataclass
class EvaluationResult:
    """The statistics, per-step trace and episode outcomes of one controller on one track."""

    controller: str
    track: Track
    statistics: TrackingStatistics
    trace: Trace
    episodes: List[EpisodeOutcome]
    wall_time_s: float

    @property
    def summary(self) -> Dict[str, float]:
        """Return the TrackingStatistics summary over all episodes."""
        return self.statistics.summary()

    @property
    def lost_episodes(self) -> int:
        """Return the number of episodes that ended with the line lost."""
        return sum(outcome.ended == 'lost' for outcome in self.episodes)


def evaluate(controller: Controller, track: Track, seeds: Sequence[int] = (0,),
             steps: int = 2000, laps: Optional[int] = 1,
             lost_patience: int = DEFAULT_LOST_PATIENCE,
             sim_config: Optional[SimConfig] = None, perception_config=None,
             controller_name: str = '',
             moving_threshold_m: float = DEFAULT_MOVING_THRESHOLD_M) -> EvaluationResult:
    """
    Drive ``controller`` on ``track`` for one episode per seed; return the result.

    ``steps`` bounds each episode, ``laps`` (None: no target) ends it early, and
    ``lost_patience`` consecutive frames without the line end it as lost. Raises
    EvaluationError when the controller returns anything but two finite numbers.
    """
    if steps < 1 or lost_patience < 1 or (laps is not None and laps < 1):
        raise EvaluationError('steps, lost_patience and laps must be >= 1')
    statistics = TrackingStatistics(moving_threshold_m=moving_threshold_m)
    trace = Trace()
    outcomes = []
    started = time.perf_counter()
    with LineFollowingTask(track, sim_config,
                           _perception_for(controller, perception_config)) as task:
        for episode, seed in enumerate(seeds):
            outcomes.append(_run_episode(task, controller, seed, episode, steps, laps,
                                         lost_patience, statistics, trace))
            statistics.start_episode()
    return EvaluationResult(controller_name, track, statistics, trace, outcomes,
                            time.perf_counter() - started)


def _perception_for(controller: Controller, config: Optional[PerceptionConfig]):
    """Return the perception settings ``controller`` needs: its ``state_size`` if it has one."""
    state_size = getattr(controller, 'state_size', None)
    if state_size is None:
        return config
    return replace(config or PerceptionConfig(), state_size=state_size)


def _run_episode(task: LineFollowingTask, controller: Controller, seed: int, episode: int,
                 steps: int, laps: Optional[int], lost_patience: int,
                 statistics: TrackingStatistics, trace: Trace) -> EpisodeOutcome:
    observation = task.reset(seed=seed)
    controller.reset()
    lost_run = 0
    ended = 'steps'
    lap_time_s = math.nan
    count = 0
    while count < steps:
        linear_x, angular_z = _command(controller, observation)
        observation = task.step(linear_x, angular_z)
        count += 1
        measurement, truth = observation.measurement, observation.ground_truth
        x, y, yaw = task.simulation.pose
        statistics.add(measurement.error_px, measurement.seen, truth.cross_track_m,
                       truth.progress_m, truth.laps)
        for column, value in (
                (trace.episode, episode), (trace.time_s, observation.sim_time),
                (trace.error_px, measurement.error_px if measurement.seen else math.nan),
                (trace.seen, measurement.seen), (trace.x, x), (trace.y, y), (trace.yaw, yaw),
                (trace.cross_track_m, truth.cross_track_m),
                (trace.progress_m, truth.progress_m), (trace.laps, truth.laps)):
            column.append(value)
        if truth.laps >= 1 and math.isnan(lap_time_s):
            lap_time_s = observation.sim_time
        lost_run = 0 if measurement.seen else lost_run + 1
        if lost_run >= lost_patience:
            ended = 'lost'
            break
        if laps is not None and truth.laps >= laps:
            ended = 'laps'
            break
    truth = observation.ground_truth
    return EpisodeOutcome(seed, count, truth.progress_m, truth.laps, ended, lap_time_s)


def _command(controller: Controller, observation) -> Tuple[float, float]:
    try:
        linear_x, angular_z = (float(value) for value in controller.act(observation))
    except (TypeError, ValueError) as error:
        raise EvaluationError(f'controller returned no (linear_x, angular_z) pair: '
                              f'{error}') from None
    if not (math.isfinite(linear_x) and math.isfinite(angular_z)):
        raise EvaluationError(f'controller returned a non-finite command '
                              f'({linear_x}, {angular_z})')
    return linear_x, angular_z
