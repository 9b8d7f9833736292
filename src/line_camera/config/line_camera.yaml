# Defaults of the `line_camera` executable (node line_camera); each is documented by its
# ParameterDescriptor (`ros2 param describe /line_camera <name>`). A test checks that this file
# equals the defaults declared in line_camera/line_camera_node.py (from PerceptionConfig).
line_camera:
  ros__parameters:
    # detection (PerceptionConfig)
    threshold: otsu
    fixed_threshold: 100
    min_contrast: 0.3
    min_contrast_levels: 20.0
    min_blob_area: 200
    roi_top: 0.0
    roi_bottom: 1.0
    reference_width: 480
    state_size: 84
    downscale: 4
    # node
    queue_depth: 2
    error_log_interval: 5.0
