# Tuning sweep for the CPU default (jaxrobot train): the packaged slayo_tmaze env and PPO shape,
# PPO hyperparameters vmapped as sweep settings x 8 seeds (run on a GPU: train/tune/run.sh).
env:
  name: TMazeSearch
ppo:
  num_envs: 256
  rollout_length: 64
  num_minibatches: 16
  update_epochs: 8
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.0
  hidden_sizes: [64, 64]
  num_iterations: 300
run: {seed: 0, chunk_iterations: 25, checkpoint_every: 0, eval_episodes: 1024, video: false, tensorboard: false, progress: false}
sweep:
  seeds: 8
  settings:
    lr3e-4: {learning_rate: 3.0e-4}
    lr1e-3: {learning_rate: 1.0e-3}
    lr1e-3_ent3e-3: {learning_rate: 1.0e-3, ent_coef: 0.003}
    lr1e-3_g995: {learning_rate: 1.0e-3, gamma: 0.995}
