# Defaults of `ros2 run dqn_agent train`: the 'default' preset of dqn_agent.config.DqnConfig
# (descriptions: dqn_agent/config.py), then the node's own settings, from stall_timeout on
# (dqn_agent/train_node.py, TrainNodeSettings). A test keeps this file equal to the declared
# defaults. The paper's setup is the preset dqn_agent.config.PRESETS['paper'].
dqn_agent:
  ros__parameters:
    seed: 0
    total_steps: 80000
    gamma: 0.99
    learning_rate: 0.0001
    adam_eps: 0.00015
    batch_size: 32
    replay_capacity: 100000
    learning_starts: 2000
    train_frequency: 4
    target_update_interval: 250
    epsilon_start: 1.0
    epsilon_end: 0.05
    epsilon_decay_steps: 20000
    double_dqn: true
    loss: huber
    max_grad_norm: 10.0
    prioritized_replay_alpha: 0.0
    prioritized_replay_beta0: 0.4
    n_step: 3
    frame_stack: 1
    state_size: 84
    action_set: paper
    reward: progress
    max_episode_steps: 1500
    lost_line_patience: 0
    wrong_way_distance: 0.0
    off_line_reward: -2.0
    reward_error: rectangle
    turn_reversal_cost: 0.0
    off_line_shaping: 0.0
    state_marks: false
    demonstration_share: 0.0
    demonstration_steps: 0
    join_start_share: 0.0
    random_start: true
    domain_randomization: true
    mirror_augmentation: true
    train_tracks:
    - default
    - reversed:default
    - seed:1
    - reversed:seed:1
    - seed:2
    - reversed:seed:2
    - seed:3
    - reversed:seed:3
    - acute:1
    - reversed:acute:1
    - acute:2
    - reversed:acute:2
    robots: 1
    checkpoint_interval: 10000
    eval_interval: 10000
    eval_tracks:
    - seed:901
    - reversed:seed:902
    - seed:903
    eval_max_steps: 3000
    eval_lost_patience: 10
    save_replay: false
    torch_threads: 1
    learner: process
    cpu_affinity: auto
    numerics: auto
    device: auto
    stall_timeout: 5.0
    reset_service: fwmr_sim/reset
    simulator_node: fwmr_sim
    progress_period: 0.5
    min_robots: 1
    batch_wait: 0.0
