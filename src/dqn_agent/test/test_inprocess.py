"""In-process training on the real simulator: runs, checkpoints, resumes, repeats by seed."""

import csv
import multiprocessing
import os
import signal
import subprocess
import sys
import time

from dqn_agent import inprocess
from dqn_agent.checkpoint import load_checkpoint
from dqn_agent.config import DqnConfig
from dqn_agent.inprocess import main, train_in_process
from dqn_agent.policy import make_controller
from fwmr_sim.track_specs import resolve_track
from line_error_monitor.evaluation import evaluate
from line_error_monitor.task import LineFollowingTask
import pytest


def quick_config(**overrides) -> DqnConfig:
    """Return a config that trains a few hundred steps quickly and repeatably."""
    values = {'total_steps': 500, 'learning_starts': 250, 'replay_capacity': 2_000,
              'epsilon_decay_steps': 500, 'learner': 'sync', 'max_episode_steps': 200,
              'train_tracks': ['default', 'reversed:default'], 'checkpoint_interval': 250}
    values.update(overrides)
    return DqnConfig(**values)


def rows(run_dir) -> list[dict]:
    """Return the episodes.csv rows without the wall time (which never repeats)."""
    with open(run_dir / 'episodes.csv', newline='') as handle:
        result = list(csv.DictReader(handle))
    for row in result:
        del row['wall_time_s']
    return result


def test_same_seed_same_training_steps_and_resume(tmp_path):
    first = train_in_process(quick_config(seed=4), tmp_path / 'a', report=None)
    second = train_in_process(quick_config(seed=4), tmp_path / 'b', report=None)
    assert first.steps == second.steps == 500
    assert rows(tmp_path / 'a') == rows(tmp_path / 'b')
    assert len(rows(tmp_path / 'a')) >= 2
    assert (tmp_path / 'a' / 'last.pt').is_file()
    resumed = train_in_process(quick_config(seed=4, total_steps=600), tmp_path / 'a',
                               resume=True, report=None)
    assert resumed.steps == 600
    assert int(rows(tmp_path / 'a')[-1]['total_steps']) == 600
    controller = make_controller(checkpoint=str(tmp_path / 'a' / 'last.pt'))
    with LineFollowingTask(resolve_track('default')) as task:
        observation = task.reset(seed=0)
        controller.reset()
        linear_x, angular_z = controller.act(observation)
    assert (linear_x, angular_z) in {(0.0, 0.5), (0.2, 0.0), (0.0, -0.5)}


def test_a_state_size_of_the_config_is_followed_from_training_to_the_evaluation(tmp_path):
    config = quick_config(state_size=48, total_steps=300, learning_starts=100)
    train_in_process(config, tmp_path, report=None)
    payload = load_checkpoint(tmp_path / 'last.pt')
    assert payload['network']['size'] == payload['config']['state_size'] == 48
    controller = make_controller(checkpoint=str(tmp_path / 'last.pt'))
    result = evaluate(controller, resolve_track('default'), steps=5, laps=None)
    assert result.episodes[0].steps == 5


def test_command_line_help_and_bad_arguments(tmp_path, capsys):
    result = subprocess.run([sys.executable, '-m', 'dqn_agent.inprocess', '--help'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0 and '--time-limit' in result.stdout
    assert main(['--run-dir', str(tmp_path / 'x'), '--set', 'gamma=2']) == 2
    assert 'gamma=2' in capsys.readouterr().err
    assert main(['--run-dir', str(tmp_path / 'y'), '--set', 'train_tracks=[nowhere]',
                 '--steps', '10']) == 2
    assert 'unknown track' in capsys.readouterr().err
    assert main(['--run-dir', str(tmp_path / 'z'), '--resume']) == 2
    assert 'does not exist' in capsys.readouterr().err


def test_a_killed_learner_process_ends_the_run_with_one_line_and_a_saved_checkpoint(
        tmp_path, monkeypatch, capsys):
    def kill_the_learner(line: str) -> None:
        for child in multiprocessing.active_children():
            if child.name == 'dqn-learner':
                os.kill(child.pid, signal.SIGKILL)

    def train_and_kill(*args, **kwargs):
        return train_in_process(*args, **{**kwargs, 'report': kill_the_learner,
                                          'report_every_s': 0.0})

    monkeypatch.setattr(inprocess, 'format_progress', lambda session: '')
    monkeypatch.setattr(inprocess, 'train_in_process', train_and_kill)
    code = main(['--run-dir', str(tmp_path / 'run'), '--steps', '3000', '--quiet',
                 '--set', 'learner=process', '--set', 'learning_starts=100',
                 '--set', 'replay_capacity=2000', '--set', 'eval_interval=0'])
    assert code == 1
    error = capsys.readouterr().err
    assert 'learner process ended unexpectedly (killed by SIGKILL)' in error
    assert 'checkpoint saved' in error and 'Traceback' not in error
    saved = load_checkpoint(tmp_path / 'run' / 'last.pt')
    assert 0 < saved['agent']['steps'] < 3000
    assert 'learner_lost' in saved['agent']


def ignore_sigint() -> None:
    """Start as a non-interactive shell starts a job with ``&``: SIGINT ignored."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@pytest.mark.parametrize('stop', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_a_stop_signal_saves_the_run_even_where_sigint_was_ignored_at_start(tmp_path, stop):
    run_dir = tmp_path / 'run'
    command = [sys.executable, '-m', 'dqn_agent.inprocess', '--run-dir', str(run_dir),
               '--steps', '100000', '--quiet', '--renderer', 'tiny',
               '--set', 'learning_starts=100', '--set', 'replay_capacity=2000',
               '--set', 'eval_interval=0']
    with subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          preexec_fn=ignore_sigint) as child:
        deadline = time.monotonic() + 180
        while len(rows(run_dir) if (run_dir / 'episodes.csv').exists() else []) < 1:
            assert child.poll() is None and time.monotonic() < deadline, child.stdout.read()
            time.sleep(0.2)
        child.send_signal(stop)
        output, _ = child.communicate(timeout=120)
    assert child.returncode == 0, output
    assert output.startswith('interrupted: ') or '\ninterrupted: ' in output, output
    saved = load_checkpoint(run_dir / 'last.pt')  # checkpoint_interval is 10,000 steps
    assert int(rows(run_dir)[-1]['total_steps']) <= saved['agent']['steps'] < 10_000
