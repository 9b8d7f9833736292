# Defaults of the `fwmr_sim` executable (node fwmr_sim); each is documented by its
# ParameterDescriptor (`ros2 param describe /fwmr_sim <name>`). A test checks that this file
# equals the defaults declared in fwmr_sim/sim_node.py and fwmr_sim/simulation.py (SimConfig).
fwmr_sim:
  ros__parameters:
    # node
    track: default
    mode: lockstep
    reset_pose: start
    cmd_timeout: 0.5
    lockstep_republish_period: 0.5
    allow_any_track_path: false
    # simulation (SimConfig)
    control_period: 0.1
    physics_rate: 50.0
    max_linear_speed: 0.5
    max_angular_speed: 2.0
    renderer: fast
    image_width: 480
    image_height: 360
    camera_forward: 0.1
    camera_height: 0.2
    camera_tilt: 0.96
    camera_vertical_fov: 0.96
    floor_resolution: 0.002
    randomize_line_width: false
    randomize_floor: false
    randomize_lighting: false
    randomize_camera: false
    randomize_motion: false
    seed: 0
    start_lateral_noise: 0.02
    start_yaw_noise: 0.15
