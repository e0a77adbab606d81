#!/bin/sh
# Device call of 2026-12-17 (session 8), after `sh .devwarp/b/install.sh` and the Dask wheels
# (`pip install --no-index --no-deps --target /tmp/site .devwarp/c/*.whl`). Everything in $OUT/all.tgz.
#   1. where a solver iteration's time goes in the 20,000-rod collapse (docs/gpu/iteration_cost.py);
#   2. the CUDA tests in full (tests/test_cuda.py, the checkpoint's CUDA cases, the sweep on the GPU);
#   3. (BENCH=1) `grainwarp bench` of the tree before session 7's hot-path changes (.base/747e621) against this one.
[ -e grainwarp/kernels ] || ln -s ../kernels grainwarp/kernels
export PYTHONPATH=/tmp/site:$PWD
O=/tmp/o8; mkdir -p $O
t0=$(date +%s)
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv > $O/gpu.txt 2>&1
timeout ${COST_S:-150} python3 docs/gpu/iteration_cost.py --device cuda:0 --grains 20000 --L0 0.4 --width 0.1 \
    --settle-max 0.4 --quiet --json $O/iteration_cost_20k.json > $O/iteration_cost_20k.txt 2>&1
echo "iteration cost rc $? at $(( $(date +%s) - t0 )) s" >> $O/times.txt
timeout ${TESTS_S:-240} python3 -m pytest -q -p no:cacheprovider tests/test_cuda.py tests/test_checkpoint.py -k cuda \
    > $O/tests_cuda.txt 2>&1
echo "tests rc $? at $(( $(date +%s) - t0 )) s" >> $O/times.txt
if [ "${BENCH:-1}" = 1 ]; then
  OUT=$O/bench TREES="747e621 ." SIZES=1e4,1e5 REPS=5 DEADLINE_S=$(( ${DEADLINE_S:-570} - ($(date +%s) - t0) )) \
      sh docs/gpu/bench_trees.sh > $O/bench_trees.txt 2>&1
  echo "bench done at $(( $(date +%s) - t0 )) s" >> $O/times.txt
fi
tar czf ${OUT:-results}/all.tgz -C $O .
cat $O/times.txt; tail -n 4 $O/*.txt
