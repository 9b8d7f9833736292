"""
``ros2 run dqn_agent train`` through a real ROS graph: separate processes, real DDS.

Covers training for a few hundred steps (loss changes, checkpoint and logs written), a child
killed with SIGKILL mid-run (the run ends cleanly naming it, the checkpoint is intact, and
``--resume`` continues from it), Ctrl-C saving before exit, and a fleet of two robots that
goes on training when one robot's simulator is killed or its camera stops answering.
"""

import contextlib
import csv
import math
import os
from pathlib import Path
import re
import signal
import time

from dqn_agent.checkpoint import load_checkpoint
from dqn_agent.config import DqnConfig
from dqn_agent.policy import GreedyPolicy
from line_follow_contract.testing import (child_processes, NodeProcess, run_beside_a_simulator,
                                          wait_for)
import numpy as np
import pytest
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

# Small enough for a test, large enough that updates run: 64 warm-up steps, then one batch of
# 32 every 4 steps.
QUICK = {
    'learning_starts': 64,
    'replay_capacity': 2000,
    'epsilon_decay_steps': 200,
    'checkpoint_interval': 100,
    'max_episode_steps': 150,
    'target_update_interval': 10,
}


def start_train(run_dir: Path, total_steps: int, *extra: str, preexec=None,
                **parameters) -> NodeProcess:
    """Start the training supervisor for ``total_steps`` steps into ``run_dir``."""
    return NodeProcess('dqn_agent', 'train', ['--run-dir', str(run_dir), '--no-progress', *extra],
                       parameters={**QUICK, 'total_steps': total_steps, **parameters},
                       log_dir=run_dir.parent / f'{run_dir.name}_logs', preexec=preexec)


def episode_rows(run_dir: Path) -> list:
    """Return the rows of the run's episodes.csv (empty before the first episode ends)."""
    path = run_dir / 'episodes.csv'
    if not path.exists():
        return []
    with path.open(newline='') as handle:
        return list(csv.DictReader(handle))


def wait_for_episodes(train: NodeProcess, run_dir: Path, count: int) -> None:
    """Wait until the run has ended ``count`` episodes; fail the test if it stops before."""
    wait_for(lambda: len(episode_rows(run_dir)) >= count or not train.is_running(), 120,
             what=f'{count} training episode(s)')
    assert train.is_running(), train.output()


def test_trains_a_few_hundred_steps_through_dds(tmp_path):
    run_dir = tmp_path / 'run'
    with start_train(run_dir, 400) as train:
        code = train.wait(timeout=240)
    output = train.output()
    assert code == 0, output
    rows = episode_rows(run_dir)
    assert rows, output
    assert int(rows[-1]['total_steps']) <= 400
    losses = {row['loss'] for row in rows if row['loss'] and math.isfinite(float(row['loss']))}
    assert len(losses) >= 2, f'the loss never changed: {losses}'
    checkpoint = load_checkpoint(run_dir / 'last.pt')
    assert checkpoint['agent']['steps'] == 400
    assert (run_dir / 'monitor.csv').stat().st_size > 0
    assert any((run_dir / 'tensorboard').iterdir())
    assert 'checkpoint saved' in output
    # The run log names the machine and the numerics timed on it, for figures users quote.
    assert re.search(r'device: cpu \(device: auto\); cpu: .+, \d+ CPUs, flags: ', output), output
    assert 'numerics of the update: ' in output
    tracks = DqnConfig().train_tracks  # taken in turn, one robot
    assert [row['track'] for row in rows] == [tracks[index % len(tracks)]
                                              for index in range(len(rows))]


def test_the_joins_preset_trains_through_dds_on_moments_with_marks_and_join_starts(tmp_path):
    run_dir = tmp_path / 'run'
    # Half the episodes demonstrated, every start before the join: each part is exercised.
    with start_train(run_dir, 300, '--preset', 'joins', train_tracks=['acute:1'],
                     join_start_share=1.0, demonstration_share=0.5, eval_interval=0,
                     lost_line_patience=10) as train:
        code = train.wait(timeout=240)
    output = train.output()
    assert code == 0, output
    checkpoint = load_checkpoint(run_dir / 'last.pt')
    assert checkpoint['agent']['steps'] == 300
    assert checkpoint['config']['state_marks'] and checkpoint['config']['reward_error'] == 'moment'
    assert GreedyPolicy.from_checkpoint(run_dir / 'last.pt').needs_measurement
    simulator_log = (run_dir / 'logs' / 'fwmr_sim.log').read_text()
    assert simulator_log.count("on 'acute:1' at the join pose") >= len(episode_rows(run_dir))


