"""
Held-out evaluation during training, as Stable-Baselines3's EvalCallback does it.

Every ``eval_interval`` steps the training session writes a snapshot of the acting network
(a checkpoint) and a child process drives its greedy policy one lap from the start pose of
each ``eval_tracks`` track, in one process without ROS (``line_error_monitor.evaluation``
over ``line_error_monitor.task.LineFollowingTask``, the in-process twin of the graph), while
training goes on. The child takes only the CPU time the graph leaves (``lower_priority``). The
session polls it between episodes; one evaluation runs at a time. A lap ends as lost after
``eval_lost_patience`` frames in a row without the line: 10 by default, as the report's own
tracks, too few for an acute join, where the line is out of view for 30-40 frames; the report's
``--suite`` allows 60.

An evaluation ranks by laps first (held-out tracks lapped), then by the RMSE of the line
error over those tracks: ``EvaluationRound.score``. The default tracks are procedural seeds
used by neither training (``train_tracks``) nor the report (``seed:1001..1003``), so what
selects ``best.pt`` is not what reports it.
"""

from dataclasses import asdict, dataclass
import json
import math
import os
from pathlib import Path
import subprocess
import sys

EVAL_CSV_COLUMNS = ('evaluation', 'total_steps', 'wall_time_s', 'track', 'laps', 'progress_m',
                    'steps', 'ended', 'rmse_px', 'within_100px_share', 'cross_track_rmse_m')
# Where SCHED_IDLE is not offered (not Linux, or refused).
EVAL_NICENESS = 10


@dataclass(frozen=True)
class TrackOutcome:
    """One held-out track's lap: laps, progress, how it ended and the tracking figures."""

    track: str
    laps: int
    progress_m: float
    steps: int
    ended: str
    rmse_px: float
    within_100px_share: float
    cross_track_rmse_m: float


@dataclass(frozen=True)
class EvaluationRound:
    """The outcomes of one evaluation of the policy at ``total_steps``."""

    evaluation: int
    total_steps: int
    wall_time_s: float
    outcomes: tuple[TrackOutcome, ...]

    @property
    def lapped(self) -> int:
        """Return the number of tracks lapped."""
        return sum(outcome.laps >= 1 for outcome in self.outcomes)

    @property
    def all_lapped(self) -> bool:
        """Return True when every held-out track was lapped."""
        return bool(self.outcomes) and self.lapped == len(self.outcomes)

    @property
    def rmse_px(self) -> float:
        """Return the mean RMSE over the tracks (NaN where a track saw the line never)."""
        values = [outcome.rmse_px for outcome in self.outcomes]
        return float(sum(values) / len(values)) if values else math.nan

    @property
    def score(self) -> tuple[float, float]:
        """Return what ranks evaluations (higher is better): laps, then a lower RMSE."""
        rmse = self.rmse_px
        return float(self.lapped), -rmse if math.isfinite(rmse) else -math.inf

    def summary(self) -> str:
        """Return one short line, e.g. 'eval @40,000: 3/3 lapped, RMSE 28.1 px'."""
        return (f'eval @{self.total_steps:,}: {self.lapped}/{len(self.outcomes)} lapped, '
                f'RMSE {self.rmse_px:.1f} px')


def evaluate_checkpoint(checkpoint: str | os.PathLike, tracks: list[str], max_steps: int,
                        lost_patience: int) -> list[TrackOutcome]:
    """
    Drive the checkpoint's greedy policy one lap on each track; return the outcomes.

    A lap ends as lost after ``lost_patience`` frames in a row without the line.
    """
    from fwmr_sim.track_specs import resolve_track
    from line_error_monitor.evaluation import evaluate

    from .policy import make_controller

    controller = make_controller(checkpoint=str(checkpoint))
    outcomes = []
    for spec in tracks:
        result = evaluate(controller, resolve_track(spec), seeds=(0,), steps=max_steps, laps=1,
                          lost_patience=lost_patience)
        summary, episode = result.summary, result.episodes[0]
        outcomes.append(TrackOutcome(spec, int(episode.laps), float(episode.progress_m),
                                     int(episode.steps), episode.ended,
                                     float(summary['rmse_px']),
                                     float(summary['within_100px_share']),
                                     float(summary['cross_track_rmse_m'])))
    return outcomes


