#!/bin/bash
# All GPU benchmarks of docs/benchmarks.md in one device call (each part under its own timeout).
# usage (device): bash eval/gpu_suite.sh [parts...]
#   parts: mapping ppo tts pixels render perception seg train   (default: mapping ppo)
#   mapping: map update dense vs exact at B = 1,024 / 16,384 and the SLAM env at 1,024 / 16,384 / 65,536
#   ppo:     PPO end to end on configs/slayo_gpu.yaml at 16,384 and 65,536, with its env/network/update split
#   tts:     time to success (0.95 on 4,096 fresh episodes) against batch size, seed 0 (train/time_to_success.py)
#   pixels:  PPO end to end from the depth image at 4,096 (frames/s)
set -u
parts=${@:-mapping ppo}
export PYTHONUNBUFFERED=1 PYTHONPATH=${PYTHONPATH:-}:$PWD
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
python3 -c "import jax; print('jax', jax.__version__, jax.devices())"
for p in $parts; do
  echo "=== $p $(date -u +%H:%M:%S)"
  case $p in
    mapping) timeout 330 python3 eval/mapping_bench.py ;;
    ppo) timeout 200 python3 eval/ppo_bench.py 16384 65536 --config configs/slayo_gpu.yaml --iters 5 ;;
    tts) timeout 300 python3 train/time_to_success.py --batch 1024 4096 16384 --seeds 0 --max-wall 60 --out ${OUT:-runs}/tts ;;
    pixels) timeout 150 python3 eval/ppo_bench.py 4096 --config configs/slayo_gpu.yaml --set 'env.obs_images=[depth]' --iters 3 ;;
    render) timeout 150 python3 eval/render_bench.py 4096 16384 ;;
    perception) timeout 60 python3 eval/perception_bench.py 4096 ;;
    seg) timeout 60 python3 eval/segmentation_bench.py 1024 ;;
    train) timeout 200 python3 -m jaxrobot.cli train --config configs/slayo_gpu.yaml --out ${OUT:-runs}/train_gpu --set run.progress=false ;;
    *) echo "unknown part $p" ;;
  esac 2>&1 | grep -v -i warp
done
echo "=== done $(date -u +%H:%M:%S)"
