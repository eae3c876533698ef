# jaxrobot train from pixels on one GPU: TMazeSearch whose policy sees the 64 x 48 depth image (through
# the CNN), the 13-beam lidar, the pose and the speeds, and no detector box (obs_box: false); the
# rewards are the paper's. `jaxrobot train --config configs/slayo_pixels_gpu.yaml`
env:
  name: TMazeSearch
  obs_images: [depth]
  obs_box: false
  camera_width: 64
  camera_height: 48
ppo:
  num_envs: 4096
  rollout_length: 32
  minibatch_size: 16384
  update_epochs: 4
  learning_rate: 3.0e-4
  lr_scale: sqrt
  lr_ref_minibatch: 2048
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.0
  hidden_sizes: [64, 64]
  num_iterations: 150
run:
  seed: 0
  chunk_iterations: 10
  checkpoint_every: 0
  eval_episodes: 4096
  video: false
