"""Share of a CPU step spent in each kernel (Warp CPU launches are synchronous, so timing
each launch on the host measures it).

    grainwarp study profile_stages [--settle 2500] [--steps 300]
    grainwarp study profile_stages --dim 2 --L0 0.12 --settle 4000
    grainwarp study profile_stages --method gauss_seidel    # the colouring kernels' cost

The column runs the main job's settings (stop="change", tol 1e-3, 100 sweeps) with the
chosen SolverSettings.method; each kernel's line gives its share of the wall time, its
calls and its time per step.
"""

import argparse
import collections
import time

from ..checks import Parser
from ..scenes import ColumnSetup, column_collapse
from ..simulation import Simulation, SolverSettings


def main(argv=None):
    p = Parser(prog="grainwarp study profile_stages", description=__doc__,
               formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--grains", type=int, default=300)
    p.add_argument("--settle", type=int, default=2500, help="steps before the timed window")
    p.add_argument("--steps", type=int, default=300, help="timed steps")
    p.add_argument("--dim", type=int, default=3, choices=(2, 3))
    p.add_argument("--L0", type=float, default=0.05)
    p.add_argument("--width", type=float, default=0.032)
    p.add_argument("--method", default="jacobi", help="SolverSettings.method")
    a = p.parse_args(argv)
    b, _ = column_collapse(ColumnSetup(n_grains=a.grains, diameter=0.005, L0=a.L0, width=a.width, dim=a.dim))
    sim = Simulation(b.finalize("cpu"), dt=2e-4, solver=SolverSettings(tol=1e-3, max_iter=100, stop="change",
                                                                  method=a.method),
                     use_graph=False)  # per-kernel times need eager launches
    sim.step(a.settle)
    spent, calls = collections.Counter(), collections.Counter()
    scratch = sim.scratch
    launch = scratch.launch
    grid = scratch.grid  # the HashGrid (None on the CPU: its cell list's build is a launch, timed as one)

    def timed_launch(kernel, dim, inputs):
        t = time.perf_counter()
        launch(kernel, dim, inputs)
        spent[kernel.key] += time.perf_counter() - t
        calls[kernel.key] += 1

    def timed_build(*args, **kw):
        t = time.perf_counter()
        build(*args, **kw)
        spent["HashGrid.build"] += time.perf_counter() - t
        calls["HashGrid.build"] += 1

    timed_launch.clear = launch.clear  # buffer regrowth clears the launch cache
    scratch.launch = timed_launch
    if grid is not None:
        build = grid.build
        grid.build = timed_build
    try:
        t = time.perf_counter()
        sim.step(a.steps)
        wall = time.perf_counter() - t
    finally:
        scratch.launch = launch
        if grid is not None:
            del grid.build
    s = sim.stats.arrays()
    print(f"{a.steps / wall:.1f} steps/s, {s['iterations'][-a.steps:].mean():.1f} sweeps/step, "
          f"{s['contacts'][-1]} contacts")
    for k, v in spent.most_common():
        print(f"{k:28s} {100 * v / wall:5.1f} %  ({calls[k]} calls, {1e3 * v / a.steps:.3f} ms/step)")
    return dict(steps_per_second=a.steps / wall, share={k: v / wall for k, v in spent.items()}, calls=dict(calls))
