"""
Every test module here runs in a ROS domain of its own (see line_follow_contract.testing).

The default track and a simulation of it (default config) are shared fixtures, one a module.
"""

from fwmr_sim.builtin_tracks import builtin_track
from fwmr_sim.simulation import FwmrSimulation
from fwmr_sim.track import Track
from line_follow_contract.testing import (context, pytest_configure,  # noqa: F401
                                          pytest_report_header, rclpy_per_module,
                                          ros_domain_per_module, ros_node)
import pytest


@pytest.fixture(scope='module')
def track() -> Track:
    """Return the default track."""
    return builtin_track('default')


@pytest.fixture(scope='module')
def sim(track: Track):
    """Yield a simulation of the default track with the default config."""
    with FwmrSimulation(track) as simulation:
        yield simulation
