#!/bin/bash
# The GPU training runs of docs/benchmarks.md (SLAYO-RL with SLAM and with odometry poses, the reward
# ablation sweep), each under its own timeout, outputs under $OUT (device tool).
# usage (device): bash train/gpu_session.sh [1|2]
set -u
part=${1:-1}
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
python3 -c "import jax; print('jax', jax.__version__, jax.devices())" 2>&1 | grep -v warp
run() { local t=$1; shift; echo "=== $(date -u +%H:%M:%S) $*"; ( time timeout "$t" "$@" ) 2>&1 | grep -v -i warp; }
if [ "$part" = 1 ]; then
  run 150 python3 -m jaxrobot.cli train --config configs/slayo_gpu.yaml --out $OUT/gpu_slam --set run.progress=false
  # the 3 settings x 3 gamma x 16 seeds ablation checkpoints every chunk: when the device call's limit
  # cuts it, carry $OUT/ablation back and continue with `--resume` in the next call
  run 400 python3 -m jaxrobot.cli train --config configs/slayo_ablation.yaml --out $OUT/ablation --set run.progress=false
else
  run 100 python3 -m jaxrobot.cli train --config configs/slayo_gpu.yaml --out $OUT/gpu_odom --set env.pose_source=odometry --set run.progress=false
fi
echo "=== done $(date -u +%H:%M:%S)"
