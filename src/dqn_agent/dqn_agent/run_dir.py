"""
Run directories: where a run goes, the rules for starting or resuming one, its saved config.

A run directory holds one run: ``last.pt`` marks it (a new run refuses a directory that has
one, ``--resume`` needs it), ``best.pt``, ``episodes.csv``, ``eval.csv``, ``tensorboard/``,
``numerics.json`` and the children's ``logs/``. New runs go under ``runs/<date-time>``.
"""

from datetime import datetime
import os
from pathlib import Path

from .checkpoint import CheckpointError, load_checkpoint, remove_stale_temporaries
from .config import ConfigError, DqnConfig, saved_config

RUNS_DIR = Path('runs')
LAST_CHECKPOINT = 'last.pt'
BEST_CHECKPOINT = 'best.pt'


class TrainingError(RuntimeError):
    """A run directory cannot be used as asked (a finished run in the way, nothing to resume)."""


def choose_run_dir(run_dir: Path | None = None, resume: str | None = None,
                   prefix: str = '') -> Path:
    """
    Return the run directory a command line asks for.

    ``resume``: 'latest' (the newest run under ``runs/`` with a ``last.pt``) or a directory;
    otherwise ``run_dir``, or a new ``runs/<prefix><date-time>``.
    """
    if resume == 'latest':
        runs = sorted(path.parent for path in RUNS_DIR.glob(f'*/{LAST_CHECKPOINT}'))
        if not runs:
            raise TrainingError(f'nothing to resume: no {RUNS_DIR}/*/{LAST_CHECKPOINT}')
        return runs[-1]
    if resume:
        return Path(resume)
    if run_dir:
        return Path(run_dir)
    return RUNS_DIR / (prefix + datetime.now().strftime('%Y%m%d-%H%M%S'))


def open_run_dir(run_dir: str | os.PathLike, resume: bool) -> Path:
    """
    Create or check ``run_dir`` for a new run (no ``last.pt`` yet) or a resumed one (one).

    The temporary files of a save that was killed are removed.
    """
    run_dir = Path(run_dir)
    last = run_dir / LAST_CHECKPOINT
    if resume and not last.is_file():
        raise TrainingError(f'nothing to resume: {last} does not exist')
    if not resume and last.exists():
        raise TrainingError(f'{run_dir} already holds a run ({last}); resume it or '
                            'choose another run directory')
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise TrainingError(f'cannot use {run_dir} as the run directory: '
                            f'{error.strerror}') from None
    for checkpoint in (last, run_dir / BEST_CHECKPOINT):
        remove_stale_temporaries(checkpoint)
    return run_dir


def load_run_config(run_dir: str | os.PathLike) -> DqnConfig:
    """Return the config a run directory's last checkpoint was trained with."""
    path = Path(run_dir) / LAST_CHECKPOINT
    saved = load_checkpoint(path)['config']
    try:
        return saved_config(saved)
    except ConfigError as error:
        raise CheckpointError(f'checkpoint {path} holds an unusable config: {error}') from None
