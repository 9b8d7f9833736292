"""Every test module here runs in a ROS domain of its own (see line_follow_contract.testing)."""

from line_follow_contract.testing import (context, pytest_configure,  # noqa: F401
                                          pytest_report_header, rclpy_per_module,
                                          ros_domain_per_module, ros_node)
