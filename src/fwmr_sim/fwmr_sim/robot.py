"""
The four-wheel skid-steer robot: geometry, URDF, Twist-to-wheel kinematics and its PyBullet body.

Geometry (the numbers of ``urdf/fwmr.urdf``; a test checks that both agree):

* wheel radius r = 0.033 m, track 2c = 0.150 m (c = 0.075 m), wheelbase 0.120 m;
* chassis 0.16 x 0.11 x 0.04 m, total mass 1.25 kg (chassis 1.0 kg, wheels 4 x 0.05 kg,
  camera mast and camera 0.05 kg);
* ``base_link`` lies at the chassis centre at axle height (0.033 m above the floor at rest).

Kinematics (the paper's four-wheel model, both wheels of a side linked):
``vL = v - w c``, ``vR = v + w c``, wheel angular speed ``vL / r`` and ``vR / r``; conversely
``v = (vL + vR) / 2`` and ``w = (vR - vL) / (2 c)``.

Physics: each wheel is a continuous joint in velocity control with a torque limit, on real
PyBullet contact. A skid-steer robot turns by scrubbing its wheels sideways; with isotropic
friction this one hardly turns in place at all (its wheelbase is 0.8 of its track), so the
wheels have friction 1.0 along their rolling direction and 0.08 along their axle (anisotropic
friction, with the pyramid friction model and fixed friction anchors). Measured at the default
50 Hz physics over 2 s at 8 headings (``benchmarks/sim_benchmark.py``): straight within 0.2 %,
in-place turns at 0.5 rad/s within 3 %, arcs up to 0.3 m/s and 1 rad/s within 3 %. The price
is little lateral grip (0.08 g): at the speed limits (0.5 m/s with 2 rad/s, 1 m/s^2 sideways)
the robot slides out of the arc, as a real skid-steer robot on a slippery floor would.
"""

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Tuple

from ament_index_python.packages import get_package_share_directory
from fwmr_sim.quiet_pybullet import pybullet
import numpy as np

WHEEL_RADIUS = 0.033
HALF_TRACK = 0.075
WHEELBASE = 0.12
# Left wheels first: the order in which wheel_speeds() values are applied.
LEFT_WHEEL_JOINTS = ('front_left_wheel_joint', 'rear_left_wheel_joint')
RIGHT_WHEEL_JOINTS = ('front_right_wheel_joint', 'rear_right_wheel_joint')
WHEEL_MAX_TORQUE = 0.3
WHEEL_FRICTION = 1.0
AXIAL_FRICTION_SCALE = 0.08
FLOOR_FRICTION = 1.0
# The URDF link that carries the camera (its pose is SimConfig's default camera mount).
CAMERA_LINK = 'camera_link'
CAMERA_OPTICAL_LINK = 'camera_optical_frame'


def urdf_path() -> Path:
    """Return the installed robot description ``share/fwmr_sim/urdf/fwmr.urdf``."""
    return Path(get_package_share_directory('fwmr_sim')) / 'urdf' / 'fwmr.urdf'


def validate_command(linear_x: float, angular_z: float, max_linear_speed: float,
                     max_angular_speed: float) -> Tuple[float, float]:
    """
    Check a Twist command and clip it to the velocity limits.

    Raises ``ValueError`` for a NaN or infinite component; finite values beyond the limits
    (however large) are clipped to +-``max_linear_speed`` m/s and +-``max_angular_speed`` rad/s.
    """
    linear_x = float(linear_x)
    angular_z = float(angular_z)
    if not (math.isfinite(linear_x) and math.isfinite(angular_z)):
        raise ValueError(f'non-finite velocity command: linear_x={linear_x}, '
                         f'angular_z={angular_z}')
    return (min(max(linear_x, -max_linear_speed), max_linear_speed),
            min(max(angular_z, -max_angular_speed), max_angular_speed))


def wheel_speeds(linear_x: float, angular_z: float) -> Tuple[float, float]:
    """Return the (left, right) wheel angular speeds in rad/s for a body Twist (m/s, rad/s)."""
    left = linear_x - angular_z * HALF_TRACK
    right = linear_x + angular_z * HALF_TRACK
    return left / WHEEL_RADIUS, right / WHEEL_RADIUS


