"""
Checkpoints: atomic saves, and loads that only ever use ``torch.load(weights_only=True)``.

A checkpoint is a dict of plain values and tensors (no pickled classes, no numpy arrays):

* ``format`` / ``format_version``: identify the file; a different version is refused.
* ``config``: the DqnConfig as ROS parameters; ``actions``: ``[name, linear_x, angular_z]``
  of each network output; ``network``: ``in_channels``, ``n_actions``, input ``size``.
* ``agent``: ``DqnAgent.get_state()`` (weights, target, optimizer, counters, RNGs, and the
  replay memory when it was saved with it); ``session``: the trainer's own counters.
"""

import glob
import os
from pathlib import Path
import tempfile
from typing import Any, Sequence

import torch

from .network import QNetwork

FORMAT = 'dqn_agent.checkpoint'
FORMAT_VERSION = 1
TEMPORARY_SUFFIX = '.tmp'
# The network a checkpoint may describe: frame_stack's range, a few actions, an input no larger
# than line_camera's largest state (a bigger one would only cost memory to refuse).
NETWORK_LIMITS = {'in_channels': (1, 16), 'n_actions': (1, 64), 'size': (8, 1024)}
# The largest speeds any fwmr_sim accepts (its max_linear_speed and max_angular_speed ranges):
# an action beyond them, or NaN, is no command a trained policy may send.
MAX_LINEAR_X = 2.0
MAX_ANGULAR_Z = 10.0


class CheckpointError(RuntimeError):
    """A checkpoint is missing, unreadable, of another format, or does not fit."""


class CheckpointWriteError(CheckpointError):
    """A checkpoint could not be written; the previous one at that path is untouched."""

    def __init__(self, path: Path, error: BaseException):
        super().__init__(
            f'cannot write checkpoint {path}: {error}. The previous checkpoint there (if any) '
            f'is intact; free disk space or fix the permissions of {path.parent}, then '
            'continue with --resume')


def save_checkpoint(path: str | os.PathLike, payload: dict[str, Any]) -> Path:
    """
    Write ``payload`` to ``path`` atomically.

    The data goes to a temporary file in the same directory, is flushed and fsynced, then
    renamed over ``path``: a crash leaves either the old file or the new one, never half of
    one.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        handle = tempfile.NamedTemporaryFile(dir=path.parent, prefix=f'.{path.name}.',
                                             suffix=TEMPORARY_SUFFIX, delete=False)
    except OSError as error:
        raise CheckpointWriteError(path, error) from None
    try:
        with handle:
            torch.save({'format': FORMAT, 'format_version': FORMAT_VERSION, **payload}, handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(handle.name, path)
    except BaseException as error:
        Path(handle.name).unlink(missing_ok=True)
        # torch reports a failed write (full disk, file size limit) as a RuntimeError
        if isinstance(error, (OSError, RuntimeError)):
            raise CheckpointWriteError(path, error) from None
        raise
    directory = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(directory)
    finally:
        os.close(directory)
    return path


def remove_stale_temporaries(path: str | os.PathLike) -> list[Path]:
    """
    Remove the temporary files that writes of ``path`` left behind; return them.

    A save killed by SIGKILL (or a power cut) before its rename leaves its temporary file:
    call this where no other process writes that checkpoint, e.g. when a run starts.
    """
    path = Path(path)
    stale = list(path.parent.glob(f'.{glob.escape(path.name)}.*{TEMPORARY_SUFFIX}'))
    for leftover in stale:
        leftover.unlink(missing_ok=True)
    return stale


def load_checkpoint(path: str | os.PathLike) -> dict[str, Any]:
    """Read and check a checkpoint; raise CheckpointError with the reason if it is unusable."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f'checkpoint {path} does not exist')
    try:
        payload = torch.load(path, map_location='cpu', weights_only=True)
    except Exception as error:  # noqa: B902 - torch raises many types for a bad file
        raise CheckpointError(f'checkpoint {path} cannot be read (truncated, corrupt or not a '
                              f'checkpoint): {type(error).__name__}: {error}') from None
    if not isinstance(payload, dict) or payload.get('format') != FORMAT:
        raise CheckpointError(f'{path} is not a dqn_agent checkpoint')
    if payload.get('format_version') != FORMAT_VERSION:
        raise CheckpointError(f'checkpoint {path} has format version '
                              f'{payload.get("format_version")}, this dqn_agent reads version '
                              f'{FORMAT_VERSION}')
    for key in ('config', 'actions', 'network', 'agent'):
        if key not in payload:
            raise CheckpointError(f'checkpoint {path} lacks its {key!r} entry')
    _check_weights(path, payload)
    return payload


