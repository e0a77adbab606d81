#!/bin/sh
# The main job's settling column with rolling resistance unused (mu_r = 0): the tree before
# rolling resistance (/tmp/wt_roll, as in rolling_cost.sh) and the checkout, alternated
# (3D twice, 2D three times, 3D with --method gauss_seidel twice), on a machine doing nothing else.
for i in 1 2; do for tree in /tmp/wt_roll "$PWD"; do
  (cd "$tree" && PYTHONPATH="$tree" python -m grainwarp.cli collapse --quiet --settle-only --no-network \
     --out /tmp/roll_cmp/t.h5 --settle-max 0.3 2>/dev/null | grep "steps in" | sed "s|^|3d $(basename "$tree"): |")
done; done
for i in 1 2 3; do for tree in /tmp/wt_roll "$PWD"; do
  (cd "$tree" && PYTHONPATH="$tree" python -m grainwarp.cli collapse --quiet --settle-only --no-network \
     --out /tmp/roll_cmp/t.h5 --dim 2 --aspect 1 --spheres 1 --settle-max 0.3 2>/dev/null \
     | grep "steps in" | sed "s|^|2d $(basename "$tree"): |")
done; done
for i in 1 2; do for tree in /tmp/wt_roll "$PWD"; do
  (cd "$tree" && PYTHONPATH="$tree" python -m grainwarp.cli collapse --quiet --settle-only --no-network \
     --method gauss_seidel --out /tmp/roll_cmp/g.h5 --settle-max 0.3 2>/dev/null | grep "steps in" \
     | sed "s|^|3d gs $(basename "$tree"): |")
done; done
