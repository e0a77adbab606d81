"""What a CPU step launches: each kernel's launches and eager time per step, the sweeps per
step and the eager ms per step, for a tower or the MigFlow comparison's lattice column
(docs/method.md, symmetric Gauss-Seidel; BENCHMARKS.md, against MigFlow).

    python docs/bench/step_launches.py --scene tower --dim 2 --order symmetric --tol 3 --warm 800
    python docs/bench/step_launches.py --scene column --dim 2 --order color --tol 0.1 --warm 2

Eager: the step is not replayed as a graph, so each launch is timed from Python (its
packing included); a graph replay costs less per launch. The colouring's share is the sum
of its kernels (propose, resolve, apply, end_round, begin_coloring, order_by_color, ...).
"""

import argparse
import collections
import time
import warnings

import numpy as np
import warp as wp

from grainwarp import stages
from grainwarp.simulation import SolverSettings
from grainwarp.studies import migflow_compare, towers


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scene", choices=("tower", "column"), default="tower")
    p.add_argument("--dim", type=int, choices=(2, 3), default=2)
    p.add_argument("--method", default="gauss_seidel")
    p.add_argument("--order", choices=("color", "symmetric"), default="color")
    p.add_argument("--tol", type=float, default=1e-3)
    p.add_argument("--warm", type=int, default=2, help="steps before the measured ones")
    p.add_argument("--steps", type=int, default=300)
    a = p.parse_args(argv)
    warnings.simplefilter("ignore")
    wp.config.quiet = True
    solver = SolverSettings(method=a.method, tol=a.tol, max_iter=200, stop="law", order=a.order)
    if a.scene == "tower":
        sim = towers.tower(a.dim, 40, solver, dt=1e-4, r=0.005)
    else:
        sim = migflow_compare.gw_scene("column", a.dim, 1000, solver)
    sim.step(a.warm)
    sim.use_graph, sim._graph = False, None
    spent, count = collections.defaultdict(float), collections.Counter()
    launch = stages.Launcher.__call__

    def timed(self, kernel, dim, inputs):
        t = time.perf_counter()
        launch(self, kernel, dim, inputs)
        spent[kernel.key] += time.perf_counter() - t
        count[kernel.key] += 1

    stages.Launcher.__call__ = timed
    t = time.perf_counter()
    sim.step(a.steps)
    wall = time.perf_counter() - t
    stages.Launcher.__call__ = launch
    it = np.asarray(sim.stats.iterations)[-a.steps:]
    n = a.steps
    print(f"{a.dim}D {a.scene}, {a.method} {a.order} tol {a.tol:g}: {1e3 * wall / n:.2f} ms/step eager, "
          f"{it.mean():.1f} sweeps/step, {sum(count.values()) / n:.1f} launches/step")
    for k, v in sorted(spent.items(), key=lambda kv: -kv[1]):
        print(f"  {k[:40]:40s} {1e3 * v / n:7.3f} ms/step  {count[k] / n:6.1f} launches/step")


if __name__ == "__main__":
    main()
