#!/bin/sh
# Device calls of 2026-12-16/17 (session 7), after `sh .devwarp/b/install.sh`. Everything in $OUT/all.tgz.
#   PART=1: the CUDA tests, then issue 12's 20,000-rod collapse target (docs/gpu/collapse_target.py:
#           settings forked from one settled column at the gate opening).
#   PART=2: the 64 x 300 ensemble throughput once settled (2,500 warm-up steps), then `grainwarp bench`
#           of the tree before the local solver's grazing/scaling change (.base/1029140) against this one.
[ -e grainwarp/kernels ] || ln -s ../kernels grainwarp/kernels
export PYTHONPATH=/tmp/site:$PWD
O=/tmp/o7_${PART:-1}; mkdir -p $O
t0=$(date +%s)
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv > $O/gpu.txt 2>&1
if [ "${PART:-1}" = 1 ]; then
  timeout 100 python3 -m pytest -q -p no:cacheprovider tests/test_cuda.py tests/test_checkpoint.py -k cuda \
      > $O/tests_cuda.txt 2>&1
  echo "tests done at $(( $(date +%s) - t0 )) s" >> $O/times.txt
  timeout $(( ${DEADLINE_S:-570} - ($(date +%s) - t0) )) python3 docs/gpu/collapse_target.py --device cuda:0 \
      --grains 20000 --L0 0.4 --width 0.1 --settle-max 0.4 --quiet --json $O/collapse_target_20k.json \
      --settings ${SETTINGS:-change:1e-4:200=0.2,change:1e-3:100=0.2,law:1e-3:200=0.2,law:1e-2:200:nesterov:flow=0.2,law:1e-2:1000:nesterov:flow=0.2,law:1e-2:200:gauss_seidel:flow=0.03} \
      > $O/collapse_target_20k.txt 2>&1
  echo "target done at $(( $(date +%s) - t0 )) s" >> $O/times.txt
else
  timeout 110 python3 -m grainwarp.cli study ensemble_throughput --device cuda:0 --replicas 1,64 \
      --grains 300 --steps 300 --warmup 2500 --out $O/ensemble_300_settled.json > $O/ensemble_300_settled.txt 2>&1
  echo "throughput done at $(( $(date +%s) - t0 )) s" >> $O/times.txt
  OUT=$O/bench TREES="1029140 ." SIZES=1e4,1e5 REPS=5 DEADLINE_S=$(( ${DEADLINE_S:-570} - ($(date +%s) - t0) )) \
      sh docs/gpu/bench_trees.sh > $O/bench_trees.txt 2>&1
fi
tar czf ${OUT:-results}/all.tgz -C $O .
cat $O/times.txt; tail -n 4 $O/*.txt
