#!/bin/sh
# Cost of rolling resistance, one run on one machine: the main job's column settling
# (3D: 300 rods; 2D: 300 disks) on the tree before rolling resistance (BASE, in a worktree
# at /tmp/wt_roll with `ln -s ../kernels grainwarp/kernels`) and on the checkout with
# --mu-r 0 (no moment arrays: the cost of the unused feature) and --mu-r 0.1.
#   git worktree add /tmp/wt_roll 44eda79 && ln -s ../kernels /tmp/wt_roll/grainwarp/kernels
#   sh docs/bench/rolling_cost.sh
mkdir -p /tmp/roll_cmp
run() {  # tree label args...
  tree=$1; label=$2; shift 2
  (cd "$tree" && PYTHONPATH="$tree" python -m grainwarp.cli collapse --quiet --settle-only --no-network \
     --out /tmp/roll_cmp/$label.h5 "$@" 2>/dev/null | grep -E "^settled column|steps in" | tr '\n' ' ' | sed "s|^|$label: |")
  echo
}
for dimargs in "--dim 3" "--dim 2 --aspect 1 --spheres 1"; do
  d=$(echo $dimargs | cut -c7)
  run /tmp/wt_roll "${d}d_before" $dimargs --settle-max 0.3
  run "$PWD" "${d}d_mu_r_0" $dimargs --settle-max 0.3
  run "$PWD" "${d}d_mu_r_0.1" $dimargs --settle-max 0.3 --mu-r 0.1
done
