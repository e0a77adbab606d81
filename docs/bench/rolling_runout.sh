#!/bin/sh
# Runout of a 2D column of 200 disks with and without rolling resistance, 16 seeds each
# (16 separate runs of the main job, one after the other: not yet replicas in one launch).
#   sh docs/bench/rolling_runout.sh > /tmp/rolling_runout.txt && python docs/bench/rolling_runout.py /tmp/rolling_runout.txt
mkdir -p /tmp/rr
for mu_r in 0 0.1; do
  for seed in $(seq 0 15); do
    line=$(python -m grainwarp.cli collapse --dim 2 --aspect 1 --spheres 1 --grains 200 --L0 0.04 --mu-r $mu_r \
           --seed $seed --settle-max 0.4 --run-max 1.0 --quiet --no-network --out /tmp/rr/r_${mu_r}_$seed.h5 2>/dev/null | tail -1)
    echo "$mu_r $seed $line"
  done
done
