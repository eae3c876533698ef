# jaxrobot experiment rliac --config configs/rliac_gpu.yaml
# GPU-sized RL-IAC experiment (Craye et al. 2016, Sec. IV-B): 32 runs per strategy, 3600 s (the
# planner's horizon), the paper's episodic Q-learning planner (1000 simulated episodes per decision,
# gamma 0.1 per action), the paper-style navigation graph (4 roughly equally spaced bases per area x
# 2 orientations = 32 regions, 8 per area: R-MAX ends after 96 frames), 50 frames per region at
# poses spread across each region, an evaluation set of 100 frames of any content (empty frames
# included), RL-IAC's epsilon step as a random region and, for the same runs, as a random action
# (results key "RL-IAC (epsilon_move=action)"), and a learner memory sized for the run.
runs: 32
duration_s: 3600.0
eval_every: 60.0
window_s: 500.0
seed: 0
sim:                    # the simulation (jaxrobot.tasks.rliac.RliacSimConfig)
  world_seed: 0
  regions: graph
  bases_per_area: 4
  num_orientations: 2
  distance: euclidean
  frames_per_region: 50
  bank_poses: spread
  camera_width: 64
  camera_height: 48
  seg_remove_supports: false
  ground_truth: interest
  tau: 10
  rmax_samples: 3
  learner: ferns
  trees: 32
  tree_depth: 12
  balance: true
  memory_kind: reservoir
  memory: 65536
  random_features: 256
  samples_per_learn: 512
  steps_per_learn: 16
  batch_size: 256
eval_frames: 100
eval_set: paper
planner: qlearning
gamma: 0.1
time_aware: false
episodes: 1000
horizon_s: 3600.0
max_steps: 64
epsilon: 0.1
epsilon_move: region
epsilon_compare: action
edge_method: edgeboxes
