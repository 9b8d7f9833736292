"""Reusable functions of the verbs (the ros2cli ``api`` modules)."""
