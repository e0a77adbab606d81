#!/bin/sh
# The second device call of 2026-12-16 (session 6), after `sh .devwarp/b/install.sh`: the
# CUDA tests (the ensemble test and the skip of the CPU-colouring test added since the
# first call), then the 64 x 300 throughput once the columns have settled (2,500 steps of
# warm-up: a settled pile's contacts instead of the rain's). Everything in $OUT/all.tgz.
[ -e grainwarp/kernels ] || ln -s ../kernels grainwarp/kernels
export PYTHONPATH=/tmp/site:$PWD
O=/tmp/o6b; mkdir -p $O
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv > $O/gpu.txt 2>&1
timeout 90 python3 -m pytest -q -p no:cacheprovider tests/test_cuda.py tests/test_checkpoint.py -k cuda > $O/tests_cuda.txt 2>&1
timeout ${THROUGHPUT_S:-100} python3 -m grainwarp.cli study ensemble_throughput --device cuda:0 --replicas 1,64 \
    --grains 300 --steps 300 --warmup 2500 --out $O/ensemble_300_settled.json > $O/ensemble_300_settled.txt 2>&1
tar czf ${OUT:-results}/all.tgz -C $O .
tail -n 3 $O/tests_cuda.txt
tail -n 2 $O/ensemble_300_settled.txt
