"""TrainingSession on a toy line-error task: rewards, episode ends, CSV, checkpoints, resume."""

import csv
import math
from pathlib import Path
import shutil
from types import SimpleNamespace

from dqn_agent.checkpoint import CheckpointError
from dqn_agent.config import DqnConfig
from dqn_agent.reward import EpisodeRules
from dqn_agent.run_dir import TrainingError
from dqn_agent.run_log import CSV_COLUMNS
from dqn_agent.training import episode_seed, TrainingSession
from line_camera.vns import VnsController
from line_follow_contract.actions import PAPER_ACTIONS
import numpy as np
import pytest


class ToyLine:
    """
    A 1-D stand-in for camera + simulator: the error moves with the turns and drifts.

    The 84x84 frame shows a vertical bar at the error's position, so the state carries
    the information a real camera frame would.
    """

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.reset()

    def reset(self) -> None:
        self.error = float(self.rng.uniform(-60, 60))
        self.progress = 0.0

    def observe(self):
        state = np.full((84, 84), 200, dtype=np.uint8)
        column = int(np.clip(42 + self.error * 84 / 480, 0, 83))
        state[:, max(column - 2, 0):column + 2] = 20
        measurement = SimpleNamespace(seen=abs(self.error) < 240, error_px=self.error,
                                      centroid_error_px=self.error * 0.5)
        truth = SimpleNamespace(progress_m=self.progress, laps=self.progress / 10.0,
                                cross_track_m=self.error * 5e-4)
        return state, measurement, truth

    def step(self, linear_x: float, angular_z: float) -> None:
        self.error += -80.0 * angular_z + 30.0 * float(self.rng.normal()) * (linear_x > 0)
        self.progress += linear_x * 0.1


def small_config(**overrides) -> DqnConfig:
    """Return a quick config: sync learner, small replay, frequent checkpoints."""
    values = {'replay_capacity': 3_000, 'learning_starts': 64, 'batch_size': 8,
              'epsilon_decay_steps': 300, 'target_update_interval': 20,
              'max_episode_steps': 40, 'checkpoint_interval': 150, 'learner': 'sync',
              'train_tracks': ['default', 'seed:7'], 'save_replay': True}
    values.update(overrides)
    return DqnConfig(**values)


def drive(session: TrainingSession, toy: ToyLine, steps: int) -> list:
    """Run the caller's loop for ``steps`` frames; return every Decision."""
    decisions = []
    for _ in range(steps):
        if not session.in_episode:
            session.next_episode()
            toy.reset()
        decision = session.on_frame(*toy.observe())
        decisions.append(decision)
        if not decision.episode_over:
            toy.step(decision.linear_x, decision.angular_z)
    return decisions


def read_csv(path):
    with open(path, newline='') as handle:
        return list(csv.DictReader(handle))


@pytest.mark.parametrize('reward', ['corrected', 'progress'])
def test_episodes_are_logged_with_rewards_from_the_previous_action(tmp_path, reward):
    config = small_config(reward=reward, lost_line_patience=3)
    session = TrainingSession(config, tmp_path / 'run')
    toy = ToyLine(0)
    rules = EpisodeRules(reward, PAPER_ACTIONS, config.max_episode_steps, 3)
    expected_rewards, episode_reward, episode_steps, previous = [], 0.0, 0, None
    ends, forward_shares, forward, decision_reasons = [], [], 0, []
    for _ in range(600):
        if not session.in_episode:
            toy.reset()
        state, measurement, truth = toy.observe()
        decision = session.on_frame(state, measurement, truth)
        if previous is None:
            rules.start_episode(truth.progress_m)
        else:
            episode_steps += 1
            outcome = rules.judge(previous, measurement.error_px, measurement.seen,
                                  episode_steps, truth.progress_m)
            episode_reward += outcome.reward
            forward += previous == 1
        if decision.episode_over:
            expected_rewards.append(episode_reward)
            ends.append((episode_steps, outcome.terminated, outcome.truncated, outcome.reason))
            forward_shares.append(forward / episode_steps)
            episode_reward, episode_steps, previous, forward = 0.0, 0, None, 0
            decision_reasons.append(decision.reason)
        else:
            previous = decision.action_index
            action = PAPER_ACTIONS[decision.action_index]
            assert (decision.linear_x, decision.angular_z) == (action.linear_x,
                                                               action.angular_z)
            toy.step(decision.linear_x, decision.angular_z)
    session.close()
    rows = read_csv(tmp_path / 'run' / 'episodes.csv')
    assert tuple(rows[0]) == CSV_COLUMNS
    assert len(rows) == len(expected_rewards) == session.episodes > 5
    for number, (row, reward, (length, terminated, truncated, end), share) in enumerate(
            zip(rows, expected_rewards, ends, forward_shares)):
        assert int(row['episode']) == number
        assert float(row['reward']) == pytest.approx(reward, abs=1e-4)
        assert int(row['n_step']) == length
        assert row['terminated'] == str(int(terminated))
        assert row['truncated'] == str(int(truncated))
        assert int(row['terminated']) + int(row['truncated']) == 1
        assert row['end'] == end == decision_reasons[number]
        assert float(row['average_reward']) == pytest.approx(
            np.mean(expected_rewards[max(0, number - 99):number + 1]), abs=1e-3)
        assert float(row['forward_share']) == pytest.approx(share, abs=1e-5)
        if truncated:
            assert length == config.max_episode_steps
    assert any(truncated for _, _, truncated, _ in ends)
    assert any(terminated for _, terminated, _, _ in ends)
    reasons = {end for _, _, _, end in ends}
    assert f'{config.max_episode_steps} steps reached' in reasons
    assert any(end.startswith(('line lost for 4', '|error|')) for end in reasons)
    assert int(rows[-1]['total_steps']) <= session.steps
    assert (tmp_path / 'run' / 'last.pt').is_file()  # checkpoint cadence: 150 steps
    assert list((tmp_path / 'run' / 'tensorboard').glob('events.out.tfevents.*'))


