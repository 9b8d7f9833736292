"""
Train in one process, without ROS: TrainingSession over LineFollowingTask.

The serial twin of ``ros2 run dqn_agent train`` (same session, same reward, same episode
plans), used by the learning benchmark and for throughput comparisons::

    python -m dqn_agent.inprocess --run-dir runs/quick --steps 20000
    python -m dqn_agent.inprocess --preset paper --time-limit 600 --set seed=3
    python -m dqn_agent.inprocess --run-dir runs/quick --resume --set total_steps=40000

SIGINT, SIGTERM and SIGHUP stop a run as Ctrl-C does (the episode in progress is cut off and
``last.pt`` saved), also where a shell started it in the background with SIGINT ignored.
"""

import argparse
from dataclasses import dataclass, replace
import math
from pathlib import Path
import signal
import sys
import time
from typing import Any, Callable, Sequence

from fwmr_sim.simulation import domain_randomization, SimConfig
from fwmr_sim.track import TrackError
from fwmr_sim.track_specs import resolve_track
from line_error_monitor.task import LineFollowingTask
from line_follow_contract.settings import parameter_names
import yaml

from .checkpoint import CheckpointError
from .config import ConfigError, DqnConfig, preset, PRESETS
from .learner_process import SUPERVISED_SIGNALS
from .run_dir import choose_run_dir, load_run_config, TrainingError
from .schedules import LearnerError
from .training import RESUME_OVERRIDABLE, TrainingSession


@dataclass(frozen=True)
class RunSummary:
    """What an in-process run did."""

    run_dir: Path
    steps: int
    episodes: int
    wall_time_s: float
    steps_per_s: float
    interrupted: bool
    health_warning: str


def format_progress(session: TrainingSession) -> str:
    """Return a one-line progress report (steps, episodes, epsilon, reward, speed, ETA)."""
    progress = session.progress()
    health = session.health
    eta = 'ETA -' if not math.isfinite(progress.eta_s) else f'ETA {progress.eta_s / 60:.1f} min'
    line = (f'steps {progress.steps}/{progress.total_steps}  episodes {progress.episodes}  '
            f'eps {progress.epsilon:.2f}  avg reward {progress.mean_reward:.1f}  '
            f'{progress.steps_per_s:.0f} steps/s  {eta}  loss {progress.loss:.3g}  '
            f'forward {health.forward_share:.0%}  progress {health.progress_m:.1f} m/episode')
    if progress.evaluation:
        line += f'  {progress.evaluation}'
    return '\n'.join([*session.take_notices(), line]
                     + ([f'  ! {health.warning}'] if health.warning else []))


def train_in_process(config: DqnConfig, run_dir: str | Path, resume: bool = False,
                     sim_config: SimConfig | None = None, time_limit_s: float | None = None,
                     report: Callable[[str], None] | None = print,
                     report_every_s: float = 10.0) -> RunSummary:
    """
    Train until ``config.total_steps`` (or ``time_limit_s``), then save ``last.pt``.

    One LineFollowingTask is built per training track and kept, in a randomized world when
    ``config.domain_randomization``. Ctrl-C stops the run cleanly: the episode in progress
    is cut off and a checkpoint saved.
    """
    session = TrainingSession(config, run_dir, resume=resume)
    sim_config = sim_config or SimConfig()
    if session.config.domain_randomization:
        sim_config = replace(sim_config, **domain_randomization(sim_config.renderer))
    tasks: dict[str, LineFollowingTask] = {}
    started = time.monotonic()
    next_report = started + report_every_s
    steps_at_start = session.steps
    interrupted = False

    def out_of_time() -> bool:
        return time_limit_s is not None and time.monotonic() - started >= time_limit_s

    try:
        while not session.done and not out_of_time():
            plan = session.next_episode()
            if plan.track not in tasks:
                tasks[plan.track] = LineFollowingTask(resolve_track(plan.track), sim_config,
                                                      session.config.perception())
            observation = tasks[plan.track].reset(
                seed=plan.seed, random_start=plan.reset_pose != 'start',
                before_join=plan.join_start)
            while True:
                decision = session.on_frame(observation.state, observation.measurement,
                                            observation.ground_truth)
                if decision.episode_over or session.done or out_of_time():
                    break
                observation = tasks[plan.track].step(decision.linear_x, decision.angular_z)
                if report is not None and time.monotonic() >= next_report:
                    next_report += report_every_s
                    report(format_progress(session))
        if session.done:
            session.finish_evaluation()
            if report is not None:
                for notice in session.take_notices():
                    report(notice)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        session.abort_episode()
        session.save()
        elapsed = time.monotonic() - started
        summary = RunSummary(Path(run_dir), session.steps, session.episodes,
                             session.wall_time_s, (session.steps - steps_at_start) / elapsed,
                             interrupted, session.health.warning)
        session.close()
        for task in tasks.values():
            task.close()
    return summary


