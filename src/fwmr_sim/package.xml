<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fwmr_sim</name>
  <version>0.1.0</version>
  <description>PyBullet simulation of a four-wheel skid-steer mobile robot with a downward-tilted RGB camera on line tracks.</description>
  <maintainer email="maintainers@line-follow-dqn.org">Line Follow DQN maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>line_follow_contract</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <!-- The rendering tests check the frames through the line perception. -->
  <test_depend>line_camera</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
