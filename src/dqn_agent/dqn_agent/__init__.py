"""
The paper's CNN deep Q-network for camera line following.

Trained online through the ROS 2 graph.
"""
