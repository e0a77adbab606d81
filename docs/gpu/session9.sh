#!/bin/sh
# Device calls of 2026-12-17 (session 9), after `sh .devwarp/b/install.sh` and the Dask wheels
# (`pip install --no-index --no-deps --target /tmp/site .devwarp/c/*.whl`). Results in $OUT.
#   PART=1: the CUDA tests (tests/test_cuda.py, the checkpoint's CUDA case); then, in every part,
#   the sweeps of $SWEEPS (default: docs/gpu/validation_3d.toml, then docs/gpu/repose_3d.toml) until
#   the call's deadline. A later call on the same warm machine goes on with them: a sweep skips its
#   finished points and resumes its cut ones from their checkpoints in /tmp.
#   BENCH_TREES="4423931 .": first `grainwarp bench` of those trees (.base/NAME carried) at BENCH_SIZES.
# Each call ends by gathering what finished (docs/gpu/gather_points.py) into $OUT.
[ -e grainwarp/kernels ] || ln -s ../kernels grainwarp/kernels
export PYTHONPATH=/tmp/site:$PWD PYTHONUNBUFFERED=1
O=/tmp/o9_${PART:-1}; mkdir -p $O
t0=$(date +%s)
left() { echo $(( ${DEADLINE_S:-560} - ($(date +%s) - t0) )); }
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv > $O/gpu.txt 2>&1
if [ "${PART:-1}" = 1 ]; then
  if [ "${TESTS_BG:-0}" = 1 ]; then  # the tests beside the sweeps (one GPU shared), when time is short
    (timeout ${TESTS_S:-170} python3 -m pytest -q -p no:cacheprovider tests/test_cuda.py tests/test_checkpoint.py -k cuda \
        > $O/tests_cuda.txt 2>&1; echo "tests rc $? at $(( $(date +%s) - t0 )) s" >> $O/times.txt) &
  else
    timeout ${TESTS_S:-170} python3 -m pytest -q -p no:cacheprovider tests/test_cuda.py tests/test_checkpoint.py -k cuda \
        > $O/tests_cuda.txt 2>&1
    echo "tests rc $? at $(( $(date +%s) - t0 )) s" >> $O/times.txt
  fi
fi
if [ -n "${BENCH_TREES:-}" ]; then  # e.g. BENCH_TREES="4423931 ." (the tree before the box-fitted hash grid)
  OUT=$O/bench TREES="$BENCH_TREES" SIZES=${BENCH_SIZES:-1e6,3e6} REPS=3 DEADLINE_S=${BENCH_S:-200} \
      sh docs/gpu/bench_trees.sh > $O/bench_trees.txt 2>&1
  echo "bench done at $(( $(date +%s) - t0 )) s" >> $O/times.txt
fi
for name in ${SWEEPS:-validation_3d repose_3d}; do
  [ "$(left)" -gt 60 ] || break
  timeout $(( $(left) - 25 )) python3 -m grainwarp.cli sweep docs/gpu/$name.toml --out /tmp/$name \
      --workers ${WORKERS:-2} >> $O/sweep_$name.txt 2>&1
  echo "sweep $name rc $? at $(( $(date +%s) - t0 )) s" >> $O/times.txt
done
wait
for name in validation_3d repose_3d validation_2d; do
  [ -d /tmp/$name ] || continue
  python3 docs/gpu/gather_points.py /tmp/$name $O/points_$name.h5 >> $O/times.txt 2>&1
  for f in sweep.csv sweep_summary.csv; do [ -f /tmp/$name/$f ] && cp /tmp/$name/$f $O/${name}_$f; done
done
tar czf ${OUT:-results}/all.tgz -C $O .
cat $O/times.txt; tail -n 3 $O/*.txt
