# jaxrobot train: PPO on ObjectSearch on one GPU (H100): thousands of envs, ~13M env steps. Same task as
# configs/object_search.yaml; an episode is the GPU informed-search budget (120 s = 480 steps at dt 0.25 s).
# Training worlds: 256 apartments from bank_seed 0 (the experiment's apartments, bank_seed 1000, are unseen).
#   jaxrobot train --config configs/object_search_gpu.yaml --out DIR
#   jaxrobot experiment informed-search --config configs/informed_search_gpu.yaml --set ppo_run=DIR
# Not yet run (no GPU session so far); sizes follow the ObjectSearch GPU experiments (batch 1024-2048).
env:
  name: ObjectSearch
  bank_size: 256
  bank_seed: 0
  episode_length: 480
  w_correct: 1.0
  w_fp: 0.5
  step_penalty: 0.0
ppo:
  num_envs: 2048
  rollout_length: 32
  num_minibatches: 8
  update_epochs: 4
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.0
  hidden_sizes: [128, 128]
  num_iterations: 200
run:
  seed: 0
  chunk_iterations: 10
  checkpoint_every: 1
  eval_episodes: 2048
  video: false
