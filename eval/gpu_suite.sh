#!/bin/bash
# All GPU benchmarks of docs/benchmarks.md in one device call (each part under its own timeout).
# usage (device): bash eval/gpu_suite.sh [parts...]   parts: render mapping ppo perception seg train
set -u
parts=${@:-render mapping ppo perception seg train}
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
python3 -c "import jax; print('jax', jax.__version__, jax.devices())"
for p in $parts; do
  echo "=== $p $(date -u +%H:%M:%S)"
  case $p in
    render) timeout 150 python3 eval/render_bench.py 4096 16384 ;;
    mapping) timeout 90 python3 eval/mapping_bench.py 1024 16384; timeout 60 python3 eval/mapping_bench.py 16384 --mode hard ;;
    ppo) timeout 150 python3 eval/ppo_bench.py 16384 65536 --iters 5 --rollout 32 ;;
    perception) timeout 60 python3 eval/perception_bench.py 4096 ;;
    seg) timeout 60 python3 eval/segmentation_bench.py 1024 ;;
    train) timeout 200 python3 -m jaxrobot.cli train --config configs/slayo_gpu.yaml --out $OUT/train_gpu --set run.progress=false ;;
  esac
done
echo "=== done $(date -u +%H:%M:%S)"
