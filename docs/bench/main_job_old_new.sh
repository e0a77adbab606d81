#!/bin/sh
# The main job before this stop (e22e53f, in a worktree at /tmp/wt_base with
# `ln -s ../kernels grainwarp/kernels`) against the checkout, one after the other, in one run.
for tree in /tmp/wt_base "$PWD"; do
  (cd "$tree" && PYTHONPATH="$tree" python -m grainwarp.cli collapse --quiet --out /tmp/mj_cmp/$(basename "$tree").h5 2>/dev/null \
     | grep -E "^runout|steps in" | sed "s|^|$(basename "$tree"): |")
done
