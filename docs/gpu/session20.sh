#!/bin/sh
# The device call of 2026-12-18 (session 20), after `sh .devwarp/b/install.sh` and the Dask
# wheels. Results in $OUT. Items, in the order ITEMS gives, each cut at its share of DEADLINE_S:
#   stepgap     (added 2026-12-24) every stage of a step, the host's work after a batch and whole
#               batches at 1e5, 1e6, 1e7 rods (docs/gpu/step_gap.py): that day's whole steps were 3 to 6
#               times the stages' sum; the host energy check (since moved to the device) the suspect
#   bench       (added 2026-12-24) `grainwarp bench` at 1e6 and 1e7 rods: whole steps without it
#   largest     (added 2026-12-24) `grainwarp bench` at the largest column the card holds (issue 16: on an
#               H200): 0.75 of its memory at 2.95 GiB per million rods (about 2.0e7 on an H100, 3.5e7 on an H200)
#   cudatests   every CUDA test (tests/test_cuda.py, the immersed grains', the checkpoint's):
#               the contact kernel now shares its pair test with the CPU's cell-list variant
#   fluidcost   the immersed step's cost split at 1e4, 1e5, 1e6 spheres (issue 17, item 6)
#   solvechoice the pressure solve matrix-free against a warp.sparse BSR matrix (issue 17, item 1)
#   big         `grainwarp bench` at 1e7 rods (issue 16)
#   shuffle     1e6 rods, lattice and shuffled numbering, the shuffled run re-sorted (issue 16)
#   target      issue 12's 20,000-rod collapse target (docs/gpu/issue12.sh PART=3)
#   sweeps      issue 15's 3D validation sweep (docs/gpu/validation_3d.toml) until the deadline
#   shape3d     (added 2026-12-25) issue 15's 3D shape study at a = 4 (docs/gpu/shape_3d_a4.toml: 9 points of 8
#               replicas) until the deadline; call again on the warm machine to resume it
#   dim60       (added 2026-12-25) the dimension study's 60 mm channel (docs/gpu/dimension_60mm.toml, one point)
#   starts      (added 2026-12-25) shape3d's three starts of rods of aspect 3 again (docs/gpu/shape_3d_a4_starts.toml):
#               their axis angles for the deposits' TV, and the first run's results bit for bit on a second machine
#   bigcollapse (added 2026-12-25) issue 15 item 6: `grainwarp collapse` of 10^6 rods to rest, packed across
#               the flow (--rain packed --orientation across: a log pile; rods packed along the flow
#               interlock and can stand, BENCHMARKS "A packed start"). Since 2026-12-25 (the second
#               session that day) its defaults are the run that fits one session's device time: rods of 3
#               spheres, L0 0.24 m, a = 0.5 (--column-aspect), channel 11.76 m wide (smooth floor and
#               walls at mu_wall 0.4, as every validation run; --mu-wall sets the floor's friction too,
#               so 0 would let the rods slide for ever): 1,000,456 rods, 0.145 m tall, the wide twin of
#               the 5,104-rod, 0.06 m slice of BENCHMARKS "The million-rod collapse: a run that fits"; --run-max 2
#               (same L0, a and solver; its steps size the device run). The run lives in
#               /tmp/bigcollapse on the machine; each call runs it (or resumes it from its checkpoint,
#               --resume) until its share of DEADLINE_S, stops it with SIGTERM (the run checkpoints at its
#               next frame) and copies its log, PNGs and summary to $OUT. Call again at once (the machine
#               stays warm for 30 s) until the log says "at rest". BIG_* override (the old L0 1.0 m run:
#               BIG_L0=1.0 BIG_WIDTH=0.8 BIG_SPHERES=5 BIG_GRAINS=1000000, 15,000 to 23,000 steps)
#   trees       `grainwarp bench` at 1e5 and 1e6 rods of 04bc286 (.base/04bc286, carried: before the
#               contact kernel's pair test moved into detection.pair_candidate) and of this tree
# e.g. ITEMS="cudatests fluidcost solvechoice big shuffle" DEADLINE_S=540 sh docs/gpu/session20.sh
# Every item has run. bigcollapse came to rest on an H100 in the fourth session of 2026-12-25 (tree f181eff): the
# two install calls, then one more ITEMS=bigcollapse DEADLINE_S=585 call; at rest at t = 0.95 s after 4,750 steps
# (BENCHMARKS "The million-rod collapse to rest"). Its summary is in the log; bigcollapse_state.json holds
# docs/bench/bigcollapse_state.py's reads of the checkpoint (a stopped run) or of run.h5 (a finished one).
[ -e grainwarp/kernels ] || ln -s ../kernels grainwarp/kernels
export PYTHONUNBUFFERED=1 PYTHONPATH=/tmp/site:$PWD
O=${OUT:-results/gpu20}; mkdir -p $O
t0=$(date +%s)
D=${DEADLINE_S:-540}
left() { echo $(( D - ($(date +%s) - t0) )); }
cap() { l=$(left); [ $l -lt 1 ] && l=1; [ $1 -lt $l ] && echo $1 || echo $l; }
run() {  # seconds name command...: run, log and time it
  s=$1; n=$2; shift 2
  timeout $(cap $s) "$@" > $O/$n.txt 2>&1
  echo "$n rc $? at $(( $(date +%s) - t0 )) s" >> $O/times.txt
}
stepgap() { run 240 step_gap python3 docs/gpu/step_gap.py $O/step_gap.json 1e5 1e6 1e7; }
bench() { run 200 bench_1e6_1e7 python3 -m grainwarp.cli bench --device cuda:0 --sizes 1e6,1e7 --steps 5 --reps 2 \
            --out $O/bench_1e6_1e7.json; }
