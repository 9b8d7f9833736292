"""A ros2cli-compatible ``ros2`` command (placeholder until implemented)."""
