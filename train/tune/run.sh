#!/bin/bash
# usage (device): bash train/tune/run.sh t_base t_wide ...   -> $OUT/<name>/ and a per-iteration success summary
for n in "$@"; do
  echo "=== $n $(date -u +%H:%M:%S)"
  timeout ${TUNE_TIMEOUT:-200} python3 -m jaxrobot.cli train --config train/tune/$n.yaml --out $OUT/$n 2>&1 | tail -2
  python3 train/tune/summary.py $OUT/$n
done
