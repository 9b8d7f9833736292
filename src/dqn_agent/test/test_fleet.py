"""The fleet: robots decided for together, leaving and rejoining, the stop when too few left."""

from types import SimpleNamespace

from dqn_agent.config import DqnConfig
from dqn_agent.fleet import Fleet
from dqn_agent.training import TrainingSession
import numpy as np
import pytest

SEEN = SimpleNamespace(seen=True, error_px=0.0, centroid_error_px=0.0)


class Robot:
    """A fleet member that records what the fleet told it."""

    def __init__(self, robot: int):
        self.robot = robot
        self.label = f'/robot_{robot}'
        self.in_flight = False
        self.commands = 0
        self.episodes = 0

    def begin_episode(self) -> None:
        self.in_flight = False
        self.episodes += 1

    def publish_command(self, linear_x: float, angular_z: float) -> None:
        self.commands += 1

    def forget_last_frame(self) -> None:
        self.forgot = True


@pytest.fixture
def session(tmp_path):
    config = DqnConfig(robots=3, learner='sync', replay_capacity=300, learning_starts=10**6,
                       eval_interval=0, total_steps=6)
    with_session = TrainingSession(config, tmp_path / 'run', tensorboard=False)
    yield with_session
    with_session.close()


def state(value: int) -> np.ndarray:
    """Return a state image of one value."""
    return np.full((84, 84), value, dtype=np.uint8)


def fleet_of_three(session, **options) -> tuple:
    """Return a fleet of three robots and the robots, each having sent its first frame."""
    fleet = Fleet(session, **options)
    robots = [Robot(index) for index in range(3)]
    for robot in robots:
        fleet.join(robot)
    for robot in robots:
        fleet.offer(robot, state(robot.robot), SEEN, None)
    return fleet, robots


def test_robots_in_flight_are_waited_for_then_decided_together(session):
    fleet, robots = fleet_of_three(session, batch_wait_s=60.0)
    # Nobody was in flight for robot 0's first frame: decided at once; the others wait for it.
    assert [robot.commands for robot in robots] == [1, 0, 0]
    assert 0.0 < fleet.wait_timeout(0.1) <= 0.1
    fleet.offer(robots[0], state(10), SEEN, None)
    assert [robot.commands for robot in robots] == [2, 1, 1] and session.steps == 1
    fleet.offer(robots[0], state(20), SEEN, None)
    fleet.offer(robots[1], state(21), SEEN, None)
    assert [robot.commands for robot in robots] == [2, 1, 1] and session.steps == 1
    fleet.offer(robots[2], state(22), SEEN, None)
    assert [robot.commands for robot in robots] == [3, 2, 2] and session.steps == 4


def test_with_no_batch_wait_each_frame_is_decided_as_it_comes(session):
    fleet, robots = fleet_of_three(session, batch_wait_s=0.0)
    # Each robot was commanded at once, though the ones before it were still on their way.
    assert [robot.commands for robot in robots] == [1, 1, 1]
    assert fleet.wait_timeout(0.1) == 0.1
    fleet.offer(robots[1], state(11), SEEN, None)
    assert [robot.commands for robot in robots] == [1, 2, 1] and session.steps == 1
    fleet.offer(robots[0], state(10), SEEN, None)
    assert [robot.commands for robot in robots] == [2, 2, 1] and session.steps == 2


def test_a_robot_that_leaves_is_not_waited_for_and_too_few_stop_the_run(session):
    fleet, robots = fleet_of_three(session, min_robots=2, batch_wait_s=60.0)
    fleet.decide()
    assert [robot.commands for robot in robots] == [1, 1, 1]
    fleet.offer(robots[0], state(10), SEEN, None)
    fleet.offer(robots[1], state(11), SEEN, None)
    assert session.steps == 0
    fleet.leave(robots[2], 'its simulator died')
    fleet.handle_departures()
    assert fleet.take_notices() == ['/robot_2 left the fleet: its simulator died; 2 of 3 left']
    # Its cut-off episode is not a transition; the two others were decided without it.
    assert not session.robot_in_episode(2) and session.steps == 2
    assert [robot.commands for robot in robots] == [2, 2, 1]
    fleet.offer(robots[2], state(12), SEEN, None)  # a frame of a robot that left: ignored
    assert session.steps == 2 and fleet.stop_reason is None and robots[2].forgot
    fleet.rejoin(robots[2])  # its graph answers again: a new episode
    assert fleet.active == robots and robots[2].episodes == 1
    assert fleet.take_notices() == ['/robot_2 rejoined the fleet; 3 of 3 robots']
    fleet.leave(robots[2], 'its simulator died again')
    fleet.handle_departures()
    assert fleet.take_notices() == [
        '/robot_2 left the fleet: its simulator died again; 2 of 3 left']
    fleet.leave(robots[1], 'no new frame')
    fleet.handle_departures()
    assert fleet.stop_reason == ('/robot_1 left the fleet: no new frame; fewer than '
                                 'min_robots=2 robots left') and fleet.exit_code == 1


def test_the_fleet_stops_at_total_steps_without_a_step_more(session):
    fleet = Fleet(session, batch_wait_s=0.0)
    robots = [Robot(index) for index in range(3)]
    for robot in robots:
        fleet.join(robot)
    for value in range(4):
        for robot in robots:
            fleet.offer(robot, state(value), SEEN, None)
        fleet.decide_when_due()
    assert session.steps == 6 and session.done
    assert fleet.stop_reason == 'trained 6 steps' and fleet.exit_code == 0