@pytest.mark.parametrize('victim', ['fwmr_sim', 'line_camera', 'monitor'])
def test_killed_child_ends_the_run_with_a_checkpoint_and_resume_continues(tmp_path, victim):
    run_dir = tmp_path / 'run'
    train = start_train(run_dir, 100_000)
    try:
        wait_for_episodes(train, run_dir, 2)
        os.kill(child_processes(train.pid)[victim], signal.SIGKILL)
        code = train.wait(timeout=60)
    finally:
        train.stop()
    output = train.output()
    assert code == 1, output
    assert 'ended unexpectedly (killed by SIGKILL)' in output and victim in output, output
    saved = load_checkpoint(run_dir / 'last.pt')['agent']['steps']
    assert saved > 0

    with start_train(run_dir, saved + 150, '--resume', str(run_dir)) as resumed:
        code = resumed.wait(timeout=240)
    assert code == 0, resumed.output()
    assert f'resumed at step {saved}' in resumed.output()
    assert load_checkpoint(run_dir / 'last.pt')['agent']['steps'] == saved + 150


def test_ctrl_c_saves_before_exiting(tmp_path):
    run_dir = tmp_path / 'run'
    train = start_train(run_dir, 100_000)
    try:
        wait_for_episodes(train, run_dir, 1)
        train.interrupt()
        time.sleep(0.05)
        train.interrupt()  # an impatient second Ctrl-C must not break the save
        code = train.wait(timeout=60)
    finally:
        train.stop()
    output = train.output()
    assert code == 0, output
    assert 'stopped by SIGINT' in output
    assert load_checkpoint(run_dir / 'last.pt')['agent']['steps'] > 0
    assert not list(run_dir.glob('*.tmp*')), 'a temporary checkpoint file was left behind'


def test_a_run_refuses_to_start_beside_a_simulator_already_on_its_domain(tmp_path):
    run_dir = tmp_path / 'run'
    code, output = run_beside_a_simulator(lambda: start_train(run_dir, 400), tmp_path / 'other')
    assert code == 1, output
    assert 'error: /fwmr_sim already runs on ROS_DOMAIN_ID=' in output, output
    assert 'through --attach' in output
    assert not (run_dir / 'last.pt').exists()
    assert not (run_dir / 'logs' / 'fwmr_sim.log').exists()  # it started no graph of its own


def namespaced_child(pid: int, executable: str, namespace: str) -> int:
    """Return the pid of the child of ``pid`` running ``executable`` in ``namespace``."""
    for task in Path(f'/proc/{pid}/task').iterdir():
        for child in (task / 'children').read_text().split():
            cmdline = Path(f'/proc/{child}/cmdline').read_bytes().split(b'\0')
            if (len(cmdline) > 1 and Path(cmdline[1].decode()).name == executable
                    and f'__ns:={namespace}'.encode() in cmdline):
                return int(child)
    raise AssertionError(f'no {executable} child in {namespace}')


def start_fleet(run_dir: Path, steps: int) -> NodeProcess:
    """Start a two-robot run whose every episode runs its 150 steps on the one track."""
    # Never lost for long enough to end, and a reset loads no other track.
    return start_train(run_dir, steps, '--no-monitor', robots=2, eval_interval=0,
                       lost_line_patience=10_000, train_tracks=['default'])


def kill_simulator_mid_episode(train: NodeProcess, run_dir: Path) -> None:
    """SIGKILL robot 1's simulator 1 s after its first episode ended: inside its second."""
    wait_for(lambda: {row['robot'] for row in episode_rows(run_dir)} == {'0', '1'}
             or not train.is_running(), 120, what='an episode of each robot')
    assert train.is_running(), train.output()
    # Right at the end of an episode the robot is between episodes (its reset pending), and
    # leaving then cuts nothing off.
    time.sleep(1.0)
    os.kill(namespaced_child(train.pid, 'fwmr_sim', '/robot_1'), signal.SIGKILL)


def interrupt_once(train: NodeProcess, condition, timeout: float, what: str) -> int:
    """Wait until ``condition()`` holds (or the run ends), then Ctrl-C; return the exit code."""
    wait_for(lambda: condition() or not train.is_running(), timeout, what=what)
    train.interrupt()
    return train.wait(timeout=60)


