#!/bin/sh
# body_stats per step, before the per-step maxima (e22e53f), with plain atomics (mid) and
# with read-first atomics (the checkout): grainwarp study profile_stages in each, twice, in
# one run. Needs worktrees: git worktree add /tmp/wt_old e22e53f; git worktree add
# /tmp/wt_mid 9a84d8f; ln -s ../kernels /tmp/wt_*/grainwarp/kernels
for rep in 1 2; do
for tree in /tmp/wt_old /tmp/wt_mid /work/main; do
  echo "== $tree"; (cd $tree && PYTHONPATH=$tree timeout 300 python -c "import sys; sys.argv=['x']; from grainwarp.studies import profile_stages as p; p.main(['--steps','300'])" 2>/dev/null | grep -E "body_stats|total|steps/s|per step" | head -4)
done; done
