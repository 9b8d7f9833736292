"""
The logs of a training run: ``episodes.csv``, ``eval.csv`` and TensorBoard scalars.

``episodes.csv`` columns: ``episode`` (0-based), ``robot`` (which robot drove it, 0 with
one), ``track`` and ``seed`` (the track spec and the simulator's reset seed of the episode's
plan, empty where the caller reset without one), ``demonstrated`` (1: the VNS demonstrator
drove it, ``demonstration_share``; such episodes stay out of the policy's health),
``total_steps`` (after the episode), ``n_step`` (the episode's length in steps: the paper's
"n_step", not the n of n-step returns), ``reward`` (sum), ``average_reward`` (mean of the
last 100 episodes' reward, the paper's Figure 9), ``forward_share`` (share of actions that
drive forward), ``progress_m`` and ``laps`` (ground truth at the episode's end, nan without
ground truth), ``terminated``, ``truncated`` (both 0 for an episode cut off by the caller),
``end`` (why it ended: the episode rules' reason, such as ``line lost`` or ``wrong way:
...``, or the caller's for a cut off one), ``epsilon``, ``loss`` (last update) and
``wall_time_s`` (training time so far, carried over on resume). Values are written as every
CSV of the workspace writes them (``line_follow_contract.csv_cells``).

A resumed run keeps the rows of the episodes and evaluations its checkpoint counts and drops
the later ones (written after that checkpoint, or cut off by a crash), so each row is logged
once; TensorBoard purges its later events the same way.
"""

import csv
import math
from pathlib import Path
from typing import Callable

from line_follow_contract.csv_cells import csv_cell

from .held_out import EVAL_CSV_COLUMNS, EvaluationRound

CSV_COLUMNS = ('episode', 'robot', 'track', 'seed', 'demonstrated', 'total_steps', 'n_step',
               'reward', 'average_reward', 'forward_share', 'progress_m', 'laps', 'terminated',
               'truncated', 'end', 'epsilon', 'loss', 'wall_time_s')
EPISODES_CSV = 'episodes.csv'
EVAL_CSV = 'eval.csv'
# Columns of an episode row that also go to TensorBoard (as episode/<name>).
EPISODE_SCALARS = ('reward', 'average_reward', 'n_step', 'forward_share', 'progress_m', 'laps',
                   'epsilon', 'loss')
# Those that also go to TensorBoard per robot (as robot_<i>/<name>) when there are several.
ROBOT_SCALARS = ('reward', 'n_step', 'forward_share', 'progress_m', 'laps')


class RunLog:
    """Append episode and evaluation rows to a run directory's CSV files and TensorBoard."""

    def __init__(self, run_dir: Path, episodes: int, evaluations: int | None,
                 tensorboard: bool = True, purge_step: int | None = None,
                 robots: int = 1) -> None:
        """
        Open the logs of a run that has ``episodes`` episodes and ``evaluations`` evaluations.

        ``evaluations`` None: the run has no held-out evaluation (no ``eval.csv``); with
        ``robots`` > 1 TensorBoard also gets each robot's episode figures.
        """
        self._robots = robots
        self._episodes_path = run_dir / EPISODES_CSV
        self._eval_path = run_dir / EVAL_CSV
        _keep_rows(self._episodes_path, CSV_COLUMNS, lambda row: int(row['episode']) < episodes)
        if evaluations is not None:
            _keep_rows(self._eval_path, EVAL_CSV_COLUMNS,
                       lambda row: int(row['evaluation']) < evaluations)
        self._writer = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter
            self._writer = SummaryWriter(str(run_dir / 'tensorboard'), purge_step=purge_step)

    def episode(self, row: dict, step: int, mean_q: float, steps_per_s: float) -> None:
        """Log a finished episode's ``row`` (every CSV_COLUMNS field) at step ``step``."""
        _append_rows(self._episodes_path, CSV_COLUMNS, [row])
        if self._writer is None:
            return
        for name in EPISODE_SCALARS:
            if math.isfinite(row[name]):
                self._writer.add_scalar(f'episode/{name}', row[name], step)
                if self._robots > 1 and name in ROBOT_SCALARS:
                    self._writer.add_scalar(f'robot_{row["robot"]}/{name}', row[name], step)
        if math.isfinite(mean_q):
            self._writer.add_scalar('train/mean_q', mean_q, step)
        self._writer.add_scalar('train/steps_per_s', steps_per_s, step)

    def cut_off(self, episode: int, reason: str, step: int) -> None:
        """Note in TensorBoard why an episode was cut off (it has no last transition)."""
        if self._writer is not None:
            self._writer.add_text('episode/cut_off', f'episode {episode}: {reason}', step)

    def evaluation(self, result: EvaluationRound) -> None:
        """Log a finished held-out evaluation: one row per track, and its scalars."""
        _append_rows(self._eval_path, EVAL_CSV_COLUMNS, [
            {'evaluation': result.evaluation, 'total_steps': result.total_steps,
             'wall_time_s': result.wall_time_s, **vars(outcome)}
            for outcome in result.outcomes])
        if self._writer is None:
            return
        step = result.total_steps
        self._writer.add_scalar('eval/lapped_share', result.lapped / len(result.outcomes), step)
        if math.isfinite(result.rmse_px):
            self._writer.add_scalar('eval/rmse_px', result.rmse_px, step)
        for outcome in result.outcomes:
            for name in ('laps', 'progress_m', 'rmse_px'):
                value = float(getattr(outcome, name))
                if math.isfinite(value):
                    self._writer.add_scalar(f'eval/{outcome.track}/{name}', value, step)

    def close(self) -> None:
        """Flush and close TensorBoard (the CSV files are closed after every row)."""
        if self._writer is not None:
            self._writer.close()


def _append_rows(path: Path, columns: tuple[str, ...], rows: list[dict]) -> None:
    with path.open('a', newline='') as handle:
        writer = csv.writer(handle)
        for row in rows:
            writer.writerow([csv_cell(row[column]) for column in columns])


def _keep_rows(path: Path, columns: tuple[str, ...], keep: Callable[[dict], bool]) -> None:
    """Write the header of ``path`` and keep its rows that ``keep`` accepts (resume)."""
    def kept(row: dict) -> bool:
        try:
            return keep(row)
        except (KeyError, TypeError, ValueError):  # a row cut off by a crash
            return False

    rows = []
    if path.exists():
        with path.open(newline='') as handle:
            rows = [row for row in csv.DictReader(handle) if kept(row)]
    with path.open('w', newline='') as handle:
        writer = csv.DictWriter(handle, columns, extrasaction='ignore')
        writer.writeheader()
        writer.writerows(rows)
