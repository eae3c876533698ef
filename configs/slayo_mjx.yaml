# jaxrobot train: SLAYO-RL's T-maze search on the MJX rigid-body backend (TMazeSearch, backend mjx:
# the robot a 10 kg planar body on velocity servos, docs/mjx.md), with the settings of
# configs/slayo_tmaze.yaml (which reach 0.98 success on the kinematic backend in 1.97M env steps).
# One GPU: `jaxrobot train --config configs/slayo_mjx.yaml` (about 2M env steps).
env:
  name: TMazeSearch
  backend: mjx
ppo:
  num_envs: 256
  rollout_length: 64
  num_minibatches: 8
  update_epochs: 4
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.0
  hidden_sizes: [64, 64]
  num_iterations: 120
run:
  seed: 0
  chunk_iterations: 10
  eval_episodes: 1024
  video: false
