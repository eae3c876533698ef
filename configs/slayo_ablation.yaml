# The SLAYO-RL reward ablation: the paper's three reward settings (R_hit and the step penalty always
# on) x 8 seeds, trained as ONE vmapped program, evaluated on 2048 fresh episodes per run.
#   jaxrobot train --config configs/slayo_ablation.yaml --out runs/ablation
# Writes curves_reward.png, curves_episode_length.png, final_eval.png, ablation.md, sweep_eval.json.
env:
  name: TMazeSearch
  pose_source: slam      # the paper's state: SLAM pose
  map_beams: 16          # mapping lidar of the camera's field of view
ppo:
  num_envs: 256
  rollout_length: 64
  num_minibatches: 8
  update_epochs: 4
  learning_rate: 3.0e-4
  gamma: 0.99
  hidden_sizes: [64, 64]
  num_iterations: 250     # 4.1M env steps per run
run:
  seed: 0
  chunk_iterations: 50
  checkpoint_every: 0
  eval_episodes: 2048
sweep:
  seeds: 8
  settings:
    r_exp: {exp: 1.0, yolo: 0.0}
    r_yolo: {exp: 0.0, yolo: 1.0}
    r_yolo+r_exp: {exp: 1.0, yolo: 1.0}
