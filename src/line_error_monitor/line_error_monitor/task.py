"""
The line-following task in one process: the simulator and the line perception, no ROS.

:class:`LineFollowingTask` is the in-process twin of the ROS graph ``fwmr_sim`` ->
``line_camera``: each step drives the robot one control period, renders the camera frame and
measures the line in it exactly as the ``line_camera`` node does. The Gymnasium environment,
the evaluation harness and the benchmarks are built on it. It lives here, in the lowest
package that depends on both the simulator and the perception, so neither depends on the other.
"""

from dataclasses import dataclass
from typing import Optional, Tuple

from fwmr_sim.simulation import FwmrSimulation, GroundTruth, SimConfig
from fwmr_sim.track import Track
from line_camera.perception import LineMeasurement, LinePerception, PerceptionConfig
import numpy as np


@dataclass(frozen=True)
class Observation:
    """
    What one step produces.

    ``frame``: the camera image (H, W, 3) rgb uint8; ``state``: the DQN state (84 x 84 uint8
    grey by default); ``measurement``: the line measured in ``frame``; ``ground_truth``: the
    simulator's true tracking error and progress; ``sim_time``: seconds since the reset.
    """

    frame: np.ndarray
    state: np.ndarray
    measurement: LineMeasurement
    ground_truth: GroundTruth
    sim_time: float


class LineFollowingTask:
    """The robot on a track seen through the line perception; use as a context manager."""

    def __init__(self, track: Track, sim_config: Optional[SimConfig] = None,
                 perception_config: Optional[PerceptionConfig] = None):
        self.perception = LinePerception(perception_config or PerceptionConfig())
        self.simulation = FwmrSimulation(track, sim_config)

    @property
    def track(self) -> Track:
        """Return the track the robot drives on."""
        return self.simulation.track

    def reset(self, seed: Optional[int] = None, random_start: bool = False,
              pose: Optional[Tuple[float, float, float]] = None,
              before_join: bool = False) -> Observation:
        """Start an episode (see ``FwmrSimulation.reset``) and observe its first frame."""
        self.simulation.reset(seed=seed, random_start=random_start, pose=pose,
                              before_join=before_join)
        return self.observe()

    def step(self, linear_x: float, angular_z: float) -> Observation:
        """
        Drive one control period with a body Twist (m/s, rad/s) and observe the new frame.

        Raises ``ValueError`` for a NaN or infinite command, as ``FwmrSimulation.step``.
        """
        self.simulation.step(linear_x, angular_z)
        return self.observe()

    def observe(self) -> Observation:
        """Render and measure the current frame, without stepping."""
        frame = self.simulation.render()
        measurement, state = self.perception.process(frame)
        return Observation(frame, state, measurement, self.simulation.ground_truth(),
                           self.simulation.sim_time)

    def close(self) -> None:
        """Release the simulator."""
        self.simulation.close()

    def __enter__(self) -> 'LineFollowingTask':
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()