def test_a_fleet_trains_on_when_one_robots_simulator_is_killed(tmp_path):
    run_dir = tmp_path / 'run'
    train = start_fleet(run_dir, 900)
    try:
        kill_simulator_mid_episode(train, run_dir)
        code = train.wait(timeout=240)
    finally:
        train.stop()
    output = train.output()
    assert code == 0, output
    left = [line for line in output.splitlines() if 'left the fleet' in line]
    assert len(left) == 1, output
    assert left[0].startswith("/robot_1 left the fleet: child process '/robot_1/fwmr_sim' "
                              'ended unexpectedly (killed by SIGKILL)'), left
    assert 'trained 900 steps; checkpoint saved' in output, output
    rows = episode_rows(run_dir)
    last_of_1 = max(index for index, row in enumerate(rows) if row['robot'] == '1')
    # Its unfinished episode is cut off, not terminal; robot 0 goes on alone after it.
    assert (rows[last_of_1]['terminated'], rows[last_of_1]['truncated']) == ('0', '0')
    assert [row['robot'] for row in rows[last_of_1 + 1:]] and all(
        row['robot'] == '0' for row in rows[last_of_1 + 1:])
    assert load_checkpoint(run_dir / 'last.pt')['agent']['steps'] == 900
    scalars = EventAccumulator(str(run_dir / 'tensorboard')).Reload().Tags()['scalars']
    assert {'episode/reward', 'robot_0/reward', 'robot_1/reward'} <= set(scalars)
    # A checkpoint of a fleet drives like any other.
    policy = GreedyPolicy.from_checkpoint(run_dir / 'last.pt', 'cpu')
    frame = np.zeros((policy.network.size, policy.network.size), dtype=np.uint8)
    assert policy.command(frame) in policy.commands


def test_a_robot_that_stops_answering_leaves_the_fleet(tmp_path):
    run_dir = tmp_path / 'run'
    # Stopped with Ctrl-C once robot 1 is back: when that happens depends on the machine.
    train = start_train(run_dir, 100_000, '--no-monitor', robots=2, eval_interval=0,
                        stall_timeout=1.0)
    camera = None
    try:
        wait_for(lambda: {row['robot'] for row in episode_rows(run_dir)} == {'0', '1'}
                 or not train.is_running(), 120, what='an episode of each robot')
        assert train.is_running(), train.output()
        camera = namespaced_child(train.pid, 'line_camera', '/robot_1')
        os.kill(camera, signal.SIGSTOP)
        wait_for(lambda: 'left the fleet' in train.output() or not train.is_running(), 60,
                 what='robot 1 leaving the fleet')
        os.kill(camera, signal.SIGCONT)  # it answers again, but it has left: training goes on
        code = interrupt_once(train, lambda: 'rejoined the fleet' in train.output(), 120,
                              'robot 1 rejoining the fleet')
    finally:
        if camera is not None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(camera, signal.SIGCONT)
        train.stop()
    output = train.output()
    assert code == 0, output
    assert '/robot_1 left the fleet: no new frame for ' in output, output
    assert 'after 2 resets in a row; 1 of 2 left' in output, output
    # Answering again after SIGCONT, it rejoins.
    assert '/robot_1 rejoined the fleet; 2 of 2 robots' in output, output
    assert 'stopped by SIGINT' in output, output


def whole_episodes_after_the_cut(rows: list, robot: str) -> list:
    """Return the robot's episodes that ran to their step limit after its first cut-off one."""
    cut = next((index for index, row in enumerate(rows) if row['robot'] == robot
                and (row['terminated'], row['truncated']) == ('0', '0')), None)
    if cut is None:
        return []
    return [row for row in rows[cut + 1:] if row['robot'] == robot and row['truncated'] == '1']


def test_a_simulator_restarted_under_the_same_namespace_rejoins_the_fleet(tmp_path):
    run_dir = tmp_path / 'run'
    # A budget no test reaches: how long the restarted simulator takes to rejoin depends on the
    # machine, so the run is stopped with Ctrl-C once robot 1 has driven a whole episode on it.
    train = start_fleet(run_dir, 100_000)
    restarted = None
    try:
        kill_simulator_mid_episode(train, run_dir)
        wait_for(lambda: 'left the fleet' in train.output() or not train.is_running(), 60,
                 what='robot 1 leaving the fleet')
        restarted = NodeProcess('fwmr_sim', 'fwmr_sim', [
            '--ros-args', '-r', '__ns:=/robot_1', '-r', '/clock:=/robot_1/clock'],
            parameters={'mode': 'lockstep'}, log_dir=tmp_path / 'restarted')
        code = interrupt_once(
            train, lambda: whole_episodes_after_the_cut(episode_rows(run_dir), '1'), 240,
            'a whole episode of robot 1 on the restarted simulator')
    finally:
        train.stop()
        if restarted is not None:
            restarted.stop()
    output = train.output()
    assert code == 0, output
    assert '/robot_1 rejoined the fleet; 2 of 2 robots' in output, output
    rows = episode_rows(run_dir)
    assert whole_episodes_after_the_cut(rows, '1'), rows
    assert load_checkpoint(run_dir / 'last.pt')['agent']['steps'] >= int(rows[-1]['total_steps'])
