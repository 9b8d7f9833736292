"""
When and where the DQN updates run: the interface DqnAgent talks to, and two schedules.

``SyncSchedule`` runs each due update at once on the acting network (bit-for-bit repeatable);
``ThreadSchedule`` runs them in a background thread on a learning network of its own and
copies the weights into the acting network after every update, under a lock. The third,
``learner_process.ProcessSchedule``, runs them in a learner process. Acting never waits for an
overlapped update unless the learner falls more than ``MAX_UPDATE_BACKLOG`` updates behind,
which keeps the replay ratio exact.
"""

import abc
import sys
import threading

import torch

from .learner import AgentStats, Learner
from .network import QNetwork

MAX_UPDATE_BACKLOG = 2
# The acting thread must get the GIL back quickly from the learner thread: the default 5 ms
# switch interval would add up to 5 ms to a lockstep round trip of about 6 ms.
LEARNER_SWITCH_INTERVAL_S = 0.0005


class LearnerError(RuntimeError):
    """The learner thread or process failed or ended; the acting side keeps what it has."""


def copy_weights(source: QNetwork, destination_parameters, lock) -> None:
    """Copy ``source``'s parameters into ``destination_parameters`` under ``lock``."""
    with lock, torch.no_grad():
        for destination, parameter in zip(destination_parameters, source.parameters()):
            destination.copy_(parameter)


class LearnerSchedule(abc.ABC):
    """
    What DqnAgent needs of an update schedule, whichever thread or process runs the updates.

    ``lost`` is None, or (a learner process that is gone) how it ended and what of its state
    is lost.
    """

    lost: str | None = None

    @property
    @abc.abstractmethod
    def stats(self) -> AgentStats:
        """Return the loss and mean Q of the last finished update, and the update count."""

    @abc.abstractmethod
    def request(self) -> None:
        """Ask for one update: it runs now or beside acting, within the backlog."""

    @abc.abstractmethod
    def update_now(self) -> None:
        """Run one update and return when it is done and its weights act."""

    def drain(self) -> None:
        """Wait until every requested update is done (before reading or saving weights)."""

    @abc.abstractmethod
    def learner_state(self) -> dict:
        """Return the learning side of a checkpoint (``Learner.state_dict``)."""

    @abc.abstractmethod
    def load_learner_state(self, state: dict) -> None:
        """Restore ``learner_state``'s result; the acting network gets its weights."""

    def close(self) -> None:
        """Stop whatever runs the updates."""


class SyncSchedule(LearnerSchedule):
    """Run each due update at once, on the acting network itself."""

    def __init__(self, learner: Learner) -> None:
        self.learner = learner

    @property
    def stats(self) -> AgentStats:
        """Return the learner's figures."""
        return self.learner.stats

    def request(self) -> None:
        """Update now."""
        self.learner.update()

    def update_now(self) -> None:
        """Update now."""
        self.learner.update()

    def learner_state(self) -> dict:
        """Return the learner's state."""
        return self.learner.state_dict()

    def load_learner_state(self, state: dict) -> None:
        """Restore the learner, whose network is the acting one."""
        self.learner.load_state_dict(state)


class ThreadSchedule(LearnerSchedule):
    """
    Run due updates in a background thread and publish the weights to the acting net.

    A failed thread leaves the learner's state in this process: nothing is ``lost``.
    """

    def __init__(self, learner: Learner, acting_net: QNetwork, acting_lock: threading.Lock,
                 torch_threads: int) -> None:
        self.learner = learner
        self.acting_net = acting_net
        self.acting_lock = acting_lock
        self.torch_threads = torch_threads
        self.condition = threading.Condition()
        self.requested = 0
        self.finished = 0
        self.stopping = False
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, name='dqn-learner', daemon=True)
        sys.setswitchinterval(LEARNER_SWITCH_INTERVAL_S)
        self.thread.start()

    def _run(self) -> None:
        torch.set_num_threads(self.torch_threads)
        try:
            while True:
                with self.condition:
                    self.condition.wait_for(
                        lambda: self.stopping or self.finished < self.requested)
                    if self.stopping:
                        return
                self.learner.update()
                copy_weights(self.learner.net, self.acting_net.parameters(), self.acting_lock)
                with self.condition:
                    self.finished += 1
                    self.condition.notify_all()
        except BaseException as error:  # noqa: B902 - re-raised in the acting thread
            with self.condition:
                self.error = error
                self.condition.notify_all()

    def _wait(self, backlog: int) -> None:
        with self.condition:
            self.condition.wait_for(
                lambda: self.error is not None or self.requested - self.finished <= backlog)
            if self.error is not None:
                raise LearnerError(f'the learner thread failed: {self.error}') from self.error

    def request(self) -> None:
        """Hand one update to the thread; wait while it is MAX_UPDATE_BACKLOG behind."""
        with self.condition:
            self.requested += 1
            self.condition.notify_all()
        self._wait(MAX_UPDATE_BACKLOG)

    def drain(self) -> None:
        """Wait until every requested update is done (before reading or saving weights)."""
        self._wait(0)

    @property
    def stats(self) -> AgentStats:
        """Return the learner's figures."""
        return self.learner.stats

    def update_now(self) -> None:
        """Finish the pending updates, then run one in this thread."""
        self.drain()
        self.learner.update()
        copy_weights(self.learner.net, self.acting_net.parameters(), self.acting_lock)

    def learner_state(self) -> dict:
        """Return the learner's state once its pending updates are done."""
        # A failed learner thread leaves its networks and optimizer here: save them as they are.
        if self.error is None:
            self.drain()
        return self.learner.state_dict()

    def load_learner_state(self, state: dict) -> None:
        """Restore the learner and copy its weights into the acting network."""
        self.drain()
        self.learner.load_state_dict(state)
        copy_weights(self.learner.net, self.acting_net.parameters(), self.acting_lock)

    def close(self) -> None:
        """Stop the thread."""
        with self.condition:
            self.stopping = True
            self.condition.notify_all()
        self.thread.join()
