"""
The greedy policy of a checkpoint, and the ``dqn`` controller of the evaluation plugin group.

The checkpoint is self-contained: it names its actions (so a policy trained on the ``wide``
set drives with it), its frame stack depth and whether its states carry marks
(``state_marks``: the policy then needs each frame's line measurement as well). Loading uses
``torch.load(weights_only=True)`` only (through ``dqn_agent.checkpoint``).
"""

import os
from typing import Any

from line_follow_contract.actions import Action
import numpy as np
import torch

from .calibration import AUTO, choose_acting_numerics
from .checkpoint import CheckpointError, load_checkpoint
from .network import QNetwork
from .replay import FrameStack
from .state_marks import StateMarks


class GreedyPolicy:
    """
    Argmax of the Q-network over the last ``frame_stack`` frames of the episode.

    With ``marks`` (a checkpoint trained with ``state_marks``) every frame is marked with the
    previous action and the side of a lost line before it is stacked, as in training.
    """

    def __init__(self, network: QNetwork, commands: list[tuple[float, float]],
                 names: list[str], marks: StateMarks | None = None) -> None:
        self.network = network.eval()
        self.commands = commands
        self.names = names
        self.marks = marks
        self._frames = FrameStack(network.in_channels)
        self._started = False
        self._last_action: int | None = None

    @property
    def needs_measurement(self) -> bool:
        """Tell whether ``decide`` needs the line measurement of each frame (state marks)."""
        return self.marks is not None

    @classmethod
    def from_checkpoint(cls, path: str | os.PathLike, device: str = 'cpu',
                        numerics: str = AUTO) -> 'GreedyPolicy':
        """
        Load the acting network of a checkpoint (raises CheckpointError).

        ``numerics`` is the setting of ``dqn_agent.calibration``: by default the acting
        numerics timed fastest on this machine.
        """
        payload = load_checkpoint(path)
        network_info = payload['network']
        network = QNetwork(int(network_info['in_channels']), int(network_info['n_actions']),
                           int(network_info['size']))
        try:
            network.load_state_dict(payload['agent']['online'])
            commands = [(float(linear), float(angular))
                        for _, linear, angular in payload['actions']]
            names = [str(action[0]) for action in payload['actions']]
        except (KeyError, TypeError, ValueError, RuntimeError) as error:
            raise CheckpointError(f'checkpoint {path} has unusable weights or actions: '
                                  f'{error}') from None
        marks = None
        config = payload['config']
        if isinstance(config, dict) and config.get('state_marks', False) is True:
            marks = StateMarks([Action(name, *command) for name, command in zip(names, commands)],
                               network.size)
        choice = choose_acting_numerics(numerics, network.in_channels, network.n_actions,
                                        torch.device(device))
        return cls(network.to(device).set_numerics(choice.numerics), commands, names, marks)

    def reset(self) -> None:
        """Forget the frames of the previous episode."""
        self._started = False
        self._last_action = None
        if self.marks is not None:
            self.marks.reset()

    def decide(self, state: np.ndarray, measurement: Any = None) -> int:
        """
        Return the greedy action index for the next uint8 square frame of the episode.

        ``measurement`` (``seen``, ``error_px``: a LineMeasurement) is the frame's; it is
        needed when the policy draws state marks (``needs_measurement``) and unused otherwise.
        """
        state = np.asarray(state, dtype=np.uint8)
        if self.marks is not None:
            if measurement is None:
                raise ValueError('this policy was trained with state_marks: it needs the line '
                                 'measurement of every frame')
            state = self.marks.mark(state, measurement, self._last_action)
        stack = self._frames.push(state) if self._started else self._frames.reset(state)
        self._started = True
        parameter = next(self.network.parameters())
        tensor = torch.from_numpy(stack)[None].to(parameter.device)
        with torch.no_grad(), self.network.numerics.autocast(parameter.device):
            self._last_action = int(self.network(tensor)[0].argmax())
        return self._last_action

    def command(self, state: np.ndarray, measurement: Any = None) -> tuple[float, float]:
        """Return ``(linear_x, angular_z)`` of the greedy action for the next frame."""
        return self.commands[self.decide(state, measurement)]


class DqnController:
    """The evaluation plugin protocol over a GreedyPolicy: ``reset()``, ``act(observation)``."""

    def __init__(self, policy: GreedyPolicy) -> None:
        self.policy = policy
        # The evaluation makes the state images this size (the network's input).
        self.state_size = policy.network.size

    def reset(self) -> None:
        """Start a new episode."""
        self.policy.reset()

    def act(self, observation: Any) -> tuple[float, float]:
        """Return ``(linear_x, angular_z)`` for an Observation (``.state``, ``.measurement``)."""
        measurement = observation.measurement if self.policy.needs_measurement else None
        return self.policy.command(observation.state, measurement)


def make_controller(checkpoint: str = '', device: str = 'cpu',
                    torch_threads: str = '1') -> DqnController:
    """Build the ``dqn`` evaluation controller (options are strings, as the report passes)."""
    if not checkpoint:
        raise CheckpointError('the dqn controller needs checkpoint=PATH')
    torch.set_num_threads(int(torch_threads))
    return DqnController(GreedyPolicy.from_checkpoint(checkpoint, device=device))