def lower_priority() -> str:
    """
    Let this process run only on CPU time nothing else wants; return how.

    SCHED_IDLE where Linux offers it, else ``nice`` by EVAL_NICENESS. A niced child still
    gets its share of the CPU the lockstep graph's processes wait for: with two robots on 2
    vCPUs, the graph trained at 71 steps/s beside niced evaluations, 86.5 beside SCHED_IDLE
    ones and 96 with none (docs/benchmarks.md, 2026-12-22).
    """
    if hasattr(os, 'SCHED_IDLE'):
        try:
            os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
            return 'SCHED_IDLE'
        except OSError:
            pass
    os.nice(EVAL_NICENESS)
    return f'nice {EVAL_NICENESS}'


class HeldOutEvaluator:
    """Evaluate snapshots in a child process, one at a time; ``poll`` returns the results."""

    def __init__(self, directory: Path, tracks: list[str], max_steps: int,
                 lost_patience: int) -> None:
        self.directory = directory
        self.tracks = list(tracks)
        self.max_steps = max_steps
        self.lost_patience = lost_patience
        self._child: subprocess.Popen | None = None
        self._pending: tuple[int, int, float, Path, Path] | None = None

    @property
    def busy(self) -> bool:
        """Return True while an evaluation is running."""
        return self._pending is not None

    @property
    def running_step(self) -> int | None:
        """Return the training step of the evaluation running, or None."""
        return None if self._pending is None else self._pending[1]

    def start(self, evaluation: int, total_steps: int, wall_time_s: float,
              snapshot: Path) -> None:
        """Start evaluating ``snapshot`` (a checkpoint); the caller checks ``busy`` first."""
        result = self.directory / f'step_{total_steps}.json'
        log = (self.directory / f'step_{total_steps}.log').open('w')
        with log:
            # A session of its own: a Ctrl-C for the trainer does not cut an evaluation off
            # mid-lap; the session ends it (``close``).
            self._child = subprocess.Popen(
                [sys.executable, '-m', 'dqn_agent.held_out', str(snapshot), str(result),
                 str(self.max_steps), str(self.lost_patience), *self.tracks],
                stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                start_new_session=True)
        self._pending = (evaluation, total_steps, wall_time_s, snapshot, result)

    def poll(self, timeout_s: float = 0.0) -> tuple[EvaluationRound, Path] | None:
        """
        Return ``(round, snapshot)`` of a finished evaluation, or None (none finished yet).

        Waits up to ``timeout_s`` for a running one. Raises RuntimeError when it failed.
        """
        if self._pending is None:
            return None
        try:
            self._child.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            return None
        evaluation, total_steps, wall_time_s, snapshot, result = self._pending
        self._pending = None
        try:
            outcomes = tuple(TrackOutcome(**item) for item in
                             json.loads(result.read_text(encoding='utf-8')))
        except (OSError, ValueError, TypeError) as error:
            snapshot.unlink(missing_ok=True)
            log = result.with_suffix('.log')
            raise RuntimeError(f'the evaluation of step {total_steps} failed (exit code '
                               f'{self._child.returncode}; its log: {log}): {error}') from None
        result.unlink()
        result.with_suffix('.log').unlink()
        return EvaluationRound(evaluation, total_steps, wall_time_s, outcomes), snapshot

    def close(self) -> None:
        """Stop a running evaluation."""
        if self._child is not None and self._child.poll() is None:
            self._child.kill()
            self._child.wait()
        self._pending = None


def main(argv: list[str] | None = None) -> int:
    """Evaluate CHECKPOINT on TRACKS and write the outcomes to RESULT (the child's entry)."""
    arguments = sys.argv[1:] if argv is None else argv
    checkpoint, result, max_steps, lost_patience, *tracks = arguments
    import torch

    lower_priority()
    torch.set_num_threads(1)
    outcomes = evaluate_checkpoint(checkpoint, tracks, int(max_steps), int(lost_patience))
    temporary = Path(f'{result}.tmp')
    temporary.write_text(json.dumps([asdict(outcome) for outcome in outcomes]),
                         encoding='utf-8')
    os.replace(temporary, result)
    return 0


if __name__ == '__main__':
    sys.exit(main())
