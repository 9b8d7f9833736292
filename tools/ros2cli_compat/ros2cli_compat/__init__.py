"""
A ros2cli-compatible ``ros2`` command for environments without a ROS 2 installation.

Verbs: ``run``, ``pkg executables|list|prefix``, ``topic list|info|echo|hz|pub``,
``node list``, ``service list|call``. Output and exit statuses follow ros2cli (Jazzy).
"""
