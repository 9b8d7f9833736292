# Defaults of `ros2 run dqn_agent drive` (node dqn_drive); descriptions: dqn_agent/drive_node.py.
dqn_drive:
  ros__parameters:
    stall_timeout: 5.0
    reset_service: fwmr_sim/reset
    checkpoint: ''
    device: cpu
    torch_threads: 1
    numerics: auto
    episode_gap_s: 1.0
    start_graph: true
    track: default
    mode: realtime
