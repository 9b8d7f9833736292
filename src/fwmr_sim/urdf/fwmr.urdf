<?xml version="1.0"?>
<!--
  Four-wheel skid-steer mobile robot (FWMR) with a forward-looking, downward-tilted RGB camera.

  Geometry (SI units, REP 103: x forward, y left, z up; base_link at the chassis centre, at
  axle height):
    wheel radius r           0.033 m
    track 2c (left-right)    0.150 m   (c = 0.075 m)
    wheelbase (front-rear)   0.120 m
    chassis                  0.16 x 0.11 x 0.04 m, 1.00 kg
    wheels                   4 x 0.05 kg, 0.025 m wide, continuous joints about y
    camera mast + camera     0.05 kg
    total mass               1.25 kg
  Camera (default mount, mirrored by fwmr_sim.simulation.SimConfig and checked by a test):
    optical centre 0.10 m ahead of base_link, 0.20 m above the floor (0.167 m above base_link),
    pitched down 0.96 rad (55 deg) below the horizon, vertical field of view 0.96 rad;
    camera_optical_frame is the ROS optical convention (z forward, x right, y down).
  The wheel joints are driven in velocity control by fwmr_sim.robot: both wheels of a side turn
  at the same speed (vL = v - w c, vR = v + w c, wheel omega = v_side / r).
-->
<robot name="fwmr">
  <material name="chassis_blue"><color rgba="0.15 0.3 0.7 1"/></material>
  <material name="tyre_black"><color rgba="0.1 0.1 0.1 1"/></material>
  <material name="camera_grey"><color rgba="0.4 0.4 0.4 1"/></material>

  <link name="base_link">
    <visual>
      <origin xyz="0 0 0.01"/>
      <geometry><box size="0.16 0.11 0.04"/></geometry>
      <material name="chassis_blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.01"/>
      <geometry><box size="0.16 0.11 0.04"/></geometry>
    </collision>
    <inertial>
      <origin xyz="0 0 0.01"/>
      <mass value="1.0"/>
      <inertia ixx="0.001142" ixy="0" ixz="0" iyy="0.002267" iyz="0" izz="0.003142"/>
    </inertial>
  </link>

  <!-- Wheel links: the cylinder is turned so that its axis is the link's y axis. -->
  <link name="front_left_wheel">
    <visual>
      <origin rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.033" length="0.025"/></geometry>
      <material name="tyre_black"/>
    </visual>
    <collision>
      <origin rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.033" length="0.025"/></geometry>
    </collision>
    <inertial>
      <mass value="0.05"/>
      <inertia ixx="1.6217e-5" ixy="0" ixz="0" iyy="2.7225e-5" iyz="0" izz="1.6217e-5"/>
    </inertial>
  </link>
  <link name="rear_left_wheel">
    <visual>
      <origin rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.033" length="0.025"/></geometry>
      <material name="tyre_black"/>
    </visual>
    <collision>
      <origin rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.033" length="0.025"/></geometry>
    </collision>
    <inertial>
      <mass value="0.05"/>
      <inertia ixx="1.6217e-5" ixy="0" ixz="0" iyy="2.7225e-5" iyz="0" izz="1.6217e-5"/>
    </inertial>
  </link>
  <link name="front_right_wheel">
    <visual>
      <origin rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.033" length="0.025"/></geometry>
      <material name="tyre_black"/>
    </visual>
    <collision>
      <origin rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.033" length="0.025"/></geometry>
    </collision>
    <inertial>
      <mass value="0.05"/>
      <inertia ixx="1.6217e-5" ixy="0" ixz="0" iyy="2.7225e-5" iyz="0" izz="1.6217e-5"/>
    </inertial>
  </link>
  <link name="rear_right_wheel">
    <visual>
      <origin rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.033" length="0.025"/></geometry>
      <material name="tyre_black"/>
    </visual>
    <collision>
      <origin rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.033" length="0.025"/></geometry>
    </collision>
    <inertial>
      <mass value="0.05"/>
      <inertia ixx="1.6217e-5" ixy="0" ixz="0" iyy="2.7225e-5" iyz="0" izz="1.6217e-5"/>
    </inertial>
  </link>

  <joint name="front_left_wheel_joint" type="continuous">
    <parent link="base_link"/>
    <child link="front_left_wheel"/>
    <origin xyz="0.06 0.075 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <joint name="rear_left_wheel_joint" type="continuous">
    <parent link="base_link"/>
    <child link="rear_left_wheel"/>
    <origin xyz="-0.06 0.075 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <joint name="front_right_wheel_joint" type="continuous">
    <parent link="base_link"/>
    <child link="front_right_wheel"/>
    <origin xyz="0.06 -0.075 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <joint name="rear_right_wheel_joint" type="continuous">
    <parent link="base_link"/>
    <child link="rear_right_wheel"/>
    <origin xyz="-0.06 -0.075 0"/>
    <axis xyz="0 1 0"/>
  </joint>

  <!-- Camera mast on the chassis front, from the chassis top up to just below the camera. -->
  <link name="camera_mast">
    <visual>
      <origin xyz="0 0 0.0625"/>
      <geometry><box size="0.01 0.02 0.125"/></geometry>
      <material name="camera_grey"/>
    </visual>
    <inertial>
      <origin xyz="0 0 0.0625"/>
      <mass value="0.03"/>
      <inertia ixx="4.0e-5" ixy="0" ixz="0" iyy="3.9e-5" iyz="0" izz="1.3e-6"/>
    </inertial>
  </link>
  <joint name="camera_mast_joint" type="fixed">
    <parent link="base_link"/>
    <child link="camera_mast"/>
    <origin xyz="0.075 0 0.03"/>
  </joint>

  <!-- camera_link: x along the optical axis; its body lies behind the optical centre so that
       the camera never sees itself. -->
  <link name="camera_link">
    <visual>
      <origin xyz="-0.012 0 0"/>
      <geometry><box size="0.02 0.03 0.02"/></geometry>
      <material name="camera_grey"/>
    </visual>
    <inertial>
      <origin xyz="-0.012 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="2.2e-6" ixy="0" ixz="0" iyy="1.3e-6" iyz="0" izz="2.2e-6"/>
    </inertial>
  </link>
  <joint name="camera_joint" type="fixed">
    <parent link="base_link"/>
    <child link="camera_link"/>
    <origin xyz="0.10 0 0.167" rpy="0 0.96 0"/>
  </joint>

  <!-- A frame only; the tiny inertial keeps PyBullet from assuming a 1 kg link. -->
  <link name="camera_optical_frame">
    <inertial>
      <mass value="0.001"/>
      <inertia ixx="1e-9" ixy="0" ixz="0" iyy="1e-9" iyz="0" izz="1e-9"/>
    </inertial>
  </link>
  <joint name="camera_optical_joint" type="fixed">
    <parent link="camera_link"/>
    <child link="camera_optical_frame"/>
    <origin rpy="-1.5707963 0 -1.5707963"/>
  </joint>
</robot>