largest() { g=$(nvidia-smi --query-gpu=memory.total --format=csv,noheader,nounits | head -1)
            n=$(python3 -c "print(int(0.75 * $g / 1024 / 2.95) * 1000000)")
            run 420 bench_largest python3 -m grainwarp.cli bench --device cuda:0 --sizes $n --steps 2 --reps 1 \
              --out $O/bench_largest.json; }
cudatests() { run 330 tests_cuda python3 -m pytest -q -o addopts=-ra -p no:cacheprovider tests/test_cuda.py \
                tests/test_fluid.py tests/test_fluid_walls.py tests/test_checkpoint.py tests/test_energy.py -k cuda; }
fluidcost() { run 150 fluid_cost python3 docs/gpu/fluid_cost.py $O/fluid_cost.json 1e4 1e5 1e6; }
solvechoice() { run 90 pressure_solve python3 docs/bench/pressure_solve_choice.py $O/pressure_solve.json 1e4 1e5 1e6; }
big() { run 150 bench_1e7 python3 -m grainwarp.cli bench --device cuda:0 --sizes 1e7 --steps 3 --reps 2 --out $O/bench_1e7.json; }
shuffle() { run 70 bench_1e6 python3 -m grainwarp.cli bench --device cuda:0 --sizes 1e6 --shuffle-at 1e6 --steps 5 --reps 3 \
              --out $O/bench_1e6.json; }
