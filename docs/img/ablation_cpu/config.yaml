env:
  name: TMazeSearch
  world: t_maze
  world_options: []
  bank_size: 4
  bank_seed: 0
  robot_radius: 0.15
  max_speed: 0.5
  max_turn: 1.5
  linear_action: signed
  dt: 0.1
  substeps: 2
  odom_noise_v: 0.05
  odom_noise_w: 0.05
  odom_noise_drift: 0.02
  lidar_max_range: 4.0
  lidar_noise_std: 0.0
  lidar_dropout: 0.0
  map_beams: 4
  map_fov: 1.0472
  map_max_range: 4.0
  map_resolution: 0.1
  exp_increment: 64
  exp_source: mapping
  exp_map_size: 12.0
  pose_source: odometry
  slam_beams: 32
  slam_fov: 1.0472
  slam_levels:
  - 2
  - 1
  slam_iters:
  - 3
  - 3
  slam_gate: 0.3
  map_method: auto
  detector: geometric
  camera_width: 64
  camera_height: 64
  camera_hfov: 1.0472
  camera_z: 0.8
  camera_pitch: -0.6
  camera_max_depth: 6.0
  det_jitter: 0.0
  det_miss_rate: 0.0
  det_false_positive_rate: 0.0
  det_similar_colour: 60.0
  obs_images: []
  obs_box: true
  contact_tolerance: 0.02
  w_exp: 1.0
  w_yolo: 1.0
  hit_reward: 10.0
  step_penalty: 0.001
  episode_length: 300
ppo:
  num_envs: 1
  rollout_length: 2048
  num_minibatches: 1
  update_epochs: 10
  learning_rate: 0.0003
  lr_schedule: constant
  optimizer: rmsprop_torch
  gamma: 0.095
  gae_lambda: 0.95
  clip_eps: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  hidden_sizes:
  - 64
  - 64
  activation: tanh
  normalize_obs: false
  num_iterations: 20
  distribution: clip
  init_log_std: 0.0
  clip_value_loss: false
  normalize_advantage: true
  bootstrap_on_truncation: true
  obs_clip: 10.0
  adam_eps: 1.0e-05
  shuffle_blocks: 0
  reset_slots: 0
  minibatch_size: 2048
  lr_scale: none
  lr_ref_minibatch: 4096
  reward_scale: 1.0
  value_norm: false
  loss_convention: sb3
run:
  seed: 0
  chunk_iterations: 10
  checkpoint_every: 0
  max_checkpoints: 2
  eval_episodes: 1024
  eval_seed: 12345
  video: false
  video_steps: 400
  plots: true
  tensorboard: false
  progress: false
  stop_after_chunks: 0
sweep:
  settings:
    r_exp@0.095:
      exp: 1.0
      yolo: 0.0
      gamma: 0.095
    r_yolo@0.095:
      exp: 0.0
      yolo: 1.0
      gamma: 0.095
    r_yolo+r_exp@0.095:
      exp: 1.0
      yolo: 1.0
      gamma: 0.095
    r_exp@0.95:
      exp: 1.0
      yolo: 0.0
      gamma: 0.95
    r_yolo@0.95:
      exp: 0.0
      yolo: 1.0
      gamma: 0.95
    r_yolo+r_exp@0.95:
      exp: 1.0
      yolo: 1.0
      gamma: 0.95
    r_exp@0.99:
      exp: 1.0
      yolo: 0.0
      gamma: 0.99
    r_yolo@0.99:
      exp: 0.0
      yolo: 1.0
      gamma: 0.99
    r_yolo+r_exp@0.99:
      exp: 1.0
      yolo: 1.0
      gamma: 0.99
  seeds: 3
