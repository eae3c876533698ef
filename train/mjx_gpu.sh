#!/bin/bash
# Every GPU figure of the MJX backend in one device call (run from the repo root, with .whl carried:
# `../shared/tools/device-wheels.sh` first, on this machine):
#   run(command="bash train/mjx_gpu.sh", carry=[".whl"])
# 1. eval/bench.py: env steps/s of TMazeSearch on both backends side by side, B = 1,024 / 16,384 / 65,536,
#    with compile times and the mjx / kinematic ratio (the lidar parts skipped);
# 2. jaxrobot train --config configs/slayo_mjx.yaml: PPO on the MJX T-maze, success on fresh episodes
#    (eval.json: success_rate, init_s, compile_s).
set -u
cd "$(dirname "$0")/.."
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target .site .whl/*.whl || exit 1
export PYTHONPATH=$PWD/.site:$PWD PYTHONUNBUFFERED=1
OUT=${OUT:-runs}
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
python3 -c "import jax, mujoco; print('jax', jax.__version__, jax.devices(), 'mujoco', mujoco.__version__)"
parts=${@:-bench train}
for p in $parts; do
  echo "=== $p $(date -u +%H:%M:%S)"
  case $p in
    bench) timeout 300 python3 eval/bench.py --skip ours arg mjx xla agreement --backends kinematic mjx \
             --env-sizes 1024 16384 65536 --scan-steps 50 --reps 5 --json $OUT/bench_mjx.json ;;
    train) timeout 280 python3 -m jaxrobot.cli train --config configs/slayo_mjx.yaml --out $OUT/train_mjx \
             --set run.progress=false && cat $OUT/train_mjx/eval.json ;;
    *) echo "unknown part $p" ;;
  esac 2>&1 | grep -v -i warp
done
echo "=== done $(date -u +%H:%M:%S)"
