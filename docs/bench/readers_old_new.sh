#!/bin/sh
# Old against new: the Siconos .dat reader on one-line files of 20,000 / 40,000 / 80,000
# contacts, and the rod mass properties for 300 / 1000 / 3000 spheres, in one run.
# The old code is taken from commit e22e53f (before issue 13). Run from the checkout root:
#   sh docs/bench/readers_old_new.sh [--new-only]
set -e
D=$(mktemp -d)
git show e22e53f:grainwarp/fclib.py | sed 's/^from \. import fclib_solvers/from grainwarp import fclib_solvers/; s/^from \.problems import/from grainwarp.problems import/' > "$D/old_fclib.py"
git show e22e53f:grainwarp/shapes.py > "$D/old_shapes.py"
OLD="$D" python3 docs/bench/readers_old_new.py "$@"
rm -rf "$D"