def _check_weights(path: Path, payload: dict[str, Any]) -> None:
    """Refuse weights that do not fit the network the checkpoint says it holds."""
    network, agent = payload['network'], payload['agent']
    if not isinstance(network, dict) or not isinstance(agent, dict):
        raise CheckpointError(f'checkpoint {path} has no usable network description or agent')
    try:
        shape = [int(network[key]) for key in NETWORK_LIMITS]
    except (KeyError, TypeError, ValueError) as error:
        raise CheckpointError(f'checkpoint {path} has no usable network description: '
                              f'{error}') from None
    for (key, (low, high)), value in zip(NETWORK_LIMITS.items(), shape):
        if not low <= value <= high:
            raise CheckpointError(f'checkpoint {path} describes a network with {key} {value} '
                                  f'(possible: {low}..{high})')
    try:
        expected = QNetwork(*shape).state_dict()
    except RuntimeError as error:
        raise CheckpointError(f'checkpoint {path} describes an impossible network: '
                              f'{error}') from None
    weights = agent.get('online')
    if not isinstance(weights, dict) or not all(
            isinstance(tensor, torch.Tensor) for tensor in weights.values()):
        raise CheckpointError(f'checkpoint {path} holds no weights (a dict of tensors)')
    shapes = {name: tuple(tensor.shape) for name, tensor in weights.items()}
    wanted = {name: tuple(tensor.shape) for name, tensor in expected.items()}
    if shapes != wanted:
        raise CheckpointError(f'checkpoint {path} holds weights of another network '
                              f'({len(shapes)} tensors) than the one it describes')
    _check_actions(path, payload['actions'], shape[1])


def _check_actions(path: Path, actions: Any, n_actions: int) -> None:
    """Refuse actions that are not ``[name, linear_x, angular_z]`` a robot may be sent."""
    if not isinstance(actions, list):
        raise CheckpointError(f'checkpoint {path} has no action list')
    if len(actions) != n_actions:
        raise CheckpointError(f'checkpoint {path} names {len(actions)} actions for a network '
                              f'with {n_actions} outputs')
    for action in actions:
        if not (isinstance(action, list) and len(action) == 3 and isinstance(action[0], str)
                and all(type(value) in (int, float) for value in action[1:])):
            raise CheckpointError(f'checkpoint {path} has an action that is not '
                                  '[name, linear_x, angular_z]')
        name, linear_x, angular_z = action
        if not (abs(linear_x) <= MAX_LINEAR_X and abs(angular_z) <= MAX_ANGULAR_Z):
            raise CheckpointError(
                f'checkpoint {path}: action {name[:40]!r} drives at {linear_x:.6g} m/s, '
                f'{angular_z:.6g} rad/s; a robot may be sent at most {MAX_LINEAR_X:g} m/s '
                f'and {MAX_ANGULAR_Z:g} rad/s')


def check_compatible(payload: dict[str, Any], path: str | os.PathLike,
                     action_names: Sequence[str], frame_stack: int) -> None:
    """Raise CheckpointError unless the checkpoint has these actions and this frame stack."""
    saved_names = [action[0] for action in payload['actions']]
    if saved_names != list(action_names):
        raise CheckpointError(f'checkpoint {path} was trained with actions {saved_names}, not '
                              f'{list(action_names)}')
    if int(payload['network']['in_channels']) != frame_stack:
        raise CheckpointError(f'checkpoint {path} was trained with frame_stack '
                              f'{payload["network"]["in_channels"]}, not {frame_stack}')
