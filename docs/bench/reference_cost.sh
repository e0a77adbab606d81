#!/bin/sh
# CPU cost of the per-step reference-velocity stage and the per-scene v_ref reads
# (d177567) and of the accelerated sweep's new arguments (554e419): `grainwarp bench` of
# the tree before this work (.base/747e621: git archive 747e621 grainwarp kernels) and
# of this one, alternated, in one shell.   sh docs/bench/reference_cost.sh [OUT]
OUT=${1:-results/reference_cost}
mkdir -p "$OUT"
case "$OUT" in /*) ABS=$OUT ;; *) ABS=$PWD/$OUT ;; esac
[ -e .base/747e621/grainwarp/kernels ] || ln -s ../kernels .base/747e621/grainwarp/kernels
for round in 1 2; do
  (cd .base/747e621 && PYTHONPATH=$PWD python -m grainwarp.cli bench --device cpu --sizes 3000 --steps 20 --reps 5 \
      --repro 0 --out "$ABS/before.$round.json") > "$OUT/before.$round.txt" 2>&1
  python -m grainwarp.cli bench --device cpu --sizes 3000 --steps 20 --reps 5 --repro 0 \
      --out "$ABS/after.$round.json" > "$OUT/after.$round.txt" 2>&1
done
tail -n 4 "$OUT"/*.txt
