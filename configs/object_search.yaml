# jaxrobot train: PPO on ObjectSearch (find the three known objects in a furnished apartment; issue 8,
# item 4), sized for a 2-core CPU: ~25k env steps, 9 min on a shared 2-core CPU (~150 s of it compile).
# Same sensors, recogniser and reward as `jaxrobot experiment informed-search` uses; an episode is that
# experiment's 90 s budget (360 steps at dt 0.25 s). Training worlds: bank_seed 0 (the experiment's
# apartments, bank_seed 1000, are unseen).
# lr 1e-3 and 8 epochs: the PPO defaults (3e-4, 4) barely moved the policy in this budget (docs/search.md).
# Compare with the hand-designed behaviours on the experiment's apartments:
#   jaxrobot experiment informed-search --set ppo_run=DIR
env:
  name: ObjectSearch
  bank_size: 16
  bank_seed: 0
  episode_length: 360
  w_correct: 1.0
  w_fp: 0.5
  step_penalty: 0.0
ppo:
  num_envs: 32
  rollout_length: 32
  num_minibatches: 4
  update_epochs: 8
  learning_rate: 1.0e-3
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.0
  hidden_sizes: [64, 64]
  num_iterations: 24
run:
  seed: 0
  chunk_iterations: 4
  checkpoint_every: 1
  eval_episodes: 8
  eval_every: 12            # fresh-episode curve points (64 episodes each): this env's episodes are costly on a CPU
  eval_every_episodes: 64
  video: false
  progress: false
