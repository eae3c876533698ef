# jaxrobot train on one GPU: TMazeSearch (full SLAYO state: SLAM pose, detector box, R_exp + R_yolo + R_hit)
# at a large batch. `jaxrobot train --config configs/slayo_gpu.yaml`
env:
  name: TMazeSearch
  pose_source: slam
ppo:
  num_envs: 16384
  rollout_length: 32
  minibatch_size: 32768     # fixed SGD batch: 16 minibatches x 4 epochs per iteration (docs/training.md)
  update_epochs: 4
  learning_rate: 3.0e-4     # not scaled up: a 4x rate stalled at B = 1,024 (docs/training.md)
  value_norm: true          # the one lever that helped at B = 1,024 on the CPU
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.0
  hidden_sizes: [64, 64]
  num_iterations: 60
run:
  seed: 0
  chunk_iterations: 5
  checkpoint_every: 0
  eval_episodes: 4096
  eval_every_episodes: 4096  # the curve's evaluations and eval.json share one 4,096-episode program
  video: false
