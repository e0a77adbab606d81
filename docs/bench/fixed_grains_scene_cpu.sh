#!/bin/sh
# CPU before/after of "fixed grains off the hot path" (a fixed grain's sphere owns no contact
# and skips its query; the gather runs over the mobile bodies): the tree before it
# (.base/d5dadf0: git archive d5dadf0 grainwarp kernels | tar -x -C .base/d5dadf0, then
# ln -s ../kernels .base/d5dadf0/grainwarp/kernels) and this one, alternated REPS times, on
# three settle-only main jobs of the same rain: a lifted gate (a plate of fixed spheres),
# a glued floor, and the plain column (no fixed grain: the change must cost nothing there).
# Prints one line per run: tree, scene, steps, seconds (the main job's own step timing).
OUT=${OUT:-results/bench_fixed_scene}; mkdir -p $OUT
COMMON="--dim 3 --grains ${GRAINS:-40} --L0 0.03 --settle-max ${SETTLE:-0.1} --settle-only --frame-every 0.01 --no-network --quiet"
for r in $(seq ${REPS:-2}); do
  for tree in .base/d5dadf0 .; do
    for scene in "gate:--gate lift" "glued:--floor glued" "plain:"; do
      name=${scene%%:*}; opts=${scene#*:}
      (cd $tree && PYTHONPATH=$PWD python -m grainwarp.cli collapse $COMMON $opts --out $OLDPWD/$OUT/$name.h5 --overwrite \
          > $OLDPWD/$OUT/run.txt 2>&1)
      python - "$tree" "$name" "$OUT/$name.h5" <<'P'
import sys, h5py
with h5py.File(sys.argv[3]) as f:
    a = f["results"].attrs
    print(sys.argv[1], sys.argv[2], int(a["steps"]), round(float(a["wall_seconds"]), 2),
          round(float(a["contact_iterations_per_second"]), 0))
P
    done
  done
done
