# jaxrobot train from pixels on a 2-core CPU: TMazeSearch whose policy sees a 16 x 12 depth image
# (through the CNN), the 13-beam lidar, the pose and the speeds, and no detector box (obs_box: false);
# the rewards are the paper's (R_yolo still reads the detector's box). About 10 minutes.
# `jaxrobot train --config configs/slayo_pixels.yaml`
env:
  name: TMazeSearch
  obs_images: [depth]
  obs_box: false
  camera_width: 16
  camera_height: 12
ppo:
  num_envs: 128
  rollout_length: 32
  minibatch_size: 1024
  update_epochs: 2
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.0
  hidden_sizes: [64, 64]
  num_iterations: 200
run:
  seed: 0
  chunk_iterations: 10
  eval_episodes: 512
