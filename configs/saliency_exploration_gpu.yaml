# jaxrobot train: SaliencyExploration (see saliency_exploration.yaml) at the RL-IAC experiment's size
# for a GPU: the 2 m grid graph (72 regions), 64 x 48 camera, 6 frames per region, 1500 s budget.
env:
  name: SaliencyExploration
  reward: lp
  budget_s: 1500.0
  episode_length: 1600
  sim:
    regions: grid
    cell_size: 2.0
    num_orientations: 2
    frames_per_region: 6
    camera_width: 64
    camera_height: 48
    random_features: 128
    memory: 2048
    samples_per_learn: 256
    batch_size: 128
    lr: 0.01
ppo:
  num_envs: 512
  rollout_length: 64
  num_minibatches: 8
  update_epochs: 4
  learning_rate: 3.0e-4
  gamma: 0.97
  gae_lambda: 0.95
  ent_coef: 0.01
  hidden_sizes: [256, 256]
  num_iterations: 300
run:
  seed: 0
  chunk_iterations: 10
  eval_episodes: 256
  video: false
