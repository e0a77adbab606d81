#!/bin/sh
# One column alone (no ensemble) before and after the ensemble change: the tree before it
# (a worktree of 1029140 at /tmp/wt_ens: `git worktree add /tmp/wt_ens 1029140 && ln -s
# ../kernels /tmp/wt_ens/grainwarp/kernels`) and the checkout, alternated, the main job's
# settling column in 3D and 2D, then the main job whole (its runout: the contact order
# changed, so the last bits of a trajectory do), on a machine doing nothing else.
mkdir -p /tmp/ens_cmp
for i in 1 2 3; do for tree in /tmp/wt_ens "$PWD"; do
  (cd "$tree" && PYTHONPATH="$tree" python -m grainwarp.cli collapse --quiet --settle-only --no-network \
     --out /tmp/ens_cmp/t.h5 --settle-max 0.3 2>/dev/null | grep "steps in" | sed "s|^|3d $(basename "$tree"): |")
done; done
for i in 1 2; do for tree in /tmp/wt_ens "$PWD"; do
  (cd "$tree" && PYTHONPATH="$tree" python -m grainwarp.cli collapse --quiet --settle-only --no-network \
     --out /tmp/ens_cmp/t.h5 --dim 2 --aspect 1 --spheres 1 --settle-max 0.3 2>/dev/null \
     | grep "steps in" | sed "s|^|2d $(basename "$tree"): |")
done; done
for tree in /tmp/wt_ens "$PWD"; do
  (cd "$tree" && PYTHONPATH="$tree" python -m grainwarp.cli collapse --quiet --out /tmp/ens_cmp/m.h5 2>/dev/null \
     | grep -i "runout\|steps in" | sed "s|^|main $(basename "$tree"): |")
done
