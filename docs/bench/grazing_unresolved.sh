#!/bin/sh
# Unresolved local solves in a sphere column (issue 12, item 5), the tree before the
# grazing closed form (a worktree of 1029140 at /tmp/wt_ens, as in
# ensemble_off_alternated.sh) and the checkout, one after the other: the main job's
# command with single spheres, 1,000 of them.
for tree in /tmp/wt_ens "$PWD"; do
  (cd "$tree" && PYTHONPATH="$tree" python -m grainwarp.cli collapse --quiet --no-network --aspect 1 --spheres 1 \
     --grains 1000 --L0 0.08 --settle-max 0.5 --run-max 0.6 --out /tmp/sph.h5 2>/dev/null \
     | grep "steps in\|local-solver paths" | sed "s|^|$(basename "$tree"): |")
done
