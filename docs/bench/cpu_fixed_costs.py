"""The CPU step's fixed costs, and the contact search's time in this tree, for a
before/after of two trees (docs/method.md, section 6; BENCHMARKS.md, the cell list):

    python docs/bench/cpu_fixed_costs.py                 # this tree
    git worktree add /tmp/old 04bc286 && (cd /tmp/old && PYTHONPATH=/tmp/old python $OLDPWD/docs/bench/cpu_fixed_costs.py)

Prints: a graph replay's cost per launch (27 one-thread launches captured on the CPU);
Warp's CPU HashGrid.build at 40 and 1000 points; the 40-sphere towers' first 198 steps
from rest at the default tol 1e-3 (ms per step, mean sweeps); and `stages.detect` on
settled 1000- and 10,000-sphere lattice columns (best of 3 x 50 calls) with the HashGrid
and, where the tree has it, the cell list (`stages.CELL_LIST_ON_CPU`).
"""

import time
import warnings

import numpy as np
import warp as wp

from grainwarp import stages
from grainwarp.simulation import SolverSettings
from grainwarp.studies import migflow_compare as mc
from grainwarp.studies import towers
from grainwarp.studies.grid_cells import per_call


@wp.kernel
def _bump(a: wp.array(dtype=float)):
    a[wp.tid()] += 1.0


def main():
    warnings.simplefilter("ignore")
    wp.config.quiet = True
    wp.init()
    a = wp.zeros(1, dtype=float, device="cpu")
    with wp.ScopedCapture(device="cpu") as cap:
        for _ in range(27):
            wp.launch(_bump, 1, [a], device="cpu")
    print(f"graph replay: {1e6 * per_call(lambda: wp.capture_launch(cap.graph), 5000) / 27:.2f} us a launch")
    for n in (40, 1000):
        g = wp.HashGrid(22, 22, 1, device="cpu")
        p = wp.array(np.random.default_rng(0).random((n, 3)).astype(np.float32), dtype=wp.vec3, device="cpu")
        print(f"HashGrid.build, {n} points: {1e6 * per_call(lambda: g.build(p, 0.01), 1000):.1f} us")
    for dim in (2, 3):
        sim = towers.tower(dim, 40, SolverSettings(method="gauss_seidel", tol=1e-3, max_iter=200, stop="law"))
        sim.step(2)
        t = time.perf_counter()
        sim.step(198)
        ms = 1e3 * (time.perf_counter() - t) / 198
        print(f"tower {dim}D, steps 2-199 from rest: {ms:.3f} ms/step, {np.mean(sim.stats.iterations[2:200]):.1f} sweeps/step")
    searches = (False, True) if hasattr(stages, "CELL_LIST_ON_CPU") else (False,)
    for dim in (2, 3):
        for n in (1000, 10000):
            sims = {}
            for cells in searches:
                if hasattr(stages, "CELL_LIST_ON_CPU"):
                    stages.CELL_LIST_ON_CPU = cells
                sims[cells] = mc.gw_scene("column", dim, n, SolverSettings(method="gauss_seidel", tol=0.1, stop="law"))
                sims[cells].step(100)
            best = {c: min(per_call(lambda: stages.detect(*s.stage_args), 50) for _ in range(3)) for c, s in sims.items()}
            print(f"detect {dim}D {n}: " + ", ".join(f"{'cell list' if c else 'HashGrid'} {1e3 * t:.3f} ms"
                                                   for c, t in best.items()))


if __name__ == "__main__":
    main()
