#!/bin/sh
# The device call of 2026-12-17 (session 11), after `sh .devwarp/b/install.sh`. Results in $OUT.
# 1. the one-GPU inputs of docs/scaling.md (halo packing, NCCL call time);
# 2. this tree at 1e7 rods; 3. the owed same-call comparison: `grainwarp bench` at 1e5 rods
#    of the trees 4423931 (before the box-fitted grid), 7675588 (before W stored once / fixed
#    grains) and this one; 4. at 1e6 rods, lattice and shuffled numbering, the shuffled
#    run re-sorted; 5. time to an answer: the million-rod collapse at the default solver,
#    re-sorted every 500 steps, halos of 2/4/8 slabs (if time is left); the CUDA tests of the
#    re-sort; each item cut at its share of DEADLINE_S.
[ -e grainwarp/kernels ] || ln -s ../kernels grainwarp/kernels
for t in 4423931 7675588; do [ -e .base/$t/grainwarp/kernels ] || ln -s ../kernels .base/$t/grainwarp/kernels; done
export PYTHONUNBUFFERED=1
O=${OUT:-results/gpu11}; mkdir -p $O
case "$O" in /*) ABS=$O ;; *) ABS=$PWD/$O ;; esac
t0=$(date +%s)
D=${DEADLINE_S:-540}
left() { echo $(( D - ($(date +%s) - t0) )); }
cap() { l=$(left); [ $l -lt 1 ] && l=1; [ $1 -lt $l ] && echo $1 || echo $l; }
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv > $O/gpu.txt 2>&1
PYTHONPATH=/tmp/site:$PWD timeout $(cap 40) python3 docs/gpu/exchange_cost.py $O/exchange_cost.json > $O/exchange_cost.txt 2>&1
echo "exchange rc $? at $(( $(date +%s) - t0 )) s" >> $O/times.txt
PYTHONPATH=/tmp/site:$PWD timeout $(cap 150) python3 -m grainwarp.cli bench --device cuda:0 --sizes 1e7 \
   --steps 3 --reps 2 --out $O/bench_1e7.json > $O/bench_1e7.txt 2>&1
echo "1e7 rc $? at $(( $(date +%s) - t0 )) s" >> $O/times.txt
for t in 4423931 7675588 .; do
  n=$( [ $t = . ] && echo head || echo $t ); d=$( [ $t = . ] && echo . || echo .base/$t )
  (cd $d && PYTHONPATH=/tmp/site:$PWD timeout $(cap 50) python3 -m grainwarp.cli bench --device cuda:0 --sizes 1e5 \
     --steps 5 --reps 3 --out $ABS/tree_$n.json) > $O/tree_$n.txt 2>&1
  echo "tree $n rc $? at $(( $(date +%s) - t0 )) s" >> $O/times.txt
done
PYTHONPATH=/tmp/site:$PWD timeout $(cap 70) python3 -m grainwarp.cli bench --device cuda:0 --sizes 1e6 --shuffle-at 1e6 \
   --steps 5 --reps 3 --out $O/bench_1e6.json > $O/bench_1e6.txt 2>&1
echo "1e6 rc $? at $(( $(date +%s) - t0 )) s" >> $O/times.txt
PYTHONPATH=/tmp/site:$PWD timeout $(cap 50) python3 -m pytest -q -o addopts=-ra -p no:cacheprovider tests/test_cuda.py \
   -k resorted > $O/tests_cuda.txt 2>&1
echo "tests rc $? at $(( $(date +%s) - t0 )) s" >> $O/times.txt
w=$(( $(left) - 40 ))
[ $w -gt 30 ] && PYTHONPATH=/tmp/site:$PWD timeout $(( w + 30 )) python3 -m grainwarp.cli study million --device cuda:0 \
   --solver default --steps 5000 --chunk 250 --reorder-every 500 --halo-slabs 2,4,8 --wall-limit $(( w - 20 )) \
   --out $O/million > $O/million.txt 2>&1
echo "million rc $? at $(( $(date +%s) - t0 )) s" >> $O/times.txt
cat $O/times.txt; tail -n 3 $O/*.txt
