#!/bin/sh
# The device call of 2026-12-17 (session 11; it found no machine), after
# `sh .devwarp/b/install.sh`. Results in $OUT. Items, run in the order ITEMS gives, each
# cut at its share of DEADLINE_S:
#   exchange  the one-GPU inputs of docs/scaling.md (halo packing, NCCL call time)
#   big       this tree at 1e7 rods
#   trees     the owed same-call comparison: `grainwarp bench` at 1e5 rods of the trees
#             4423931 (before the box-fitted grid), 7675588 (before W stored once / fixed
#             grains) and this one (.base/NAME, carried)
#   shuffle   this tree at 1e6 rods, lattice and shuffled numbering, the shuffled run re-sorted
#   tests     the CUDA tests of the re-sort
#   fluidtests  the CUDA tests of the immersed grains (graph against eager)
#   fluidcost   the immersed step's cost split at 1e4, 1e5, 1e6 spheres (issue 17, item 6)
#   solvechoice the pressure solve matrix-free against a warp.sparse BSR matrix (issue 17, item 1)
#   million   time to an answer: the million-rod collapse at the default solver, re-sorted
#             every 500 steps, halos of 2/4/8 slabs, until the deadline
# A full call: `sh docs/gpu/session11a.sh`; a short one:
#   ITEMS="big shuffle exchange trees" DEADLINE_S=200 sh docs/gpu/session11a.sh
[ -e grainwarp/kernels ] || ln -s ../kernels grainwarp/kernels
for t in 4423931 7675588; do [ -e .base/$t/grainwarp/kernels ] || ln -s ../kernels .base/$t/grainwarp/kernels; done
export PYTHONUNBUFFERED=1
O=${OUT:-results/gpu11}; mkdir -p $O
case "$O" in /*) ABS=$O ;; *) ABS=$PWD/$O ;; esac
t0=$(date +%s)
D=${DEADLINE_S:-540}
left() { echo $(( D - ($(date +%s) - t0) )); }
cap() { l=$(left); [ $l -lt 1 ] && l=1; [ $1 -lt $l ] && echo $1 || echo $l; }
run() {  # seconds name command...: run in this tree, log and time it
  s=$1; n=$2; shift 2
  PYTHONPATH=/tmp/site:$PWD timeout $(cap $s) "$@" > $O/$n.txt 2>&1
  echo "$n rc $? at $(( $(date +%s) - t0 )) s" >> $O/times.txt
}
exchange() { run 40 exchange_cost python3 docs/gpu/exchange_cost.py $O/exchange_cost.json; }
big() { run 150 bench_1e7 python3 -m grainwarp.cli bench --device cuda:0 --sizes 1e7 --steps 3 --reps 2 --out $O/bench_1e7.json; }
shuffle() { run 70 bench_1e6 python3 -m grainwarp.cli bench --device cuda:0 --sizes 1e6 --shuffle-at 1e6 --steps 5 --reps 3 \
              --out $O/bench_1e6.json; }
fluidtests() { run 90 tests_fluid_cuda python3 -m pytest -q -o addopts=-ra -p no:cacheprovider tests/test_fluid.py tests/test_fluid_walls.py -k cuda; }
fluidcost() { run 150 fluid_cost python3 docs/gpu/fluid_cost.py $O/fluid_cost.json 1e4 1e5 1e6; }
solvechoice() { run 90 pressure_solve python3 docs/bench/pressure_solve_choice.py $O/pressure_solve.json 1e4 1e5 1e6; }
tests() { run 50 tests_cuda python3 -m pytest -q -o addopts=-ra -p no:cacheprovider tests/test_cuda.py -k resorted; }
trees() {
  for t in . 4423931 7675588; do
    [ $(left) -lt 25 ] && break
    n=$( [ $t = . ] && echo head || echo $t ); d=$( [ $t = . ] && echo . || echo .base/$t )
    (cd $d && PYTHONPATH=/tmp/site:$PWD timeout $(cap 50) python3 -m grainwarp.cli bench --device cuda:0 --sizes 1e5 \
       --steps 5 --reps 3 --out $ABS/tree_$n.json) > $O/tree_$n.txt 2>&1
    echo "tree $n rc $? at $(( $(date +%s) - t0 )) s" >> $O/times.txt
  done
}
million() {
  w=$(( $(left) - 40 ))
  [ $w -gt 30 ] && run $(( w + 30 )) million python3 -m grainwarp.cli study million --device cuda:0 --solver default \
     --steps 5000 --chunk 250 --reorder-every 500 --halo-slabs 2,4,8 --wall-limit $(( w - 20 )) --out $O/million
}
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv > $O/gpu.txt 2>&1
for item in ${ITEMS:-exchange big trees shuffle tests million}; do $item; done
cat $O/times.txt; tail -n 3 $O/*.txt
