<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>line_error_monitor</name>
  <version>0.1.0</version>
  <description>Line-tracking error statistics, diagnostics, reports, plots and MCAP recordings.</description>
  <maintainer email="maintainers@line-follow-dqn.org">Line Follow DQN maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>line_follow_contract</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>line_camera</exec_depend>
  <exec_depend>fwmr_sim</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- mcap and mcap-ros2-support (MCAP recording) are pinned in the workspace's
       requirements.txt: they have no rosdep keys. -->

  <test_depend>builtin_interfaces</test_depend>
  <test_depend>rosgraph_msgs</test_depend>
  <test_depend>python3-yaml</test_depend>

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
