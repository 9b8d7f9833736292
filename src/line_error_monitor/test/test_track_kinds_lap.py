"""The procedural track kinds and the randomized world can be driven: VNS laps them."""

from fwmr_sim.simulation import domain_randomization, SimConfig
from fwmr_sim.track_specs import resolve_track
from line_camera.vns import VnsController
from line_error_monitor.task import LineFollowingTask
import pytest

MAX_STEPS = 2500


def vns_lap(spec: str, sim_config: SimConfig, seed: int = 0):
    """Drive VNS from the start pose until one lap or MAX_STEPS; return the ground truth."""
    with LineFollowingTask(resolve_track(spec), sim_config) as task:
        controller = VnsController()
        observation = task.reset(seed=seed)
        for _ in range(MAX_STEPS):
            if observation.ground_truth.laps >= 1:
                break
            observation = task.step(*controller.act(observation))
        return observation.ground_truth


# acute:N is the lost-line case (a 135-155 deg corner): there VNS laps by its search.
@pytest.mark.parametrize('spec', ['zigzag:0', 'reversed:hairpin:0', 'schain:1', 'straights:0',
                                  'acute:0', 'reversed:acute:1'])
def test_vns_laps_each_procedural_kind(spec):
    assert vns_lap(spec, SimConfig()).laps == 1


def test_vns_laps_the_default_track_in_the_training_world():
    ground_truth = vns_lap('default', SimConfig(**domain_randomization('fast')), seed=3)
    assert ground_truth.laps == 1
