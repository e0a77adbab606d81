#!/bin/sh
# The GPU runs behind issue 13's figures, in one call on the device machine after
# `sh .devwarp/b/install.sh` (see ../shared/device/README.md). Results under $OUT:
# the CUDA tests (the checkpoint written on the CPU, shipped in tests/data/checkpoint,
# loaded on CUDA: the machine has no CPU compiler for Warp) and the soak of a 10,000-rod
# pile for 100,000 steps (device and host memory, energy, overlaps, walls).
[ -e grainwarp/kernels ] || ln -s ../kernels grainwarp/kernels
export PYTHONPATH=/tmp/site:$PWD
OUT=${OUT:-results/gpu}
mkdir -p "$OUT"
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv > "$OUT/gpu.txt" 2>&1
timeout ${TESTS_S:-120} python3 -m pytest -q -p no:cacheprovider tests/test_cuda.py tests/test_checkpoint.py -k cuda \
    > "$OUT/tests_cuda.txt" 2>&1
timeout ${SOAK_S:-400} python3 -m grainwarp.cli study soak --device cuda:0 --grains 10000 --L0 0.2 --width 0.2 \
    --steps ${SOAK_STEPS:-100000} --every 5000 --out "$OUT/soak_gpu.json" > "$OUT/soak_gpu.txt" 2>&1
tail -3 "$OUT/tests_cuda.txt" "$OUT/soak_gpu.txt"
