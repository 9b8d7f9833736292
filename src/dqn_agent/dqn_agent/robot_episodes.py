"""
Per-robot episode state of a ``TrainingSession``: frames in, running totals, reset seeds.

Each robot of a run has its own ``EpisodeRules``, state marks, running ``Episode``, last
action, demonstrator, ``EpisodePlan`` and episode count; ``episode_seed`` gives robot r's k-th
reset seed and ``episode_draws`` the generator of its plan (robot 0's are those of a one-robot
run).
"""

from dataclasses import dataclass
import math
from typing import Any

from line_camera.vns import VnsController
import numpy as np

from .config import DqnConfig
from .reward import EpisodeRules
from .state_marks import StateMarks


@dataclass(frozen=True)
class EpisodePlan:
    """
    How to reset for the next episode: which track spec, seed and start pose, and who drives.

    ``join_start``: start before the track's join (``FwmrSimulation.reset(before_join=...)``;
    a random start on a track without one);
    ``demonstrated``: the VNS baseline drives the episode (``demonstration_share``).
    """

    episode: int
    track: str
    seed: int
    random_start: bool
    join_start: bool = False
    demonstrated: bool = False

    @property
    def reset_pose(self) -> str:
        """Return the simulator node's ``reset_pose`` for this plan."""
        if self.join_start:
            return 'join'
        return 'random' if self.random_start else 'start'


@dataclass
class Episode:
    """Running totals of the episode in progress."""

    steps: int = 0
    reward: float = 0.0
    forward_actions: int = 0
    progress_m: float = math.nan
    laps: float = math.nan
    demonstrated: bool = False
    plan: EpisodePlan | None = None  # how it was reset (None: not through next_episode)


@dataclass(frozen=True)
class RobotFrame:
    """One robot's frame for ``on_frames``: its DQN state, line measurement, ground truth."""

    robot: int
    state: np.ndarray
    measurement: Any
    ground_truth: Any | None = None


@dataclass
class RobotState:
    """
    What the session keeps per robot: its rules, running episode, last action, plans.

    ``marks`` draws the state marks (None: ``state_marks`` off); ``demonstrator`` is the VNS
    controller driving the running episode and ``demonstration_draws`` its exploration
    generator, both None in an episode the network drives; ``plan`` is the last
    ``next_episode`` plan, until the episode it planned ends.
    """

    rules: EpisodeRules
    marks: StateMarks | None = None
    episode: Episode | None = None
    last_action: int = -1
    episodes: int = 0
    demonstrator: VnsController | None = None
    demonstration_draws: np.random.Generator | None = None
    plan: EpisodePlan | None = None


def episode_seed(config: DqnConfig, episode: int, robot: int = 0) -> int:
    """Return the reset seed of a robot's ``episode``: a fixed function of the run seed."""
    entropy = [config.seed, 3, episode] + ([robot] if robot else [])
    # 31 bits: the simulator takes seeds as non-negative int32 ROS parameters.
    return int(np.random.SeedSequence(entropy).generate_state(1)[0] >> 1)


def episode_draws(config: DqnConfig, episode: int, robot: int = 0) -> np.random.Generator:
    """
    Return the generator of a robot's ``episode`` plan: where it starts, who drives it.

    A fixed function of the run seed and the episode, as ``episode_seed``, so a resumed run
    and the graph make the same plans as an uninterrupted in-process run.
    """
    return np.random.default_rng([config.seed, 5, episode] + ([robot] if robot else []))


def note_ground_truth(episode: Episode, ground_truth: Any | None) -> None:
    """Keep the ground truth's progress and laps as the episode's latest."""
    if ground_truth is not None:
        episode.progress_m = float(ground_truth.progress_m)
        episode.laps = float(ground_truth.laps)
