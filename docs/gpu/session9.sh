#!/bin/sh
# Device calls of 2026-12-17 (session 9), after `sh .devwarp/b/install.sh` and the Dask wheels
# (`pip install --no-index --no-deps --target /tmp/site .devwarp/c/*.whl`). Results in $OUT.
#   PART=1: the CUDA tests (tests/test_cuda.py, the checkpoint's CUDA case), then the 3D validation
#           sweep (docs/gpu/validation_3d.toml) until the call's deadline;
#   PART=2, 3: the same sweeps go on (a sweep resumes its cut points from their checkpoints in /tmp,
#           which stays while the machine is warm), 3D first, then 2D (docs/gpu/validation_2d.toml).
# Each call ends by gathering what finished (docs/gpu/gather_points.py) into $OUT.
[ -e grainwarp/kernels ] || ln -s ../kernels grainwarp/kernels
export PYTHONPATH=/tmp/site:$PWD PYTHONUNBUFFERED=1
O=/tmp/o9_${PART:-1}; mkdir -p $O
t0=$(date +%s)
left() { echo $(( ${DEADLINE_S:-560} - ($(date +%s) - t0) )); }
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv > $O/gpu.txt 2>&1
if [ "${PART:-1}" = 1 ]; then
  timeout ${TESTS_S:-170} python3 -m pytest -q -p no:cacheprovider tests/test_cuda.py tests/test_checkpoint.py -k cuda \
      > $O/tests_cuda.txt 2>&1
  echo "tests rc $? at $(( $(date +%s) - t0 )) s" >> $O/times.txt
fi
for dim in 3 2; do
  [ "$(left)" -gt 40 ] || break
  [ "$dim" = 2 ] && [ "${PART:-1}" = 1 ] && break
  timeout $(( $(left) - 25 )) python3 -m grainwarp.cli sweep docs/gpu/validation_${dim}d.toml --out /tmp/v${dim}d \
      --workers ${WORKERS:-2} >> $O/sweep_${dim}d.txt 2>&1
  echo "sweep ${dim}d rc $? at $(( $(date +%s) - t0 )) s" >> $O/times.txt
done
for dim in 3 2; do
  [ -d /tmp/v${dim}d ] || continue
  python3 docs/gpu/gather_points.py /tmp/v${dim}d $O/points_${dim}d.h5 >> $O/times.txt 2>&1
  for f in sweep.csv sweep_summary.csv; do [ -f /tmp/v${dim}d/$f ] && cp /tmp/v${dim}d/$f $O/${dim}d_$f; done
done
tar czf ${OUT:-results}/all.tgz -C $O .
cat $O/times.txt; tail -n 3 $O/*.txt
