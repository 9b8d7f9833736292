# Defaults of the `vns_follower` executable (node vns_follower); each is documented by its
# ParameterDescriptor (`ros2 param describe /vns_follower <name>`). A test checks that this file
# equals the defaults declared in line_camera/vns_follower_node.py (from VnsController).
vns_follower:
  ros__parameters:
    mode: discrete
    feature: moment
    dead_band_px: 20.0
    linear_speed: 0.2
    angular_speed: 0.5
    gain: 0.02
    slowdown_px: 120.0
    search_lost_line: true
    stall_timeout: 5.0
    reset_service: fwmr_sim/reset
