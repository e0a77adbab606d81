#!/bin/sh
# One device call of 2026-12-17 (session 10), after `sh .devwarp/b/install.sh` and the Dask wheels
# (`pip install --no-index --no-deps --target /tmp/site .devwarp/c/*.whl`). Results in $OUT.
# Everything at once on one GPU, for a call of DEADLINE_S seconds: the CUDA tests, the 3D
# validation sweep (smallest a first, VWORKERS workers) and the 3D repose sweep (RWORKERS
# workers), each cut at the deadline; then what finished is gathered into $OUT.
[ -e grainwarp/kernels ] || ln -s ../kernels grainwarp/kernels
export PYTHONPATH=/tmp/site:$PWD PYTHONUNBUFFERED=1
O=/tmp/o10; mkdir -p $O
t0=$(date +%s)
D=${DEADLINE_S:-520}
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv > $O/gpu.txt 2>&1
(timeout ${TESTS_S:-200} python3 -m pytest -q -o addopts=-ra -p no:cacheprovider tests/test_cuda.py tests/test_checkpoint.py -k cuda \
    > $O/tests_cuda.txt 2>&1; echo "tests rc $? at $(( $(date +%s) - t0 )) s" >> $O/times.txt) &
sw() {  # name workers
  timeout $(( D - 30 )) python3 -m grainwarp.cli sweep docs/gpu/$1.toml --out /tmp/$1 --workers $2 \
      > $O/sweep_$1.txt 2>&1
  echo "sweep $1 rc $? at $(( $(date +%s) - t0 )) s" >> $O/times.txt
}
sw validation_3d ${VWORKERS:-3} &
sw repose_3d ${RWORKERS:-2} &
wait
nvidia-smi --query-gpu=utilization.gpu,memory.used --format=csv >> $O/gpu.txt 2>&1
for name in validation_3d repose_3d; do
  [ -d /tmp/$name ] || continue
  python3 docs/gpu/gather_points.py /tmp/$name $O/points_$name.h5 >> $O/times.txt 2>&1
  for f in sweep.csv sweep_summary.csv; do [ -f /tmp/$name/$f ] && cp /tmp/$name/$f $O/${name}_$f; done
  find /tmp/$name/points -name result.json | while read f; do d=$(basename $(dirname $f)); cp $f $O/${name}_$d.json; done
done
cp -r $O/. ${OUT:-results}/
cat $O/times.txt; tail -n 3 $O/*.txt
