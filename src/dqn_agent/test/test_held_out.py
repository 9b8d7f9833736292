"""Held-out evaluation during training: eval.csv, best.pt follows evaluations, resume."""

import csv
import math
import os
from pathlib import Path
import subprocess
import sys

from dqn_agent.checkpoint import load_checkpoint
from dqn_agent.held_out import (EVAL_CSV_COLUMNS, evaluate_checkpoint, EvaluationRound,
                                TrackOutcome)
from dqn_agent.run_dir import BEST_CHECKPOINT
from dqn_agent.run_log import EVAL_CSV
from dqn_agent.training import TrainingSession
import pytest
import torch

sys.path.insert(0, str(Path(__file__).parent))
from test_training import drive, small_config, ToyLine  # noqa: E402, I100


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    """Keep this test's numerics timings (the evaluation child's too) to itself."""
    monkeypatch.setenv('XDG_CACHE_HOME', str(tmp_path / 'cache'))


def train_until(session: TrainingSession, toy: ToyLine, steps: int) -> None:
    """Feed frames until the session has trained ``steps`` steps in all."""
    while session.steps < steps:
        drive(session, toy, 1)


def read_rows(path: Path) -> list[dict]:
    with path.open(newline='') as handle:
        return list(csv.DictReader(handle))


def outcome(laps: int, rmse_px: float, track: str = 'oval') -> TrackOutcome:
    return TrackOutcome(track, laps, 5.0 * laps, 500, 'laps' if laps else 'steps', rmse_px,
                        0.99, 0.01)


class ScriptedEvaluator:
    """Stands in for the child process: each start finishes at once with the next outcomes."""

    def __init__(self, directory: Path, results: list) -> None:
        self.directory = directory
        self.results = list(results)
        self.finished = None
        self.busy = False

    def start(self, evaluation, total_steps, wall_time_s, snapshot) -> None:
        outcomes = tuple(self.results.pop(0))
        self.finished = (EvaluationRound(evaluation, total_steps, wall_time_s, outcomes),
                         snapshot)

    def poll(self, timeout_s: float = 0.0):
        finished, self.finished = self.finished, None
        return finished

    def close(self) -> None:
        """Nothing runs."""


def test_a_real_evaluation_writes_eval_csv_and_its_snapshot_becomes_best_pt(tmp_path):
    config = small_config(eval_interval=60, eval_tracks=['oval', 'reversed:oval'],
                          eval_max_steps=40, total_steps=60, checkpoint_interval=10**6)
    session = TrainingSession(config, tmp_path / 'run')
    try:
        train_until(session, ToyLine(1), 60)
        assert session.evaluating == 60
        session.finish_evaluation()
        assert session.evaluating is None
        online = {name: tensor.clone() for name, tensor in
                  session.agent.online.state_dict().items()}
        notices = session.take_notices()
        progress = session.progress()
    finally:
        session.close()
    rows = read_rows(tmp_path / 'run' / EVAL_CSV)
    assert list(rows[0]) == list(EVAL_CSV_COLUMNS)
    assert [(row['evaluation'], row['total_steps'], row['track']) for row in rows] == [
        ('0', '60', 'oval'), ('0', '60', 'reversed:oval')]
    for row in rows:
        assert int(row['steps']) <= 40 and row['ended'] in ('steps', 'laps', 'lost')
        assert float(row['progress_m']) < 40 * 0.1 * 0.5 + 1e-6  # 40 steps at <= 0.5 m/s
        assert float(row['wall_time_s']) > 0.0
    best = load_checkpoint(tmp_path / 'run' / BEST_CHECKPOINT)
    assert best['agent']['steps'] == 60
    for name, tensor in best['agent']['online'].items():
        assert torch.equal(tensor, online[name])
    assert any(notice.startswith('eval @60: ') and 'best.pt' in notice for notice in notices)
    assert progress.evaluation.startswith('eval @60: ')
    assert not list((tmp_path / 'run' / 'eval').iterdir())  # no snapshot or result left


def test_the_lost_patience_reaches_the_evaluation_child(tmp_path, monkeypatch):
    import line_error_monitor.evaluation as evaluation

    patiences = []
    real_evaluate = evaluation.evaluate

    def recording_evaluate(*args, **kwargs):
        patiences.append(kwargs['lost_patience'])
        return real_evaluate(*args, **kwargs)

    config = small_config(eval_interval=60, eval_tracks=['oval'], eval_max_steps=20,
                          total_steps=60, checkpoint_interval=10**6, eval_lost_patience=37)
    session = TrainingSession(config, tmp_path / 'run')
    try:
        train_until(session, ToyLine(1), 60)
        session.finish_evaluation()
        child = session._held_out.evaluator
        assert child.lost_patience == 37
        snapshot = tmp_path / 'run' / BEST_CHECKPOINT
        monkeypatch.setattr(evaluation, 'evaluate', recording_evaluate)
        [outcome] = evaluate_checkpoint(snapshot, ['oval'], 20, child.lost_patience)
    finally:
        session.close()
    assert patiences == [37] and outcome.steps <= 20
    with pytest.raises(ValueError, match='eval_lost_patience'):
        small_config(eval_lost_patience=0)


