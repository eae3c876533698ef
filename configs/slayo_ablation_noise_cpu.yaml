# CPU-sized SLAYO-RL reward ablation under a YOLO-like detector (20 % misses, box jitter 0.1):
# configs/slayo_ablation_noise.yaml (the paper's settings) made to run
# in about 15 minutes on a 2-core machine (docs/slayo.md gives the measured time and load).
# Differences, all for time: odometry pose instead of SLAM; Map_exp from a 4-beam mapping lidar of the
# camera's opening at the true pose (the same 12 m x 12 m MapSize); 3 seeds instead of 16; 20
# iterations, 40,960 env steps per run instead of 1,001,472.
#   jaxrobot train --config configs/slayo_ablation_noise_cpu.yaml --out runs/ablation_noise_cpu
env:
  name: TMazeSearch
  # "The environment was designed in a T format ... the target's position was chosen randomly within
  # some possible positions ... targets were positioned in places where the agent had no direct vision"
  world: t_maze
  world_options: []
  bank_size: 4               # one world per target place (4 places in the arms)
  bank_seed: 0
  robot_radius: 0.15         # not in the paper (a small differential-drive robot)
  max_speed: 0.5             # m/s, not in the paper
  max_turn: 1.5              # rad/s, not in the paper
  # "three readings at an angle of 180 degrees behind, since the agent also can go backward"
  linear_action: signed
  dt: 0.1                    # s per agent step, not in the paper
  substeps: 2
  odom_noise_v: 0.05         # odometry noise: what SLAM has to correct (not in the paper)
  odom_noise_w: 0.05
  odom_noise_drift: 0.02
  # "a set of ten readings at an angle of 120 degrees forward and three readings at an angle of 180
  # degrees behind" (the 13-beam observation lidar; its range is not in the paper)
  lidar_max_range: 4.0
  lidar_noise_std: 0.0
  lidar_dropout: 0.0
  # the mapping lidar feeds Map_exp here (exp_source: mapping), over the camera's opening
  map_beams: 4  # CPU-sized: 4 beams (16 cost 4x the step)
  map_fov: 1.0472
  map_max_range: 4.0         # m, range of the SLAM lidar too (not in the paper)
  map_resolution: 0.1        # m per pixel of the SLAM / exploration maps (not in the paper)
  # "The map built by SLAM consists of a matrix of pixels, where each pixel is worth from 0 to 255,
  # with all values reset to zero at the beginning of each training episode. ... the pixels
  # representing the explored spaces are incremented, increasing gradually to the value of 255."
  exp_increment: 64          # per observation; the increment itself is not in the paper
  # "the weighted sum of all pixels in the map" of SLAM: the exploration map is fed by the SLAM scan
  # placed at the SLAM pose estimate (not by the true pose)
  exp_source: mapping  # CPU-sized: the mapping lidar (the camera's 60 deg) at the true pose feeds Map_exp
  # "BreezySLAM ... with its default settings and a maximum map size of 12m^2". BreezySLAM's map size
  # (MAP_SIZE_METERS) is the side of a square map, so this is read as a 12 m x 12 m map: MapSize of
  # Eq. 1 is its pixel count, (12 / 0.1)^2 = 14,400. (A literal 12 m^2 could not hold the T-maze,
  # which needs a 6.2 m x 5.2 m map.) With the world at the map's centre, observing all of the
  # T-maze's free floor is worth at most about 0.1 in Map_exp.
  exp_map_size: 12.0
  # "The opening angle of the Lidar sensor chosen for the SLAM mapping was close to the horizontal
  # opening angle provided by the camera": the SLAM lidar spans the camera's 60 degrees
  pose_source: odometry  # CPU-sized: dead reckoning instead of SLAM (SLAM costs ~40x a step on the CPU)
  slam_beams: 32
  slam_fov: 1.0472
  slam_levels: [2, 1]
  slam_iters: [3, 3]
  slam_gate: 0.3
  map_method: auto
  map_mode: hard             # the occupancy map's form (counts as the paper's SLAM map; soft: differentiable)
  # "the camera image was processed using the YoLo object detection model to provide the coordinates
  # of the target in the image": here the exact (geometric) box of the target; YOLO's errors are the
  # noise model of configs/slayo_ablation_noise.yaml
  detector: geometric
  # "Figure 3(c), with a resolution of 640x640": a square image; 60 degrees wide (and so 60 high, a
  # Unity camera's default field of view). Height and pitch (not in the paper) are chosen so that the
  # box centre moves toward the bottom centre as the robot approaches, as Fig. 3(c) assumes: R_yolo
  # rises from 2e-5 at 3 m to 9e-4 at contact (docs/slayo.md, "R_yolo against distance").
  camera_width: 64
  camera_height: 64
  camera_hfov: 1.0472
  camera_z: 0.8
  camera_pitch: -0.6
  camera_max_depth: 6.0
  camera_mjx: false        # camera images from the World only (no MJCF others)
  det_jitter: 0.1  # YOLO-like box noise: corner std of 0.1 box sizes
  det_miss_rate: 0.2  # a visible target is missed in 20 % of the frames
  det_false_positive_rate: 0.05  # look-alikes reported in 5 % of frames (the T-maze has none: no effect)
  det_similar_colour: 60.0
  obs_images: []
  # "We concatenated the outputs of the YoLo model, the SLAM mapping, the Lidar sensor, and the
  # robot's linear velocity and angular velocity information to compose each state of the agent"
  obs_box: true
  contact_tolerance: 0.02
  # "the sum of the partial reward R_exp, R_yolo, and R_hit"; "R_hit reward is set to 10";
  # "Each training step was given a penalty of 0.001"
  w_exp: 1.0
  w_yolo: 1.0
  hit_reward: 10.0
  step_penalty: 0.001
  episode_length: 300        # steps (30 s); the paper gives no step limit
  # robot motion: the kinematic backend (the exact swept disc; docs/mjx.md has the MJX rigid-body one)
  backend: kinematic
  physics: {}  # the MJX backend's parameters (defaults; unused on the kinematic backend)
