env:
  name: TMazeSearch
  pose_source: slam
  map_beams: 16
ppo:
  num_envs: 256
  rollout_length: 64
  num_minibatches: 8
  update_epochs: 4
  learning_rate: 0.0003
  lr_schedule: constant
  optimizer: adam
  gamma: 0.99
  gae_lambda: 0.95
  clip_eps: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  hidden_sizes:
  - 64
  - 64
  activation: tanh
  normalize_obs: true
  num_iterations: 250
  distribution: tanh
  init_log_std: 0.0
  clip_value_loss: false
  normalize_advantage: true
  bootstrap_on_truncation: true
  obs_clip: 10.0
  adam_eps: 1.0e-05
  shuffle_blocks: 0
run:
  seed: 0
  chunk_iterations: 50
  checkpoint_every: 0
  max_checkpoints: 2
  eval_episodes: 2048
  eval_seed: 12345
  video: true
  video_steps: 400
  plots: true
  tensorboard: true
  progress: false
  stop_after_chunks: 0
sweep:
  settings:
    r_exp:
      exp: 1.0
      yolo: 0.0
    r_yolo:
      exp: 0.0
      yolo: 1.0
    r_yolo+r_exp:
      exp: 1.0
      yolo: 1.0
  seeds: 8