target() { mkdir -p $O/issue12; (export OUT=$O/issue12 PART=3; run 570 issue12_target sh docs/gpu/issue12.sh); }
sweep_item() {  # name toml workers: a sweep until the deadline (it resumes when called again), its tables to $O
  w=$(( $(left) - 30 )); d=/tmp/$1
  [ $w -gt 60 ] && run $w sweep_$1 python3 -m grainwarp.cli sweep $2 --out $d --workers $3
  [ -d $d ] && python3 docs/gpu/gather_points.py $d $O/points_$1.h5 >> $O/times.txt 2>&1
  for f in sweep.csv sweep_summary.csv; do [ -f $d/$f ] && cp $d/$f $O/$1_$f; done
}
sweeps() { sweep_item validation_3d docs/gpu/validation_3d.toml 2; }
shape3d() { sweep_item shape_3d_a4 docs/gpu/shape_3d_a4.toml ${SHAPE3D_WORKERS:-2}; }
dim60() { sweep_item dimension_60mm docs/gpu/dimension_60mm.toml 1; }
starts() { sweep_item shape_3d_a4_starts docs/gpu/shape_3d_a4_starts.toml 1; }
bigcollapse() {
  B=${BIG_DIR:-/tmp/bigcollapse}; mkdir -p $B  # BIG_*: a small trial, e.g. on the CPU
  bigstate() {  # where the run stands: its checkpoint's state, or the finished file's final state and results
    f=$( [ -e $B/run.h5 ] && echo $B/run.h5 || echo $B/run.ckpt.h5 ); [ -e $f ] || return 0
    python3 docs/bench/bigcollapse_state.py $f --L0 ${BIG_L0:-0.24} --json $O/bigcollapse_state.json > /dev/null 2>> $O/times.txt
  }
  [ -e $B/run.h5 ] && { echo "bigcollapse: finished already ($B/run.h5)" >> $O/times.txt; bigstate; return; }
  r=$( [ -e $B/run.ckpt.h5 ] && echo --resume )
  l=$(( $(left) - 100 )); [ $l -lt 60 ] && return  # SIGTERM then: the run stops at its next frame (0.05 s,
  # about 250 steps) and checkpoints; SIGKILL 60 s later, still inside the call's limit
  (while sleep 15; do nvidia-smi --query-gpu=memory.used --format=csv,noheader >> $B/memory.txt; done) & m=$!
  n=$( [ -n "${BIG_GRAINS:-}" ] && echo --grains $BIG_GRAINS || echo --column-aspect ${BIG_ASPECT:-0.5} )
  timeout -k 60 -s TERM $l python3 -m grainwarp.cli collapse --device ${BIG_DEVICE:-cuda:0} $n \
    --aspect 3 --spheres ${BIG_SPHERES:-3} --diameter 0.005 --orientation across --rain packed --L0 ${BIG_L0:-0.24} \
    --width ${BIG_WIDTH:-11.76} --mu-wall ${BIG_MU_WALL:-0.4} --settle-max 0.5 --run-max ${BIG_RUN_MAX:-2} \
    --frame-every 0.05 --checkpoint-every 2 --out $B/run.h5 $r >> $B/log.txt 2>&1
  echo "bigcollapse rc $? ($r) at $(( $(date +%s) - t0 )) s" >> $O/times.txt; kill $m
  cp $B/log.txt $O/bigcollapse_log.txt; cp $B/memory.txt $O/bigcollapse_memory.txt; for f in $B/*.png $B/*.json; do [ -f $f ] && cp $f $O/; done
  bigstate
  ls -la $B >> $O/times.txt
}
trees() {
  for t in 04bc286 . 04bc286 .; do
    n=$( [ $t = . ] && echo head || echo $t ); d=$( [ $t = . ] && echo . || echo .base/$t )
    [ -e $d/grainwarp/kernels ] || ln -s ../kernels $d/grainwarp/kernels
    (cd $d && PYTHONPATH=/tmp/site:$PWD timeout $(cap 80) python3 -m grainwarp.cli bench --device cuda:0 --sizes 1e5,1e6 \
       --steps 5 --reps 3 --out $(cd $O && pwd)/tree_${n}_$(date +%s).json) > $O/tree_$n.txt 2>&1
    echo "tree $n rc $? at $(( $(date +%s) - t0 )) s" >> $O/times.txt
  done
}
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv > $O/gpu.txt 2>&1
for item in ${ITEMS:-cudatests fluidcost solvechoice big shuffle}; do $item; done
cat $O/times.txt; tail -n 4 $O/*.txt
