"""The greedy policy of a checkpoint and the ``dqn`` evaluation plugin."""

from importlib.metadata import entry_points
from types import SimpleNamespace

from dqn_agent.checkpoint import CheckpointError
from dqn_agent.config import DqnConfig
from dqn_agent.policy import DqnController, GreedyPolicy, make_controller
from dqn_agent.state_marks import StateMarks
from dqn_agent.training import TrainingSession
from line_follow_contract.actions import PAPER_ACTIONS, WIDE_ACTIONS
import numpy as np
import pytest
import torch


@pytest.fixture(scope='module')
def wide_checkpoint(tmp_path_factory):
    """Return the last.pt of an untrained run on the wide action set, 2 frames stacked."""
    run_dir = tmp_path_factory.mktemp('wide')
    session = TrainingSession(DqnConfig(replay_capacity=1_000, learner='sync', frame_stack=2,
                                        action_set='wide'), run_dir, tensorboard=False)
    path = session.save()
    weights = session.agent.online.state_dict()
    session.close()
    return path, weights


def test_entry_point_names_the_factory():
    (entry,) = [item for item in entry_points(group='line_error_monitor.controllers')
                if item.name == 'dqn']
    assert entry.load() is make_controller


def test_controller_drives_with_the_checkpoints_own_actions(wide_checkpoint):
    path, weights = wide_checkpoint
    controller = make_controller(checkpoint=str(path))
    assert isinstance(controller, DqnController)
    assert controller.policy.names == [action.name for action in WIDE_ACTIONS]
    rng = np.random.default_rng(3)
    frames = [rng.integers(0, 256, (84, 84), dtype=np.uint8) for _ in range(3)]
    reference = GreedyPolicy.from_checkpoint(path).network
    assert all(torch.equal(reference.state_dict()[name], tensor)
               for name, tensor in weights.items())
    controller.reset()
    stacks = [np.stack([frames[0], frames[0]]), np.stack([frames[0], frames[1]]),
              np.stack([frames[1], frames[2]])]
    for frame, stack in zip(frames, stacks):
        command = controller.act(SimpleNamespace(state=frame))
        with torch.no_grad():
            index = int(reference(torch.from_numpy(stack)[None])[0].argmax())
        chosen = WIDE_ACTIONS[index]
        assert command == (chosen.linear_x, chosen.angular_z)


def test_reset_starts_a_new_frame_stack(wide_checkpoint):
    policy = GreedyPolicy.from_checkpoint(wide_checkpoint[0])
    frame_a = np.zeros((84, 84), np.uint8)
    frame_b = np.full((84, 84), 255, np.uint8)
    policy.decide(frame_a)
    policy.reset()
    fresh = GreedyPolicy.from_checkpoint(wide_checkpoint[0])
    assert policy.decide(frame_b) == fresh.decide(frame_b)
    assert np.array_equal(policy._frames.array(), np.stack([frame_b, frame_b]))


def test_factory_needs_a_usable_checkpoint(tmp_path):
    with pytest.raises(CheckpointError, match='checkpoint=PATH'):
        make_controller()
    with pytest.raises(CheckpointError, match='does not exist'):
        make_controller(checkpoint=str(tmp_path / 'missing.pt'))


def test_a_policy_trained_with_state_marks_marks_every_frame_as_training_did(tmp_path):
    paths = {}
    for marks in (True, False):
        config = DqnConfig(replay_capacity=1_000, learner='sync', state_marks=marks)
        session = TrainingSession(config, tmp_path / str(marks), tensorboard=False)
        paths[marks] = session.save()
        session.close()
    assert not GreedyPolicy.from_checkpoint(paths[False]).needs_measurement
    controller = make_controller(checkpoint=str(paths[True]))
    policy = controller.policy
    assert policy.needs_measurement
    with pytest.raises(ValueError, match='state_marks'):
        policy.decide(np.zeros((84, 84), np.uint8))
    reference = StateMarks(PAPER_ACTIONS, 84)
    rng = np.random.default_rng(5)
    measurements = [SimpleNamespace(seen=True, error_px=-120.0),
                    SimpleNamespace(seen=False, error_px=float('nan')),
                    SimpleNamespace(seen=True, error_px=10.0)]
    controller.reset()
    previous = None
    for measurement in measurements:
        frame = rng.integers(100, 256, (84, 84), dtype=np.uint8)
        command = controller.act(SimpleNamespace(state=frame, measurement=measurement))
        marked = reference.mark(frame, measurement, previous)
        with torch.no_grad():
            previous = int(policy.network(torch.from_numpy(marked)[None, None])[0].argmax())
        assert command == (PAPER_ACTIONS[previous].linear_x, PAPER_ACTIONS[previous].angular_z)
