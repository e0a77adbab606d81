#!/bin/sh
# Device call 2 of 2026-12-17 (session 11): time to an answer and the halos of the
# several-GPU plan on the million-rod collapse. The engine's default solver
# (SolverSettings(): law-residual stop at tol 1e-3, cap 200 sweeps), re-sorted every 500
# steps, halos of 2, 4 and 8 equal-count slabs along x per chunk; cut at WALL_S. $OUT.
[ -e grainwarp/kernels ] || ln -s ../kernels grainwarp/kernels
export PYTHONUNBUFFERED=1 PYTHONPATH=/tmp/site:$PWD
O=${OUT:-results/gpu11b}; mkdir -p $O
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv > $O/gpu.txt 2>&1
timeout $(( ${WALL_S:-420} + 120 )) python3 -m grainwarp.cli study million --device cuda:0 --solver default \
   --steps 5000 --chunk 250 --reorder-every 500 --halo-slabs 2,4,8 --wall-limit ${WALL_S:-420} --out $O \
   > $O/million.txt 2>&1
echo "million rc $?" >> $O/million.txt
tail -n 30 $O/million.txt
