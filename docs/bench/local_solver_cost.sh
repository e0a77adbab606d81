#!/bin/sh
# The main job's settling column (0.3 s), rods and single spheres, the tree before the
# local-solver change (a worktree of 1029140 at /tmp/wt_ens, as in
# ensemble_off_alternated.sh) and the checkout, alternated twice.
mkdir -p /tmp/ens_cmp
for kind in "" "--aspect 1 --spheres 1"; do for i in 1 2; do for tree in /tmp/wt_ens "$PWD"; do
  (cd "$tree" && PYTHONPATH="$tree" python -m grainwarp.cli collapse --quiet --settle-only --no-network $kind \
     --out /tmp/ens_cmp/t.h5 --settle-max 0.3 2>/dev/null | grep "steps in" | sed "s|^|${kind:-rods} $(basename "$tree"): |")
done; done; done