def spun_plans(config: DqnConfig, run_dir: Path, count: int) -> list:
    """Return the plans of ``count`` episodes, each spun until the line leaves the view."""
    session = TrainingSession(config, run_dir, tensorboard=False)
    toy = ToyLine(1)
    plans = []
    while len(plans) < count:
        plans.append(session.next_episode())
        toy.reset()
        while not session.on_frame(*toy.observe()).episode_over:
            toy.step(0.0, 0.5)
    session.close()
    return plans


def test_episode_plans_take_tracks_in_turn_with_seeded_starts(tmp_path):
    config = small_config(seed=3, train_tracks=['a', 'b', 'c'])
    plans = spun_plans(config, tmp_path / 'run', 5)
    assert [plan.track for plan in plans] == ['a', 'b', 'c', 'a', 'b']
    assert [plan.episode for plan in plans] == [0, 1, 2, 3, 4]
    assert [plan.seed for plan in plans] == [episode_seed(config, n) for n in range(5)]
    assert len({plan.seed for plan in plans}) == 5
    assert all(plan.random_start for plan in plans)
    # episodes.csv names each episode's track and reset seed, so it can be driven again.
    rows = read_csv(tmp_path / 'run' / 'episodes.csv')
    assert [(row['track'], int(row['seed'])) for row in rows] == [
        (plan.track, plan.seed) for plan in plans]


def test_resume_continues_with_the_same_decisions(tmp_path):
    config = small_config(seed=21)
    first = TrainingSession(config, tmp_path / 'run', tensorboard=False)
    toy = ToyLine(4)
    drive(first, toy, 400)
    first.abort_episode()
    first.save()
    shutil.copytree(tmp_path / 'run', tmp_path / 'copy')
    toy_state = toy.rng.bit_generator.state
    continued = drive(first, toy, 300)
    first.close()
    # as after a crash: rows logged after the checkpoint are in the CSV, then dropped
    shutil.copy(tmp_path / 'run' / 'episodes.csv', tmp_path / 'copy' / 'episodes.csv')
    resumed_session = TrainingSession(config, tmp_path / 'copy', resume=True,
                                      tensorboard=False)
    assert resumed_session.steps == 400 - first_episode_starts(tmp_path / 'copy')
    toy.rng.bit_generator.state = toy_state
    resumed = drive(resumed_session, toy, 300)
    resumed_session.close()
    assert continued == resumed
    logged, relogged = (read_csv(tmp_path / name / 'episodes.csv') for name in ('run', 'copy'))
    for row in logged + relogged:
        del row['wall_time_s']
    assert logged == relogged


def first_episode_starts(run_dir) -> int:
    """Frames that began an episode (they are no transition) = episodes logged."""
    return len(read_csv(run_dir / 'episodes.csv'))


def test_run_directory_rules(tmp_path):
    config = small_config()
    with pytest.raises(TrainingError, match='nothing to resume'):
        TrainingSession(config, tmp_path / 'empty', resume=True, tensorboard=False)
    session = TrainingSession(config, tmp_path / 'run', tensorboard=False)
    session.save()
    session.close()
    with pytest.raises(TrainingError, match='already holds a run'):
        TrainingSession(config, tmp_path / 'run', tensorboard=False)
    with pytest.raises(CheckpointError, match='other settings: gamma=0.99'):
        TrainingSession(small_config(gamma=0.9), tmp_path / 'run', resume=True,
                        tensorboard=False)
    longer = TrainingSession(small_config(total_steps=10**6), tmp_path / 'run', resume=True,
                             tensorboard=False)
    longer.close()
    (tmp_path / 'run' / 'last.pt').write_bytes(b'garbage')
    with pytest.raises(CheckpointError, match='cannot be read'):
        TrainingSession(config, tmp_path / 'run', resume=True, tensorboard=False)


