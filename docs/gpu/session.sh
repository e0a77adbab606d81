#!/bin/sh
# Every GPU run behind BENCHMARKS.md's GPU figures, in one call on the device machine
# after `sh .devwarp/b/install.sh` (see ../shared/device/README.md). Results under $OUT.
# The package is not installed there (no registry): grainwarp.kernels is a link to kernels/.
[ -e grainwarp/kernels ] || ln -s ../kernels grainwarp/kernels
export PYTHONPATH=/tmp/site:$PWD
OUT=${OUT:-results/gpu}
mkdir -p "$OUT"
nvidia-smi --query-gpu=name,driver_version,memory.total,clocks.max.memory --format=csv > "$OUT/gpu.txt" 2>&1
timeout 240 python3 -m pytest -q -p no:cacheprovider tests/test_cuda.py > "$OUT/test_cuda.txt" 2>&1
timeout 300 python3 -m grainwarp.cli bench --device cuda:0 --sizes 1e3,1e4,3e4,1e5,3e5,1e6,1.25e6 --shuffle-at 1e5 \
    --repro 10000 --out "$OUT/bench_gpu.json" > "$OUT/bench_gpu.txt" 2>&1
timeout 200 python3 -m grainwarp.cli study million --device cuda:0 --steps 501 --out "$OUT" > "$OUT/million.txt" 2>&1
timeout 100 python3 -m grainwarp.cli collapse --device cuda:0 --quiet --out "$OUT/main_cuda.h5" > "$OUT/main_cuda.txt" 2>&1
rm -f "$OUT/main_cuda.h5"
