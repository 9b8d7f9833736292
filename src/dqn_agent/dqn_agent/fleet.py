"""
The robots one ``train`` steps, one learner for all: batched acting and leaving the fleet.

Each robot's end of the lockstep loop (``dqn_agent.train_node.DqnTrainNode``, one per
namespace) pairs its frames and hands each to :meth:`Fleet.offer`. The fleet decides for every
robot whose frame is waiting with one ``TrainingSession.on_frames`` call (one Q-network
forward pass). With ``batch_wait_s`` 0 (the default) that is each frame as it comes: no robot
waits for another (on 2 vCPUs the faster). Above 0 it waits until no robot it commanded is
still on its way, or ``batch_wait_s`` after the first waiting frame (a robot that stopped
answering holds the others up no longer), so that one pass decides for them all. A
robot whose simulator or camera died or that stopped answering leaves with one line naming
it; its unfinished episode is cut off, not stored as terminal. The run stops when fewer than
``min_robots`` (at least one) are left. A robot that left and sends a frame again (its graph
restarted under the same namespace, or answers again) rejoins with a new episode. No rclpy
here: members are duck-typed.
"""

import time
from typing import Any, Callable, Optional

from .training import RobotFrame, TrainingSession

# How long frames wait for the rest of the batch (s) by default. Not at all: two robots on 2
# vCPUs trained 5-27% faster deciding each frame at once than waiting up to 20 ms for the
# other (five pairs of runs, docs/benchmarks.md, 2026-12-24 (sixth)).
BATCH_WAIT_S = 0.0


class Fleet:
    """
    The robots of one trainer and the session they train.

    A member has ``robot`` (its index), ``label`` (its namespace), ``in_flight`` (a command of
    it is on its way), ``begin_episode()``, ``publish_command(linear_x, angular_z)`` and
    ``forget_last_frame()`` (called when it leaves: a restarted simulator's stamps start
    again).
    """

    def __init__(self, session: Optional[TrainingSession], min_robots: int = 1,
                 batch_wait_s: float = BATCH_WAIT_S,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.session = session
        self.min_robots = max(min_robots, 1)
        self.members: list = []
        self.active: list = []
        self._batch_wait_s = batch_wait_s
        self._clock = clock
        self._waiting: dict[int, RobotFrame] = {}
        self._first_wait: Optional[float] = None
        self._departures: list[tuple[Any, str]] = []
        self.notices: list[str] = []
        self.stop_reason: Optional[str] = None
        self.exit_code = 0

    def join(self, member: Any) -> None:
        """Add a robot (in the order of their indices); it reaches the fleet as ``fleet``."""
        member.fleet = self
        self.members.append(member)
        self.active.append(member)

    def offer(self, member: Any, state: Any, measurement: Any, ground_truth: Any) -> None:
        """Take a robot's paired frame; decide now if no other commanded robot is due."""
        if member not in self.active or self.stop_reason is not None:
            return
        member.in_flight = False
        if self._first_wait is None:
            self._first_wait = self._clock()
        self._waiting[member.robot] = RobotFrame(member.robot, state, measurement, ground_truth)
        if not self._batch_wait_s or not any(other.in_flight for other in self.active):
            self.decide()

    def wait_timeout(self, longest: float) -> float:
        """Return how long the spin loop may wait for an event (less while frames wait)."""
        if self._first_wait is None:
            return longest
        return min(longest, max(self._first_wait + self._batch_wait_s - self._clock(), 0.0))

    def decide_when_due(self) -> None:
        """Decide for the waiting frames once they have waited ``batch_wait_s``."""
        if self._first_wait is not None and self.wait_timeout(1.0) <= 0.0:
            self.decide()

    def decide(self) -> None:
        """Decide for every waiting frame with one pass; command, reset or stop each robot."""
        frames = [self._waiting[robot] for robot in sorted(self._waiting)]
        self._waiting.clear()
        self._first_wait = None
        if self.stop_reason is not None or not frames:
            return
        session = self.session
        decisions = [None] * len(frames) if session.done else session.on_frames(frames)
        for frame, decision in zip(frames, decisions):
            member = self.members[frame.robot]
            if decision is None:
                continue  # total_steps reached before this robot's turn
            if decision.episode_over:
                if not session.done:
                    member.begin_episode()
            else:
                member.in_flight = True
                member.publish_command(decision.linear_x, decision.angular_z)
        if session.done:
            self.stop(f'trained {session.steps} steps')

    def leave(self, member: Any, reason: str) -> None:
        """Note that a robot leaves, from any thread (:meth:`handle_departures` acts on it)."""
        self._departures.append((member, reason))

    def handle_departures(self) -> None:
        """Cut off the episodes of robots that left; stop when too few are left."""
        while self._departures:
            member, reason = self._departures.pop(0)
            if member not in self.active:
                continue
            if len(self.members) == 1:
                self.stop(reason, 1)  # one robot: its graph failing ends the run, as always
                return
            self.active.remove(member)
            self._waiting.pop(member.robot, None)
            member.forget_last_frame()
            self.session.abort_episode(f'{member.label} left the fleet', member.robot)
            line = f'{member.label} left the fleet: {reason}'
            self.notices.append(f'{line}; {len(self.active)} of {len(self.members)} left')
            if len(self.active) < self.min_robots:
                self.stop(f'{line}; fewer than min_robots={self.min_robots} robots left', 1)
                return
            if self._waiting and not any(other.in_flight for other in self.active):
                self.decide()

    def rejoin(self, member: Any) -> None:
        """Take back a robot that left and sent a frame again; it begins a new episode."""
        if member in self.active or self.stop_reason is not None:
            return
        self.active.append(member)
        self.active.sort(key=lambda other: other.robot)
        self.notices.append(f'{member.label} rejoined the fleet; {len(self.active)} of '
                            f'{len(self.members)} robots')
        member.begin_episode()

    def take_notices(self) -> list[str]:
        """Return (and forget) the lines for the user: robots that left."""
        notices, self.notices = self.notices, []
        return notices

    def stop(self, reason: str, exit_code: int = 0) -> None:
        """Make the spin loop end (first reason wins)."""
        if self.stop_reason is None:
            self.stop_reason = reason
            self.exit_code = exit_code
