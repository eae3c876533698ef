# jaxrobot train: PPO with a curiosity reward on SaliencyExploration (RL-IAC's office world, rooms
# graph, the online saliency learner), sized for a 2-core CPU (a few minutes).
# Pick the reward with --set env.reward=lp|distill|novelty; compare with the RL-IAC planner:
#   jaxrobot experiment rliac-ppo --set 'run_dirs=[DIR]'
env:
  name: SaliencyExploration
  reward: lp            # lp (RL-IAC Eq. 5) | distill (random network distillation prediction error) | novelty (counts on the exploration map)
  budget_s: 300.0       # simulated seconds per episode (the time budget of the comparison)
  episode_length: 400   # step cap (> 300 s / shortest action)
  sim:                  # the RL-IAC simulation (jaxrobot.tasks.rliac.RliacSimConfig)
    regions: rooms
    num_orientations: 2
    frames_per_region: 4
    camera_width: 32
    camera_height: 24
ppo:
  num_envs: 16
  rollout_length: 32
  num_minibatches: 4
  update_epochs: 4
  learning_rate: 3.0e-4
  gamma: 0.95
  gae_lambda: 0.95
  ent_coef: 0.01
  hidden_sizes: [64, 64]
  num_iterations: 150
run:
  seed: 0
  chunk_iterations: 10
  eval_episodes: 16
  eval_every: 50            # fresh-episode curve points (64 episodes each): this env's episodes are costly on a CPU
  eval_every_episodes: 64
  video: false
  tensorboard: false
