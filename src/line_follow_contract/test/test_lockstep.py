"""The lockstep controller base, in-process over real DDS: one answer per frame, stalls, stop."""

from dataclasses import dataclass
import time

from geometry_msgs.msg import Twist
from line_follow_contract.lockstep import LockstepController, LockstepSettings, PendingFrames
from line_follow_contract.settings import parameter_table
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger


@dataclass(frozen=True)
class EchoSettings(LockstepSettings):
    """The base's settings alone."""


class EchoController(LockstepController):
    """Answers frame stamp N with linear_x = N; counts the resets it is told of."""

    def __init__(self, **kwargs):
        super().__init__('echo_controller', EchoSettings, **kwargs)
        self.resets = 0

    def on_frame(self, stamp_ns: int) -> None:
        if self.accept_frame(stamp_ns):
            self.publish_command(float(stamp_ns), 0.0)

    def on_reset(self) -> None:
        self.resets += 1


class Loop:
    """The controller and a peer that plays the simulator: /cmd_vel in, a reset service."""

    def __init__(self, context, stall_timeout: float, with_service: bool = True):
        self.controller = EchoController(context=context, parameter_overrides=[
            Parameter('stall_timeout', value=stall_timeout)])
        self.peer = rclpy.create_node('simulator_peer', context=context)
        self.commands, self.reset_calls = [], []
        self.peer.create_subscription(Twist, '/cmd_vel', self.commands.append, 10)
        if with_service:
            self.peer.create_service(Trigger, '/fwmr_sim/reset', self._reset)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.controller)
        self.executor.add_node(self.peer)
        self.spin_until(lambda: self.peer.count_publishers('/cmd_vel') > 0, 'cmd_vel matched')

    def _reset(self, request, response):
        self.reset_calls.append(time.monotonic())
        response.success = True
        return response

    def spin_until(self, condition, what: str, timeout: float = 10.0) -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            assert time.monotonic() < deadline, f'timed out waiting for {what}'
            self.executor.spin_once(timeout_sec=0.02)

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)

    def close(self) -> None:
        self.executor.shutdown()
        self.controller.destroy_node()
        self.peer.destroy_node()


# Margins of several tenths of a second around each stall: a busy CI machine can hold a
# spin that long.
STALL_TIMEOUT_S = 1.0


@pytest.fixture
def loop(context):
    running = Loop(context, stall_timeout=STALL_TIMEOUT_S)
    yield running
    running.close()


def test_the_settings_are_the_stall_timeout_and_the_reset_service():
    assert list(parameter_table(EchoSettings)) == ['stall_timeout', 'reset_service']


def test_each_new_stamp_is_answered_once(loop):
    for stamp in (1, 1, 2, 2, 2, 3):
        loop.controller.on_frame(stamp)
    loop.spin_until(lambda: len(loop.commands) == 3, 'three commands')
    loop.spin_for(0.1)
    assert [twist.linear.x for twist in loop.commands] == [1.0, 2.0, 3.0]
    assert loop.controller.commands_sent == 3
    assert loop.controller.last_stamp_ns == 3


def test_a_stall_calls_the_reset_service_once_and_rearms_on_its_answer(loop):
    loop.controller.on_frame(1)
    started = time.monotonic()
    loop.spin_until(lambda: loop.reset_calls, 'a reset after the stall')
    assert loop.reset_calls[0] - started >= 0.9 * STALL_TIMEOUT_S
    assert loop.controller.resets == 1
    assert loop.controller.last_stamp_ns is None  # the same stamp is new again
    loop.spin_for(0.5 * STALL_TIMEOUT_S)
    assert len(loop.reset_calls) == 1
    loop.controller.on_frame(1)
    loop.spin_until(lambda: len(loop.commands) == 2, 'the answer after the reset')
    loop.spin_until(lambda: len(loop.reset_calls) == 2, 'the next stall')
    assert len(loop.commands) == 2  # a stall never re-sends a command


def test_frames_keep_a_stall_away(loop):
    for stamp in range(1, 9):
        loop.controller.on_frame(stamp)
        loop.spin_for(0.1)
    assert loop.reset_calls == [] and loop.controller.resets == 0


def test_without_the_reset_service_a_stall_waits(context):
    lonely = Loop(context, stall_timeout=0.2, with_service=False)
    try:
        lonely.spin_for(0.8)
        assert lonely.controller.resets == 0
    finally:
        lonely.close()


def test_a_zero_stall_timeout_never_resets(context):
    patient = Loop(context, stall_timeout=0.0)
    try:
        patient.spin_until(lambda: patient.controller.reset_client.service_is_ready(), 'service')
        patient.spin_for(0.5)
        assert patient.reset_calls == []
    finally:
        patient.close()


def test_stop_sends_a_zero_twist(loop):
    loop.controller.on_frame(5)
    loop.spin_until(lambda: len(loop.commands) == 1, 'a command')
    loop.controller.publish_stop()
    loop.spin_until(lambda: len(loop.commands) == 2, 'the zero Twist')
    assert (loop.commands[-1].linear.x, loop.commands[-1].angular.z) == (0.0, 0.0)


def test_pending_frames_keep_parts_by_stamp_and_forget_the_oldest_and_the_answered():
    pending = PendingFrames(dict, limit=3)
    pending.parts(10)['state'] = 'a'
    assert pending.parts(10) == {'state': 'a'}
    for stamp in (20, 30, 40):
        pending.parts(stamp)['state'] = stamp
    assert len(pending) == 3 and pending.parts(10) == {}  # 10 was the oldest: dropped
    pending.drop(10)
    assert pending.take(30) == {'state': 30}
    assert len(pending) == 1 and pending.parts(40) == {'state': 40}  # 20 went with 30
    pending.drop(99)  # a stamp not kept: nothing to forget
    assert len(pending) == 1
