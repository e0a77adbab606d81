#!/bin/sh
# One device call of 2026-12-16 (session 6), after `sh .devwarp/b/install.sh`: the CUDA
# tests (the CPU checkpoint loaded on CUDA included), the ensemble throughput targets of
# issue 14 (64 x 300 rods against one column; 256 x 1,700 rods against one), a CUDA
# ensemble whose scenes 0 and 3 are run again alone and compared bit for bit, then the
# 10,000-rod soak of issue 13 with the time left. Results under $OUT.
[ -e grainwarp/kernels ] || ln -s ../kernels grainwarp/kernels
export PYTHONPATH=/tmp/site:$PWD
OUT=${OUT:-results/gpu}
mkdir -p "$OUT"
t0=$(date +%s)
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv > "$OUT/gpu.txt" 2>&1
timeout 100 python3 -m pytest -q -p no:cacheprovider tests/test_cuda.py tests/test_checkpoint.py -k cuda \
    > "$OUT/tests_cuda.txt" 2>&1
echo "tests done at $(( $(date +%s) - t0 )) s" >> "$OUT/times.txt"
timeout 90 python3 -m grainwarp.cli study ensemble_throughput --device cuda:0 --replicas 1,64 --grains 300 \
    --steps 300 --warmup 100 --out "$OUT/ensemble_300.json" > "$OUT/ensemble_300.txt" 2>&1
echo "64x300 done at $(( $(date +%s) - t0 )) s" >> "$OUT/times.txt"
timeout 150 python3 -m grainwarp.cli study ensemble_throughput --device cuda:0 --replicas 1,256 --grains 1700 \
    --L0 0.1 --width 0.05 --steps 100 --warmup 50 --out "$OUT/ensemble_1700.json" > "$OUT/ensemble_1700.txt" 2>&1
echo "256x1700 done at $(( $(date +%s) - t0 )) s" >> "$OUT/times.txt"
timeout 80 python3 -m grainwarp.cli study ensemble --device cuda:0 --replicas 4 --grains 300 --settle-max 0.3 \
    --run-max 0.2 --check-alone 0,3 --quiet --out "$OUT/ensemble_check.json" > "$OUT/ensemble_check.txt" 2>&1
echo "check done at $(( $(date +%s) - t0 )) s" >> "$OUT/times.txt"
left=$(( ${DEADLINE_S:-560} - ($(date +%s) - t0) ))
timeout $left python3 -m grainwarp.cli study soak --device cuda:0 --grains 10000 --L0 0.2 --width 0.2 \
    --steps 100000 --every 5000 --out "$OUT/soak_gpu.json" > "$OUT/soak_gpu.txt" 2>&1
echo "soak done at $(( $(date +%s) - t0 )) s" >> "$OUT/times.txt"
tail -2 "$OUT"/*.txt
