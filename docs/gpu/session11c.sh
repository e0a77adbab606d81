#!/bin/sh
# A short device call (2026-12-17, session 11, little device time left), after
# `sh .devwarp/b/install.sh`: this tree at 1e7 rods, then at 1e6 rods with the shuffled
# numbering re-sorted, then the exchange inputs, then the owed tree comparison at 1e5 as far
# as DEADLINE_S allows. Results in $OUT.
[ -e grainwarp/kernels ] || ln -s ../kernels grainwarp/kernels
for t in 4423931 7675588; do [ -e .base/$t/grainwarp/kernels ] || ln -s ../kernels .base/$t/grainwarp/kernels; done
export PYTHONUNBUFFERED=1
O=${OUT:-results/gpu11c}; mkdir -p $O
case "$O" in /*) ABS=$O ;; *) ABS=$PWD/$O ;; esac
t0=$(date +%s)
D=${DEADLINE_S:-200}
left() { echo $(( D - ($(date +%s) - t0) )); }
cap() { l=$(left); [ $l -lt 1 ] && l=1; [ $1 -lt $l ] && echo $1 || echo $l; }
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv > $O/gpu.txt 2>&1
PYTHONPATH=/tmp/site:$PWD timeout $(cap 110) python3 -m grainwarp.cli bench --device cuda:0 --sizes 1e7 \
   --steps 3 --reps 2 --out $O/bench_1e7.json > $O/bench_1e7.txt 2>&1
echo "1e7 rc $? at $(( $(date +%s) - t0 )) s" >> $O/times.txt
PYTHONPATH=/tmp/site:$PWD timeout $(cap 60) python3 -m grainwarp.cli bench --device cuda:0 --sizes 1e6 --shuffle-at 1e6 \
   --steps 5 --reps 3 --out $O/bench_1e6.json > $O/bench_1e6.txt 2>&1
echo "1e6 rc $? at $(( $(date +%s) - t0 )) s" >> $O/times.txt
PYTHONPATH=/tmp/site:$PWD timeout $(cap 25) python3 docs/gpu/exchange_cost.py $O/exchange_cost.json > $O/exchange_cost.txt 2>&1
echo "exchange rc $? at $(( $(date +%s) - t0 )) s" >> $O/times.txt
for t in . 4423931 7675588; do
  [ $(left) -lt 25 ] && break
  n=$( [ $t = . ] && echo head || echo $t ); d=$( [ $t = . ] && echo . || echo .base/$t )
  (cd $d && PYTHONPATH=/tmp/site:$PWD timeout $(cap 45) python3 -m grainwarp.cli bench --device cuda:0 --sizes 1e5 \
     --steps 5 --reps 3 --out $ABS/tree_$n.json) > $O/tree_$n.txt 2>&1
  echo "tree $n rc $? at $(( $(date +%s) - t0 )) s" >> $O/times.txt
done
cat $O/times.txt; tail -n 3 $O/*.txt