ppo:
  # "For training the agent, we used the PPO algorithm, implemented with the Stable Baselines 3
  # library" with "gamma = 0.095; learning_rate = 0.0003; batch_size = 2048; optimizer_class =
  # torch.optim.RMSprop; other parameters were kept by default". SB3 PPO's defaults follow.
  num_envs: 1                # one Unity environment
  rollout_length: 2048       # SB3 n_steps = 2048
  num_minibatches: 1         # batch_size = 2048 is SB3's minibatch: 2048 / 2048 = 1 per epoch
  minibatch_size: 2048
  update_epochs: 10          # SB3 n_epochs = 10
  learning_rate: 3.0e-4      # "learning_rate = 0.0003", constant (SB3's default schedule)
  lr_schedule: constant
  # "optimizer_class = torch.optim.RMSprop" with no optimizer_kwargs: torch's defaults (alpha 0.99,
  # eps 1e-8 added outside the square root, no momentum); SB3's eps 1e-5 is for Adam only
  optimizer: rmsprop_torch
  loss_convention: sb3       # F.mse_loss value loss, unbiased advantage std, torch's clip_grad_norm_
  encoder: {channels: [16, 32, 32], features: 64, dtype: float32, layout: NHWC, impl: auto}  # image obs only
  gamma: 0.095               # "gamma = 0.095" as printed (0.95 and 0.99 in configs/slayo_ablation.yaml)
  gae_lambda: 0.95           # SB3 default
  clip_eps: 0.2              # SB3 clip_range
  ent_coef: 0.0              # SB3 default
  vf_coef: 0.5               # SB3 default
  max_grad_norm: 0.5         # SB3 default
  hidden_sizes: [64, 64]     # SB3 MlpPolicy: separate 64-64 actor and critic
  activation: tanh           # SB3 MlpPolicy: Tanh
  normalize_obs: false       # SB3 default: no VecNormalize
  num_iterations: 20  # CPU-sized
  distribution: clip         # SB3 DiagGaussian, actions clipped to the box, no tanh (squash_output False)
  init_log_std: 0.0          # SB3 log_std_init = 0, state independent
  clip_value_loss: false     # SB3 clip_range_vf = None
  normalize_advantage: true  # SB3 normalize_advantage = True (per minibatch)
  bootstrap_on_truncation: true  # SB3 adds gamma * V(final obs) on TimeLimit.truncated
  obs_clip: 10.0             # unused (normalize_obs false)
  adam_eps: 1.0e-05          # unused (optimizer rmsprop_torch)
  shuffle_blocks: 0
  reset_slots: 0
  lr_scale: none
  lr_ref_minibatch: 4096
  reward_scale: 1.0
  value_norm: false
  value_norm_decay: 0.0
  out_of_step: false         # every episode starts at step 0, as in SB3's vectorised envs
run:
  seed: 0
  chunk_iterations: 10
  checkpoint_every: 0
  max_checkpoints: 2
  eval_episodes: 1024       # fresh episodes per run (the first 20 are also reported alone, as the paper's)
  eval_seed: 12345
  video: false
  video_steps: 400
  plots: true
  tensorboard: false
  progress: true
  stop_after_chunks: 0
  compile_cache: ""           # no persistent compilation cache
  xla_gpu_autotune_level: -1  # XLA's own GPU autotuning
  eval_every: 10             # fresh-episode curve points (not used by a sweep)
  eval_every_episodes: 256
sweep:
  seeds: 3
  settings:
    r_exp@0.095: {exp: 1.0, yolo: 0.0, gamma: 0.095}
    r_yolo@0.095: {exp: 0.0, yolo: 1.0, gamma: 0.095}
    r_yolo+r_exp@0.095: {exp: 1.0, yolo: 1.0, gamma: 0.095}
    r_exp@0.95: {exp: 1.0, yolo: 0.0, gamma: 0.95}
    r_yolo@0.95: {exp: 0.0, yolo: 1.0, gamma: 0.95}
    r_yolo+r_exp@0.95: {exp: 1.0, yolo: 1.0, gamma: 0.95}
    r_exp@0.99: {exp: 1.0, yolo: 0.0, gamma: 0.99}
    r_yolo@0.99: {exp: 0.0, yolo: 1.0, gamma: 0.99}
    r_yolo+r_exp@0.99: {exp: 1.0, yolo: 1.0, gamma: 0.99}
