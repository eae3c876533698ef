# jaxrobot train: SLAYO-RL's T-maze search (TMazeSearch with jr.make's defaults: odometry pose, geometric
# detector, R_exp + R_yolo + R_hit with the paper's weights), sized for a 2-core CPU.
# Sections: env (keywords of jr.make), ppo (PPOConfig fields), run (see jaxrobot/agents/config.py).
env:
  name: TMazeSearch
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