def test_progress_and_health_expose_a_parked_policy(tmp_path):
    now = [0.0]
    config = small_config(learning_starts=10, epsilon_start=0.0, epsilon_end=0.0,
                          total_steps=1_000)
    session = TrainingSession(config, tmp_path / 'run', tensorboard=False,
                              clock=lambda: now[0])
    toy = ToyLine(2)
    for _ in range(30):  # the robot never moves: error statistics would look perfect
        session.next_episode()
        toy.reset()
        toy.error = 0.0
        state, measurement, parked = toy.observe()  # at progress 0, on the line
        session.on_frame(state, measurement, parked)
        for _ in range(4):
            now[0] += 0.01
            session.on_frame(state, measurement, parked)
        session.abort_episode()
    health = session.health
    assert health.episodes == 20 and health.progress_m == 0.0
    assert 'degenerate' in health.warning
    progress = session.progress()
    assert progress.steps == 120 and progress.episodes == 30
    assert progress.steps_per_s == pytest.approx(100.0)
    assert progress.eta_s == pytest.approx((1_000 - 120) / 100.0)
    assert math.isnan(progress.mean_reward) is False
    session.close()


def test_an_unusable_run_directory_is_a_clear_error(tmp_path):
    (tmp_path / 'file').write_text('')
    for run_dir in (tmp_path / 'file' / 'run', Path('/proc/no_such_run')):
        with pytest.raises(TrainingError, match='cannot use .* as the run directory'):
            TrainingSession(small_config(), run_dir, tensorboard=False)


def test_a_start_removes_the_temporary_files_of_a_killed_save(tmp_path):
    session = TrainingSession(small_config(), tmp_path, tensorboard=False)
    session.save()
    session.close()
    for name in ('.last.pt.k2j3h4.tmp', '.best.pt.x.tmp'):
        (tmp_path / name).write_bytes(b'')  # what a SIGKILL during a save leaves
    TrainingSession(small_config(), tmp_path, resume=True, tensorboard=False).close()
    assert not list(tmp_path.glob('.*.tmp'))


def test_with_state_marks_the_replay_memory_holds_frames_marked_with_the_action_before(
        tmp_path):
    config = small_config(state_marks=True, lost_line_patience=2)
    session = TrainingSession(config, tmp_path / 'run', tensorboard=False)
    toy = ToyLine(2)
    decisions = drive(session, toy, 120)
    frames = session.agent.replay.state_dict()['frames'].numpy()
    session.close()
    columns = {0: 0, 1: 39, 2: 78}
    taken = {decision.action_index for decision in decisions if not decision.episode_over}
    marked = {column for frame in frames for column in columns.values()
              if (frame[:6, column:column + 6] == 0).all()}
    assert marked == {columns[action] for action in taken}
    unmarked = sum(not any((frame[:6, column:column + 6] == 0).all()
                           for column in columns.values()) for frame in frames)
    # the first frame of each episode follows no action
    assert unmarked == first_episode_starts(tmp_path / 'run') + session.in_episode


def test_demonstrated_episodes_are_driven_by_vns_until_demonstration_steps(tmp_path):
    config = small_config(demonstration_share=1.0, demonstration_steps=100, epsilon_end=0.0,
                          epsilon_start=0.0, max_episode_steps=30)
    session = TrainingSession(config, tmp_path / 'run', tensorboard=False)
    toy = ToyLine(3)
    plans, matched = [], []
    while session.steps < 200:
        plan = session.next_episode()
        plans.append((session.steps, plan.demonstrated))
        toy.reset()
        reference = VnsController(10.0)
        while True:
            state, measurement, truth = toy.observe()
            decision = session.on_frame(state, measurement, truth)
            if decision.episode_over:
                break
            if plan.demonstrated:
                matched.append(decision.action_index == reference.decide(measurement))
            toy.step(decision.linear_x, decision.angular_z)
    session.close()
    assert all(demonstrated == (steps < 100) for steps, demonstrated in plans)
    rows = read_csv(tmp_path / 'run' / 'episodes.csv')
    assert [row['demonstrated'] == '1' for row in rows] == [shown for _, shown in plans]
    assert any(demonstrated for _, demonstrated in plans)
    assert any(not demonstrated for _, demonstrated in plans)
    assert matched and all(matched)


def test_join_starts_are_planned_on_their_share_of_episodes_the_same_for_a_seed(tmp_path):
    def plans(share, name):
        return [plan.reset_pose for plan in spun_plans(
            small_config(seed=9, join_start_share=share), tmp_path / name, 40)]

    assert set(plans(0.0, 'none')) == {'random'} and set(plans(1.0, 'all')) == {'join'}
    half = plans(0.5, 'half')
    assert 10 <= half.count('join') <= 30 and half == plans(0.5, 'again')
