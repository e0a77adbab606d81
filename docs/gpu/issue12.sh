#!/bin/sh
# The GPU runs behind BENCHMARKS.md's issue-12 figures, in one call on the device machine
# after `sh .devwarp/b/install.sh` (see ../shared/device/README.md). Results under $OUT.
# PART=1: CUDA tests and the 3D speed-accuracy scenes; PART=2: the 2D pile and the main job;
# PART=3: the 20,000-rod collapse target (steps converged at the law tolerance, wall time
# per simulated second) for each method against the old default stopping at the cap.
[ -e grainwarp/kernels ] || ln -s ../kernels grainwarp/kernels
export PYTHONPATH=/tmp/site:$PWD
OUT=${OUT:-results/gpu}
mkdir -p "$OUT"
SETTINGS=change:1e-4:200,law:1e-3:200,law:1e-3:200:nesterov,law:1e-3:200:gauss_seidel,law:1e-3:1000,law:1e-3:1000:nesterov,law:1e-3:1000:gauss_seidel
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv > "$OUT/gpu.txt" 2>&1
if [ "${PART:-1}" = 1 ]; then
  timeout 150 python3 -m pytest -q -p no:cacheprovider tests/test_cuda.py > "$OUT/test_cuda.txt" 2>&1
  timeout 330 python3 -m grainwarp.cli study speed_accuracy --device cuda:0 --grains 10000 \
      --scenes settled,collapse,tower --steps 10 --every 5 --settings $SETTINGS \
      --out "$OUT/speed_accuracy_gpu_3d" > "$OUT/speed_accuracy_gpu_3d.txt" 2>&1
elif [ "${PART}" = 3 ]; then
  for m in "--stop change --tol 1e-3 --max-iter 100" "--stop law --max-iter 200" \
           "--stop law --max-iter 200 --method nesterov" "--stop law --max-iter 200 --method gauss_seidel"; do
    timeout 140 python3 -m grainwarp.cli collapse --device cuda:0 --grains 20000 --L0 0.4 --width 0.1 \
        --settle-max 0.4 --run-max 0.3 --quiet $m --overwrite --out "$OUT/big.h5" >> "$OUT/collapse_20k.txt" 2>&1
  done
  rm -f "$OUT/big.h5" "$OUT/big.png"
else
  timeout 300 python3 -m grainwarp.cli study speed_accuracy --device cuda:0 --grains 10000 \
      --scenes pile2d --steps 10 --every 5 --settings $SETTINGS \
      --out "$OUT/speed_accuracy_gpu_2d" > "$OUT/speed_accuracy_gpu_2d.txt" 2>&1
  for m in "--stop change" "--stop law --max-iter 200" "--stop law --max-iter 200 --method nesterov" \
           "--stop law --max-iter 200 --method gauss_seidel"; do
    timeout 90 python3 -m grainwarp.cli collapse --device cuda:0 --quiet $m --overwrite --out "$OUT/main.h5" \
        >> "$OUT/main_cuda.txt" 2>&1
  done
  rm -f "$OUT/main.h5" "$OUT/main.png"
fi
