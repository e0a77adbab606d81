#!/bin/sh
# CPU before/after of the fixed-grain hot-path changes (detection, free velocities): the tree
# before them (.base/e01fe80: git archive e01fe80 grainwarp kernels | tar -x -C .base/e01fe80, then ln -s ../kernels .base/e01fe80/grainwarp/kernels) and
# this one, alternated twice; then: grainwarp study bench_compare OUT/before.1.json,OUT/before.2.json OUT/after.1.json,OUT/after.2.json
mkdir -p ${OUT:-results/bench_fixed_grains}
cd /work/main
for r in 1 2; do
  (cd .base/e01fe80 && PYTHONPATH=$PWD timeout 300 python -m grainwarp.cli bench --device cpu --sizes 3000 --steps 10 --reps 5 --out ${OUT:-results/bench_fixed_grains}/before.$r.json > ${OUT:-results/bench_fixed_grains}/before.$r.txt 2>&1)
  PYTHONPATH=$PWD timeout 300 python -m grainwarp.cli bench --device cpu --sizes 3000 --steps 10 --reps 5 --out ${OUT:-results/bench_fixed_grains}/after.$r.json > ${OUT:-results/bench_fixed_grains}/after.$r.txt 2>&1
done
