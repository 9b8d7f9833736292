"""The robot's kinematics, command checks and URDF (geometry and camera mount) agree."""

import math

from fwmr_sim import robot
from fwmr_sim.simulation import SimConfig
import numpy as np
import pybullet
from pybullet_utils.bullet_client import BulletClient
import pytest


@pytest.fixture(scope='module')
def urdf_body():
    client = BulletClient(connection_mode=pybullet.DIRECT)
    body = client.loadURDF(str(robot.urdf_path()), flags=pybullet.URDF_USE_IMPLICIT_CYLINDER)
    yield client, body
    client.disconnect()


def link_indices(client, body, key: int) -> dict:
    """Map joint names (key 1) or child link names (key 12) to link indices."""
    return {client.getJointInfo(body, index)[key].decode(): index
            for index in range(client.getNumJoints(body))}


def link_in_base_link(client, body, link: int):
    """Return a link frame's (position, rotation matrix) in the base_link frame."""
    base_position, base_orientation = client.getBasePositionAndOrientation(body)
    inertial = client.getDynamicsInfo(body, -1)[3:5]
    base_link = client.multiplyTransforms(base_position, base_orientation,
                                          *client.invertTransform(*inertial))
    state = client.getLinkState(body, link, computeForwardKinematics=True)
    position, orientation = client.multiplyTransforms(
        *client.invertTransform(*base_link), state[4], state[5])
    return position, np.array(client.getMatrixFromQuaternion(orientation)).reshape(3, 3)


def test_wheel_speeds_follow_the_paper_kinematics():
    left, right = robot.wheel_speeds(0.2, 0.5)
    assert left == pytest.approx((0.2 - 0.5 * robot.HALF_TRACK) / robot.WHEEL_RADIUS)
    assert right == pytest.approx((0.2 + 0.5 * robot.HALF_TRACK) / robot.WHEEL_RADIUS)
    assert robot.body_twist(left, right) == pytest.approx((0.2, 0.5))
    # In place: the sides turn opposite ways; positive angular.z (left turn) speeds up the right.
    left, right = robot.wheel_speeds(0.0, 1.0)
    assert left == pytest.approx(-right) and right > 0.0


@pytest.mark.parametrize('command', [(math.nan, 0.0), (0.0, math.nan), (math.inf, 0.0),
                                     (0.0, -math.inf)])
def test_non_finite_commands_are_rejected(command):
    with pytest.raises(ValueError, match='non-finite'):
        robot.validate_command(*command, 0.5, 2.0)


def test_huge_commands_are_clipped_to_the_limits():
    assert robot.validate_command(1e300, -1e300, 0.5, 2.0) == (0.5, -2.0)
    assert robot.validate_command(-3.0, 7.0, 0.5, 2.0) == (-0.5, 2.0)
    assert robot.validate_command(0.1, -0.3, 0.5, 2.0) == (0.1, -0.3)


def test_urdf_geometry_matches_the_constants(urdf_body):
    client, body = urdf_body
    joints = link_indices(client, body, 1)
    expected = {'front_left_wheel_joint': (1, 1), 'rear_left_wheel_joint': (-1, 1),
                'front_right_wheel_joint': (1, -1), 'rear_right_wheel_joint': (-1, -1)}
    for name, (along, side) in expected.items():
        info = client.getJointInfo(body, joints[name])
        assert info[2] == pybullet.JOINT_REVOLUTE
        assert info[13] == pytest.approx((0.0, 1.0, 0.0))
        position, _ = link_in_base_link(client, body, joints[name])
        assert position == pytest.approx((along * robot.WHEELBASE / 2.0,
                                          side * robot.HALF_TRACK, 0.0), abs=1e-6)
        shape = client.getCollisionShapeData(body, joints[name])[0]
        assert shape[2] == pybullet.GEOM_CYLINDER
        assert shape[3][1] == pytest.approx(robot.WHEEL_RADIUS)
    masses = [client.getDynamicsInfo(body, link)[0]
              for link in range(-1, client.getNumJoints(body))]
    assert sum(masses) == pytest.approx(1.25, abs=0.01)


def test_urdf_camera_link_is_the_default_camera_mount(urdf_body):
    client, body = urdf_body
    camera_link = link_indices(client, body, 12)[robot.CAMERA_LINK]
    position, rotation = link_in_base_link(client, body, camera_link)
    config = SimConfig()
    assert position == pytest.approx(
        (config.camera_forward, 0.0, config.camera_height - robot.WHEEL_RADIUS), abs=1e-6)
    optical_axis = rotation[:, 0]
    assert math.asin(-optical_axis[2]) == pytest.approx(config.camera_tilt, abs=1e-6)
    assert optical_axis[1] == pytest.approx(0.0, abs=1e-9)
    optical_link = link_indices(client, body, 12)[robot.CAMERA_OPTICAL_LINK]
    _, optical_rotation = link_in_base_link(client, body, optical_link)
    np.testing.assert_allclose(optical_rotation, config.camera_model().mount_rotation,
                               atol=1e-6)
