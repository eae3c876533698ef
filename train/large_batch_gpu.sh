#!/bin/bash
# Every GPU figure of the large-batch training work (docs/training.md), in parts that each fit one
# 10-minute device call. Outputs under $OUT. usage (device): bash train/large_batch_gpu.sh PART
#   throughput  PPO end to end on configs/slayo_gpu.yaml at B = 16,384 and 65,536, with the
#               env / network / update split (eval/ppo_bench.py)
#   gpu-config  jaxrobot train --config configs/slayo_gpu.yaml, seeds 0 1 2: success on 4,096 fresh
#               episodes, wall, init, compile and train seconds (eval.json of each run)
#   tts-small   time to 0.95 success, B = 256 / 1,024 / 4,096, seeds 0 1 2
#   tts-large   time to 0.95 success, B = 16,384 / 65,536, seeds 0 1 2
#   pixels      the depth-image policy: frames/s at B = 4,096 and one training run to success
set -u
part=${1:?part: throughput gpu-config tts-small tts-large pixels}
export PYTHONUNBUFFERED=1 PYTHONPATH=${PYTHONPATH:-}:$PWD
OUT=${OUT:-runs/large_batch}
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
date -u +%FT%TZ
q() { grep -v -i warp; }
case $part in
  throughput)
    timeout 280 python3 eval/ppo_bench.py 16384 65536 --config configs/slayo_gpu.yaml --iters 5 2>&1 | q ;;
  gpu-config)
    for s in 0 1 2; do
      timeout 180 python3 -m jaxrobot.cli train --config configs/slayo_gpu.yaml --out $OUT/gpu_seed$s \
        --set run.seed=$s --set run.progress=false --set run.compile_cache=$OUT/xla 2>&1 | q | tail -2
      python3 -c "import json,sys; d=json.load(open('$OUT/gpu_seed$s/eval.json')); print('seed $s', {k: d.get(k) for k in ('success_rate','wall_s','train_wall_s','init_s','compile_s','env_steps','env_steps_per_s')})"
    done ;;
  tts-small)
    timeout 560 python3 train/time_to_success.py --config configs/slayo_gpu.yaml --batch 256 1024 4096 \
      --seeds 0 1 2 --target 0.95 --eval-episodes 4096 --chunk 5 --max-wall 60 --out $OUT/tts_small 2>&1 | q ;;
  tts-large)
    timeout 560 python3 train/time_to_success.py --config configs/slayo_gpu.yaml --batch 16384 65536 \
      --seeds 0 1 2 --target 0.95 --eval-episodes 4096 --chunk 5 --max-wall 80 --out $OUT/tts_large 2>&1 | q ;;
  pixels)
    timeout 200 python3 eval/ppo_bench.py 4096 --config configs/slayo_pixels_gpu.yaml --iters 3 2>&1 | q
    timeout 350 python3 -m jaxrobot.cli train --config configs/slayo_pixels_gpu.yaml --out $OUT/pixels \
      --set run.progress=false 2>&1 | q | tail -2 ;;
  *) echo "unknown part $part"; exit 2 ;;
esac
date -u +%FT%TZ
