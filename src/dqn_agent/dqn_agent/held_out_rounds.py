"""
HeldOutRounds: a training run's held-out evaluations, as ``TrainingSession`` keeps them.

Every ``eval_interval`` steps a snapshot of the policy is evaluated in a child process
(``dqn_agent.held_out.HeldOutEvaluator``), one at a time; this module counts them, logs the
results, keeps the best one's snapshot as ``best.pt`` (``EvaluationRound.score``), notes the
first evaluation with every held-out track lapped, and holds their part of a checkpoint.
"""

import os
from pathlib import Path
from typing import Any, Callable

from .checkpoint import save_checkpoint
from .config import DqnConfig
from .held_out import EvaluationRound, HeldOutEvaluator
from .run_log import RunLog


class HeldOutRounds:
    """The held-out evaluations of a run: schedule, count, best score, first all lapped."""

    def __init__(self, directory: Path, config: DqnConfig) -> None:
        self.directory = directory
        self.config = config
        self.evaluator: HeldOutEvaluator | None = None
        self.count = 0
        self.best_score: tuple[float, float] | None = None
        self.first_all_lapped: tuple[int, float] | None = None
        self.last: EvaluationRound | None = None
        self._next_step = 0

    def schedule(self, steps: int) -> None:
        """Schedule evaluations after ``steps`` trained steps (none with ``eval_interval`` 0)."""
        if self.config.eval_interval:
            self.evaluator = HeldOutEvaluator(self.directory, self.config.eval_tracks,
                                              self.config.eval_max_steps,
                                              self.config.eval_lost_patience)
            self.directory.mkdir(exist_ok=True)
            self._next_step = self._due_after(steps)

    def start_when_due(self, steps: int, wall_time_s: float,
                       payload: Callable[[], dict]) -> None:
        """
        Snapshot ``payload()`` and evaluate it once the interval has passed.

        One that falls due while the one before still runs waits for it, and starts at the
        first step after that one is collected: none is lost, and the next falls due at the
        next multiple of ``eval_interval``.
        """
        if self.evaluator is None or steps < self._next_step or self.evaluator.busy:
            return
        self._next_step = self._due_after(steps)
        snapshot = save_checkpoint(self.directory / f'step_{steps}.pt', payload())
        self.evaluator.start(self.count, steps, wall_time_s, snapshot)
        self.count += 1

    def _due_after(self, steps: int) -> int:
        """Return the first multiple of ``eval_interval`` after ``steps``."""
        return self.config.eval_interval * (steps // self.config.eval_interval + 1)

    def collect(self, log: RunLog, best_path: Path, timeout_s: float = 0.0) -> str | None:
        """Log a finished evaluation, keep its snapshot at ``best_path`` when it ranks first."""
        if self.evaluator is None:
            return None
        try:
            finished = self.evaluator.poll(timeout_s)
        except RuntimeError as error:
            return f'warning: {error}'
        if finished is None:
            return None
        result, snapshot = finished
        self.last = result
        log.evaluation(result)
        notice = result.summary()
        if self.best_score is None or result.score > self.best_score:
            self.best_score = result.score
            os.replace(snapshot, best_path)
            notice += ' (best so far: best.pt)'
        else:
            snapshot.unlink()
        if result.all_lapped and self.first_all_lapped is None:
            self.first_all_lapped = (result.total_steps, result.wall_time_s)
            notice += (f'; first evaluation with every held-out track lapped: step '
                       f'{result.total_steps:,}, {result.wall_time_s / 60:.1f} min of training')
        return notice

    def state(self) -> dict:
        """Return the checkpoint's ``session.evaluation``."""
        return {
            'count': self.count,
            'best_score': None if self.best_score is None else list(self.best_score),
            'first_all_lapped': (None if self.first_all_lapped is None
                                 else list(self.first_all_lapped)),
        }

    def restore(self, state: dict[str, Any]) -> None:
        """Take back ``state()`` of a checkpoint (an evaluation running then is lost)."""
        self.count = int(state.get('count', 0))
        if state.get('best_score') is not None:
            self.best_score = tuple(float(value) for value in state['best_score'])
        if state.get('first_all_lapped') is not None:
            steps, wall_time = state['first_all_lapped']
            self.first_all_lapped = (int(steps), float(wall_time))

    def close(self) -> None:
        """Stop a running evaluation."""
        if self.evaluator is not None:
            self.evaluator.close()
