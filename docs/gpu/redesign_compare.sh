#!/bin/sh
# The redesign's "no speed lost" check, in one call on the device machine: `grainwarp bench`
# of the tree before the redesign (in .base/: `mkdir .base && git archive abf5159 grainwarp
# kernels examples/column_collapse.py | tar -x -C .base`, listed in .git/info/exclude and
# carried) and of this tree, alternated twice, on the same card; the CUDA tests; the main
# job on CUDA before and after. Needs Warp in /tmp/site (../shared/device/README.md).
# Results under $OUT.
set -u
OUT=${OUT:-results/gpu}
SIZES=${SIZES:-1e4,1e5,1e6}
mkdir -p "$OUT"
case "$OUT" in /*) ABS=$OUT ;; *) ABS=$PWD/$OUT ;; esac
nvidia-smi --query-gpu=name,driver_version,memory.total,clocks.max.memory --format=csv > "$OUT/gpu.txt" 2>&1
# the baseline's bench times stages the way this tree's does (its _median_time replaced;
# timing only, nothing it measures changes)
python3 - <<'P'
import re
src = open("grainwarp/bench.py").read()
new = re.search(r"def _median_time\(.*?(?=\ndef )", src, re.S).group(0)
p = ".base/grainwarp/bench.py"
old = open(p).read()
open(p, "w").write(re.sub(r"def _median_time\(.*?(?=\ndef )", lambda m: new, old, count=1, flags=re.S))
P
# the package is not installed there (no registry): grainwarp.kernels is a link to kernels/
[ -e grainwarp/kernels ] || ln -s ../kernels grainwarp/kernels
bench() { (cd "$1" && PYTHONPATH=/tmp/site:$PWD timeout 280 python3 -m grainwarp.cli bench --device cuda:0 --sizes "$SIZES" --reps "${REPS:-10}" --out "$2") ; }
for k in ${REPEATS:-1 2}; do
  bench .base "$ABS/before$k.json" > "$OUT/before$k.txt" 2>&1
  bench . "$ABS/after$k.json" > "$OUT/after$k.txt" 2>&1
done
export PYTHONPATH=/tmp/site:$PWD
for k in ${REPEATS:-1 2}; do
  python3 -m grainwarp.cli study bench_compare "$OUT/before$k.json" "$OUT/after$k.json" --markdown > "$OUT/compare$k.md" 2>&1
done
timeout 240 python3 -m pytest -q -p no:cacheprovider tests/test_cuda.py > "$OUT/test_cuda.txt" 2>&1
(cd .base && PYTHONPATH=/tmp/site:$PWD timeout 100 python3 examples/column_collapse.py --device cuda:0 --quiet --out /tmp/before.h5) > "$OUT/main_before.txt" 2>&1
timeout 100 python3 -m grainwarp.cli collapse --device cuda:0 --quiet --out /tmp/after.h5 > "$OUT/main_after.txt" 2>&1
python3 - > "$OUT/main_compare.txt" 2>&1 <<'P'
import h5py, numpy as np
a, b = h5py.File("/tmp/before.h5"), h5py.File("/tmp/after.h5")
print("final states bit-identical:", all(np.array_equal(a["final"][k][:], b["final"][k][:]) for k in a["final"]))
print("frames bit-identical:", np.array_equal(a["frames/x"][:], b["frames/x"][:]))
P
