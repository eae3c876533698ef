# jaxrobot train from pixels on one GPU, with the cheaper encoder: configs/slayo_pixels_gpu.yaml (64 x 48 depth,
# B = 4,096) whose CNN has 8/16/16 channels instead of 16/32/32 (3.4x fewer FLOPs per PPO iteration by XLA's
# cost analysis, docs/training.md "Compile") and computes its convolutions in bfloat16 (tensor cores; float32
# parameters and accumulation). `jaxrobot train --config configs/slayo_pixels_fast_gpu.yaml`;
# throughput: `python eval/ppo_bench.py 4096 --config configs/slayo_pixels_fast_gpu.yaml`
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
  encoder:
    channels: [8, 16, 16]
    dtype: bfloat16
run:
  seed: 0
  chunk_iterations: 10
  checkpoint_every: 0
  eval_episodes: 4096
  video: false
