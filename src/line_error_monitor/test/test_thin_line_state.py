"""The DQN state keeps the thinnest suite line where the camera sees it smallest (PyBullet)."""

from fwmr_sim.simulation import FwmrSimulation, SimConfig
from fwmr_sim.track import Track
from line_camera.perception import preprocess_state, to_gray
import numpy as np
import pytest

THINNEST_LINE_M = 0.012
# The fraction of the frame's line-to-floor contrast the 84 x 84 state must keep at its worst
# sub-pixel phase (measured: 69 % across the view's far edge, 92 % along it).
MIN_KEPT_CONTRAST = 0.6


@pytest.fixture(scope='module')
def simulation():
    # A 4 x 1.5 m rectangle: the robot looks along its bottom side or across its right side.
    track = Track('thin', np.array([(-2.0, 0.0), (2.0, 0.0), (2.0, 1.5), (-2.0, 1.5)]),
                  line_width=THINNEST_LINE_M, start=(0.0, 0.0, 0.0))
    with FwmrSimulation(track, SimConfig()) as running:
        yield running


def kept_contrast(simulation, pose, rows):
    """Return the state's darkest pixel in ``rows`` as a share of the frame's line contrast."""
    simulation.reset(pose=pose)
    gray = to_gray(simulation.render())
    state = preprocess_state(gray, 84)
    floor, line = float(np.median(gray)), float(gray.min())
    return (floor - float(state[rows].min())) / (floor - line)


def test_a_thin_line_across_the_far_edge_of_the_view_survives_the_reduction(simulation):
    # The far edge (top rows) is where a centimetre spans the fewest pixels; step the line
    # through it in 1 mm steps so every sub-pixel phase of the 4.3-row state pixels shows up.
    kept = [kept_contrast(simulation, (x, 0.75, 0.0), slice(0, 6))
            for x in np.arange(1.517, 1.545, 0.001)]
    assert min(kept) >= MIN_KEPT_CONTRAST, kept


def test_a_thin_line_along_the_view_survives_up_to_its_far_end(simulation):
    kept = [kept_contrast(simulation, (0.0, offset, 0.0), slice(0, 2))
            for offset in np.arange(-0.004, 0.004, 0.001)]
    assert min(kept) >= MIN_KEPT_CONTRAST, kept
