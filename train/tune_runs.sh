#!/bin/bash
# Short training runs of TMazeSearch with different reward weights / PPO settings (one line each).
set -u
base="--set run.progress=false --set run.video=false --set run.tensorboard=false --set run.checkpoint_every=0 --set env.episode_length=300 --set ppo.num_iterations=${ITERS:-300}"
i=0
while read -r line; do
  [ -z "$line" ] && continue
  i=$((i+1))
  sets=""; for kv in $line; do sets="$sets --set $kv"; done
  timeout ${RUN_TIMEOUT:-120} python3 -m jaxrobot.cli train --out $OUT/tune$i $base $sets > $OUT/tune$i.log 2>&1
  python3 - "$OUT/tune$i" "$line" <<'PY'
import json, sys
try:
    e = json.load(open(sys.argv[1] + "/eval.json"))
    print(f"{sys.argv[2]:70s} success {e['success_rate']:.3f} len {e['mean_episode_length']:.0f} ret {e['mean_return']:.2f} wall {e['wall_s']:.0f}s sps {e['env_steps_per_s']:.3g}", flush=True)
except Exception as ex:
    print(sys.argv[2], "FAILED", ex, flush=True)
PY
done
