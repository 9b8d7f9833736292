# Defaults of the `monitor` executable (node line_error_monitor); each is documented by its
# ParameterDescriptor (`ros2 param describe /line_error_monitor <name>`).
line_error_monitor:
  ros__parameters:
    publish_period: 1.0
    window: 0
    reset_on_episode: false
    episode_jump: 0.5
    moving_threshold: 0.005
    warn_lost_share: 0.2
    error_lost_share: 0.5
    warn_moving_share: 0.1
    csv_path: ''
    summary_csv_path: ''
    record_path: ''