def body_twist(left_wheel_speed: float, right_wheel_speed: float) -> Tuple[float, float]:
    """Return the body (linear_x m/s, angular_z rad/s) of (left, right) wheel speeds in rad/s."""
    left = left_wheel_speed * WHEEL_RADIUS
    right = right_wheel_speed * WHEEL_RADIUS
    return (left + right) / 2.0, (right - left) / (2.0 * HALF_TRACK)


@dataclass(frozen=True)
class BodyState:
    """
    The true state of ``base_link`` in the world.

    ``position`` (3,) m, ``rotation`` (3, 3) base-to-world matrix, ``quaternion`` (x, y, z, w),
    ``linear_velocity`` and ``angular_velocity`` (3,) in the base frame (m/s, rad/s).
    """

    position: np.ndarray
    rotation: np.ndarray
    quaternion: Tuple[float, float, float, float]
    linear_velocity: np.ndarray
    angular_velocity: np.ndarray

    @property
    def yaw(self) -> float:
        """Heading about the world z axis in rad."""
        return math.atan2(self.rotation[1, 0], self.rotation[0, 0])


class SkidSteerRobot:
    """The robot's body in a PyBullet client: commands its wheels and reports its true state."""

    def __init__(self, client):
        self._client = client
        self.body_id = client.loadURDF(
            str(urdf_path()), [0.0, 0.0, WHEEL_RADIUS],
            flags=pybullet.URDF_USE_IMPLICIT_CYLINDER)
        joints = {client.getJointInfo(self.body_id, index)[1].decode(): index
                  for index in range(client.getNumJoints(self.body_id))}
        self._left = [joints[name] for name in LEFT_WHEEL_JOINTS]
        self._right = [joints[name] for name in RIGHT_WHEEL_JOINTS]
        # PyBullet places a base at its centre of mass; base_link is offset from it.
        dynamics = client.getDynamicsInfo(self.body_id, -1)
        self._inertial_offset = (dynamics[3], dynamics[4])
        self._inertial_offset_inverse = client.invertTransform(*self._inertial_offset)
        client.changeDynamics(self.body_id, -1,
                              activationState=pybullet.ACTIVATION_STATE_DISABLE_SLEEPING)
        for joint in self._left + self._right:
            client.changeDynamics(self.body_id, joint, lateralFriction=WHEEL_FRICTION,
                                  anisotropicFriction=[1.0, AXIAL_FRICTION_SCALE, 1.0],
                                  frictionAnchor=True)
        self.command_wheels(0.0, 0.0)

    def command_wheels(self, left_wheel_speed: float, right_wheel_speed: float) -> None:
        """Set the target angular speed (rad/s) of the left and right wheel pairs."""
        for joints, speed in ((self._left, left_wheel_speed), (self._right, right_wheel_speed)):
            self._client.setJointMotorControlArray(
                self.body_id, joints, pybullet.VELOCITY_CONTROL, targetVelocities=[speed] * 2,
                forces=[WHEEL_MAX_TORQUE] * 2)

    def place(self, x: float, y: float, yaw: float) -> None:
        """Teleport ``base_link`` to a planar pose at rest height, at rest, wheels stopped."""
        quaternion = self._client.getQuaternionFromEuler([0.0, 0.0, yaw])
        position, orientation = self._client.multiplyTransforms(
            [x, y, WHEEL_RADIUS], quaternion, *self._inertial_offset)
        self._client.resetBasePositionAndOrientation(self.body_id, position, orientation)
        self._client.resetBaseVelocity(self.body_id, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
        for joint in self._left + self._right:
            self._client.resetJointState(self.body_id, joint, 0.0, 0.0)
        self.command_wheels(0.0, 0.0)

    def state(self) -> BodyState:
        """Return the true pose and body-frame velocity of ``base_link``."""
        client = self._client
        com_position, com_orientation = client.getBasePositionAndOrientation(self.body_id)
        position, quaternion = client.multiplyTransforms(
            com_position, com_orientation, *self._inertial_offset_inverse)
        rotation = np.array(client.getMatrixFromQuaternion(quaternion)).reshape(3, 3)
        com_velocity, angular_velocity = (np.array(v) for v in
                                          client.getBaseVelocity(self.body_id))
        linear_velocity = com_velocity + np.cross(
            angular_velocity, np.array(position) - np.array(com_position))
        return BodyState(np.array(position), rotation, tuple(quaternion),
                         rotation.T @ linear_velocity, rotation.T @ angular_velocity)
