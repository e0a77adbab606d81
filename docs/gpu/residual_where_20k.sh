#!/bin/sh
# Issue 12: where the 20,000-rod collapse's step residual lies, and how many sweeps of each
# method reach the default tolerance (docs/bench/residual_where.py) on the target's column
# (docs/gpu/issue12.sh PART=3: 20,000 rods, L0 0.4 m, channel 0.1 m). After
# `sh .devwarp/b/install.sh`. AT: the times after the gate (s); RINGS: the local repair's
# rings ('' : none); LIMIT_S: the script's time limit. Results in $OUT.
set -e
export PYTHONUNBUFFERED=1 PYTHONPATH=/tmp/site:$PWD
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv > "$OUT/card.txt" || true
timeout "${LIMIT_S:-560}" python3 docs/bench/residual_where.py --device cuda:0 --grains 20000 --L0 0.4 --width 0.1 \
    --at "${AT:-0.01,0.05,0.1}" --sweeps 200,1000 --rings "${RINGS-0,2}" \
    --history-at 200,500,1000,2000,5000,10000,20000 --json "$OUT/residual_where_20k.json" \
    2>&1 | grep -v "^Module" | tee "$OUT/residual_where_20k.log"
