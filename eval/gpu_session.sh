#!/bin/bash
# The GPU benchmarks and experiments still missing from docs/benchmarks.md, in priority order, each
# under its own timeout, outputs under $OUT (device tool); the training runs are in
# train/gpu_session.sh. usage (device): bash eval/gpu_session.sh [1|2]
set -u
part=${1:-1}
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
python3 -c "import jax; print('jax', jax.__version__, jax.devices())" 2>&1 | grep -v warp
run() { local t=$1; shift; echo "=== $(date -u +%H:%M:%S) $*"; ( time timeout "$t" "$@" ) 2>&1 | grep -v -i warp; }
if [ "$part" = 1 ]; then
  run 130 python3 eval/render_bench.py 4096 16384                                   # render throughput
  run 100 python3 eval/ppo_bench.py 16384 65536 --iters 5 --rollout 32              # PPO throughput
else
  run 90 python3 eval/ppo_bench.py 4096 --iters 3 --rollout 32 --set 'obs_images=[depth]'   # CNN path
  run 150 python3 -m jaxrobot.cli experiment rliac --config configs/rliac_gpu.yaml --out $OUT/rliac_gpu
  run 120 python3 -m jaxrobot.cli experiment informed-search --config configs/informed_search_gpu.yaml --out $OUT/is_gpu
  run 120 python3 -m jaxrobot.cli experiment curious-george --config configs/curious_george_gpu.yaml --out $OUT/cg_gpu
fi
echo "=== done $(date -u +%H:%M:%S)"