def test_best_pt_follows_laps_first_then_rmse_and_survives_a_resume(tmp_path):
    run = tmp_path / 'run'
    config = small_config(eval_interval=30, eval_tracks=['a', 'b'], total_steps=10**6,
                          checkpoint_interval=10**6)
    script = [[outcome(1, 40.0, 'a'), outcome(0, 10.0, 'b')],   # 1 lap: the best
              [outcome(1, 20.0, 'a'), outcome(0, 15.0, 'b')],   # 1 lap, lower RMSE: best
              [outcome(0, 5.0, 'a'), outcome(0, 5.0, 'b')],     # no lap: not best
              [outcome(1, 30.0, 'a'), outcome(1, 30.0, 'b')]]   # every track lapped: best
    session = TrainingSession(config, run)
    session._held_out.evaluator = ScriptedEvaluator(session._held_out.directory, script[:3])
    best_steps = []
    try:
        toy = ToyLine(2)
        for evaluation in range(3):
            train_until(session, toy, 30 * (evaluation + 1))
            session._collect_evaluation()
            best_steps.append(load_checkpoint(run / BEST_CHECKPOINT)['agent']['steps'])
        assert session.first_all_lapped is None
        session.save()
    finally:
        session.close()
    assert best_steps == [30, 60, 60]
    assert not (run / 'eval' / 'step_90.pt').exists()
    resumed = TrainingSession(config, run, resume=True)
    resumed._held_out.evaluator = ScriptedEvaluator(resumed._held_out.directory, script[3:])
    try:
        train_until(resumed, ToyLine(3), 120)
        resumed._collect_evaluation()
        assert load_checkpoint(run / BEST_CHECKPOINT)['agent']['steps'] == 120
        assert resumed.first_all_lapped[0] == 120
    finally:
        resumed.close()
    rows = read_rows(run / EVAL_CSV)
    assert [int(row['total_steps']) for row in rows] == [30, 30, 60, 60, 90, 90, 120, 120]
    assert [row['evaluation'] for row in rows[-2:]] == ['3', '3']


def test_an_evaluation_due_while_the_one_before_runs_is_late_not_lost(tmp_path):
    run = tmp_path / 'run'
    config = small_config(eval_interval=30, eval_tracks=['a'], total_steps=10**6,
                          checkpoint_interval=10**6)
    session = TrainingSession(config, run)
    evaluator = ScriptedEvaluator(session._held_out.directory,
                                  [[outcome(1, 20.0 - index, 'a')] for index in range(4)])
    session._held_out.evaluator = evaluator
    try:
        toy = ToyLine(4)
        train_until(session, toy, 30)
        evaluator.busy = True  # the evaluation of step 30 runs past steps 60 and 75
        train_until(session, toy, 75)
        evaluator.busy = False
        session._collect_evaluation()
        train_until(session, toy, 76)  # the one due at 60 starts at the next step
        session._collect_evaluation()
        train_until(session, toy, 90)  # and the next falls due on the schedule
        session._collect_evaluation()
        evaluator.busy = True  # the run ends while it runs: the last policy is still owed
        train_until(session, toy, 120)
        evaluator.busy = False
        session.finish_evaluation()
    finally:
        session.close()
    rows = read_rows(run / EVAL_CSV)
    assert [int(row['total_steps']) for row in rows] == [30, 76, 90, 120]
    assert [row['evaluation'] for row in rows] == ['0', '1', '2', '3']
    assert load_checkpoint(run / BEST_CHECKPOINT)['agent']['steps'] == 120


def test_scores_rank_laps_before_rmse_and_a_blind_track_last():
    def score(*outcomes) -> tuple:
        return EvaluationRound(0, 0, 0.0, outcomes).score
    assert score(outcome(1, 90.0), outcome(1, 90.0)) > score(outcome(1, 5.0), outcome(0, 5.0))
    assert score(outcome(1, 20.0)) > score(outcome(1, 30.0))
    assert score(outcome(0, 30.0)) > score(outcome(0, math.nan))


def test_without_evaluations_best_pt_is_the_best_average_reward(tmp_path):
    config = small_config(eval_interval=0, checkpoint_interval=10**6)
    session = TrainingSession(config, tmp_path / 'run')
    try:
        train_until(session, ToyLine(4), 1000)
        session.save()
    finally:
        session.close()
    best = load_checkpoint(tmp_path / 'run' / BEST_CHECKPOINT)
    assert math.isfinite(best['session']['best_average'])
    assert best['session']['best_average'] >= session.average_reward
    assert not (tmp_path / 'run' / EVAL_CSV).exists()


@pytest.mark.skipif(not hasattr(os, 'SCHED_IDLE'), reason='SCHED_IDLE is Linux only')
def test_the_evaluation_child_runs_only_on_cpu_time_nothing_else_wants():
    # In a process of its own: SCHED_IDLE cannot be undone without privileges.
    probe = ('import os; from dqn_agent.held_out import lower_priority; '
             'print(lower_priority(), os.sched_getscheduler(0) == os.SCHED_IDLE)')
    result = subprocess.run([sys.executable, '-c', probe], capture_output=True, text=True,
                            timeout=120, check=True)
    assert result.stdout.split() == ['SCHED_IDLE', 'True']
    assert os.sched_getscheduler(0) != os.SCHED_IDLE