def parse_assignment(text: str, settings: Sequence[type] = (DqnConfig,)) -> tuple[str, Any]:
    """Parse ``NAME=VALUE`` (VALUE in YAML, as ``-p`` reads it) for a parameter of ``settings``."""
    names = [name for settings_class in settings for name in parameter_names(settings_class)]
    name, separator, value = text.partition('=')
    if not separator or name not in names:
        raise ConfigError(f'--set {text!r}: expected NAME=VALUE with NAME one of '
                          f'{", ".join(names)}')
    return name, yaml.safe_load(value)


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    parser = argparse.ArgumentParser(
        prog='python -m dqn_agent.inprocess',
        description='Train the DQN line follower in one process (no ROS), then save '
                    'RUN_DIR/last.pt.')
    parser.add_argument('--preset', choices=sorted(PRESETS), default='default',
                        help='hyperparameter preset (default: %(default)s)')
    parser.add_argument('--run-dir', type=Path, default=None,
                        help='where episodes.csv, tensorboard/ and checkpoints go '
                             '(default: runs/inprocess-<time>)')
    parser.add_argument('--steps', type=int, default=None,
                        help='total environment steps (overrides total_steps)')
    parser.add_argument('--time-limit', type=float, default=None, metavar='SECONDS',
                        help='stop after this much wall time (a checkpoint is saved)')
    parser.add_argument('--resume', action='store_true',
                        help="continue RUN_DIR/last.pt with the run's own settings")
    parser.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                        help='override a hyperparameter (YAML value, e.g. n_step=5 or '
                             'train_tracks=[default,seed:4]); repeatable')
    parser.add_argument('--renderer', choices=('fast', 'tiny'), default='fast',
                        help='camera renderer of the simulator (default: %(default)s)')
    parser.add_argument('--quiet', action='store_true', help='no progress lines')
    return parser


def stop_on_signals() -> None:
    """
    Make the stop signals interrupt the run as Ctrl-C does, once; later ones wait for the save.

    A job that a non-interactive shell starts with ``&`` inherits SIGINT ignored, and Python's
    default leaves SIGTERM and SIGHUP fatal: either way a stopped run lost its steps since the
    last checkpoint.
    """
    def interrupt(signum: int, frame: Any) -> None:
        for stop in SUPERVISED_SIGNALS:
            signal.signal(stop, saving)
        raise KeyboardInterrupt(signal.Signals(signum).name)

    def saving(signum: int, frame: Any) -> None:
        print(f'dqn_agent.inprocess: {signal.Signals(signum).name} while saving: the '
              'checkpoint is written first', file=sys.stderr)

    for signum in SUPERVISED_SIGNALS:
        signal.signal(signum, interrupt)


def main(argv: list[str] | None = None) -> int:
    """Parse arguments, train, print a summary; return the exit code."""
    args = build_parser().parse_args(argv)
    stop_on_signals()
    try:
        overrides = dict(parse_assignment(text) for text in args.set)
        if args.steps is not None:
            overrides['total_steps'] = args.steps
        if args.resume:
            if args.run_dir is None:
                raise TrainingError('--resume needs --run-dir')
            base = load_run_config(args.run_dir)
            fixed = sorted(set(overrides) - set(RESUME_OVERRIDABLE))
            if fixed:
                raise ConfigError(f'a resumed run keeps its settings; only '
                                  f'{", ".join(RESUME_OVERRIDABLE)} may change, not '
                                  f'{", ".join(fixed)}')
            config = DqnConfig.from_values(overrides, base=base)
        else:
            config = preset(args.preset, **overrides)
        run_dir = choose_run_dir(args.run_dir, prefix='inprocess-')
        summary = train_in_process(
            config, run_dir, resume=args.resume,
            sim_config=SimConfig(renderer=args.renderer), time_limit_s=args.time_limit,
            report=None if args.quiet else print)
    except (ConfigError, CheckpointError, TrainingError, TrackError) as error:
        print(f'dqn_agent.inprocess: {error}', file=sys.stderr)
        return 2
    except KeyboardInterrupt as stop:
        print(f'dqn_agent.inprocess: stopped by {stop} before training began', file=sys.stderr)
        return 130
    except LearnerError as error:
        # train_in_process saved last.pt on the way out, from what the acting side holds.
        print(f'dqn_agent.inprocess: {error}; checkpoint saved: {run_dir / "last.pt"}',
              file=sys.stderr)
        return 1
    state = 'interrupted' if summary.interrupted else 'finished'
    print(f'{state}: {summary.steps} steps, {summary.episodes} episodes, '
          f'{summary.steps_per_s:.0f} steps/s; checkpoint {summary.run_dir / "last.pt"}')
    if summary.health_warning:
        print(f'warning: {summary.health_warning}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
