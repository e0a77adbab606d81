#!/bin/sh
# `grainwarp bench` of several trees on one card, in turn, round after round until a
# deadline (compare the JSONs afterwards with `grainwarp study bench_compare A.1.json,A.2.json
# head.1.json,head.2.json --markdown`). The older trees live in .base/NAME (listed in .git/info/exclude and carried):
#   for c in b57dac0 9a84d8f f587660; do mkdir -p .base/$c && git archive $c grainwarp kernels | tar -x -C .base/$c; done
# Needs Warp in /tmp/site (../shared/device/README.md). Results under $OUT.
#   TREES="b57dac0 ." SIZES=1e4,1e5,1e6 DEADLINE_S=520 sh docs/gpu/bench_trees.sh
set -u
OUT=${OUT:-results/gpu}
SIZES=${SIZES:-1e4,1e5,1e6}
TREES=${TREES:-b57dac0 .}
mkdir -p "$OUT"
case "$OUT" in /*) ABS=$OUT ;; *) ABS=$PWD/$OUT ;; esac
nvidia-smi --query-gpu=name,driver_version,memory.total,clocks.max.memory --format=csv > "$OUT/gpu.txt" 2>&1
[ -e grainwarp/kernels ] || ln -s ../kernels grainwarp/kernels
for t in $TREES; do [ "$t" = . ] || [ -e .base/$t/grainwarp/kernels ] || ln -s ../kernels .base/$t/grainwarp/kernels; done
name() { [ "$1" = . ] && echo head || echo "$1"; }
dir() { [ "$1" = . ] && echo . || echo ".base/$1"; }
start=$(date +%s)
round=1
while :; do
  for t in $TREES; do
    now=$(date +%s)
    left=$(( ${DEADLINE_S:-520} - (now - start) ))
    [ $left -lt 60 ] && break 2
    n=$(name $t)
    (cd "$(dir $t)" && PYTHONPATH=/tmp/site:$PWD timeout $left python3 -m grainwarp.cli bench --device cuda:0 \
        --sizes "$SIZES" --reps "${REPS:-10}" --out "$ABS/$n.$round.json") > "$OUT/$n.$round.txt" 2>&1
    echo "round $round $n: rc $? at $(( $(date +%s) - start )) s"
  done
  round=$((round + 1))
done
ls "$OUT"
