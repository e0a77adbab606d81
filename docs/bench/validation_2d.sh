#!/bin/sh
# A first look at the 2D sphere (disk) baseline against the published runout laws
# (../shared/data/collapse_laws.md): 4 replicas per column aspect ratio, disks of sizes
# +-20 %, L0 = 12 d, without and with rolling resistance; then the chart.
#   sh docs/bench/validation_2d.sh [OUT]   (about an hour on one CPU core)
OUT=${1:-results/validation_2d}
mkdir -p "$OUT"
for MU_R in 0 0.1; do
  for A in 0.5 1 2 4 8; do
    grainwarp collapse --dim 2 --aspect 1 --spheres 1 --L0 0.06 --column-aspect $A --size-spread 0.2 \
        --mu-r $MU_R --replicas 4 --settle-max 1.0 --run-max 1.5 --quiet --out "$OUT/mu_r${MU_R}_a$A.h5"
  done
done
python docs/bench/validation_2d.py "$OUT"/*.h5 --out "$OUT/runout_laws.png"
