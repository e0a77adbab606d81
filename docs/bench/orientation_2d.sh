#!/bin/sh
# 2D columns of 200 rods of aspect 3, 8 replicas (seeds 0..7) per initial orientation, on
# the CPU: the settled and final P(theta) fits and the runout (issue 15, the seed's claim
# that the orientation changes towards one configuration). Writes
# docs/bench/orientation_2d_<orientation>.json.
for o in isotropic lying standing; do
  python -m grainwarp.cli study ensemble --dim 2 --replicas 8 --grains 200 --orientation $o --quiet \
      --out docs/bench/orientation_2d_$o.json 2>/dev/null | grep -v "^wrote"
done
