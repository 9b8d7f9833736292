"""
Line perception for camera line following.

The paper's x-error, the DQN state and the image-moment (VNS) baseline controller.
"""
