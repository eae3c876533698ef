# The paper's own training settings (SLAYO-RL, Section IV): learning rate 3e-4, batch 2048, RMSprop,
# SLAM pose in the state. Its discount "0.095" is read as a typo for 0.95 / 0.99 (0.095 gives a
# horizon of about one step and nothing learns); gamma is a config like any other.
env:
  name: TMazeSearch
  pose_source: slam
ppo:
  num_envs: 32
  rollout_length: 64           # 32 x 64 = 2048 env steps per update batch, as in the paper
  num_minibatches: 32          # minibatches of 64, SB3's default
  update_epochs: 10            # SB3's default
  learning_rate: 3.0e-4
  optimizer: rmsprop
  gamma: 0.99
  gae_lambda: 0.95
  hidden_sizes: [64, 64]
  num_iterations: 1500         # about 3M env steps
run:
  seed: 0
  chunk_iterations: 50
  eval_episodes: 1024
