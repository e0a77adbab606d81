"""Share of a CPU step spent in each stage (Warp CPU launches are synchronous, so timing
each launch on the host measures it).

    python examples/profile_stages.py [--settle 2500] [--steps 300]
    python examples/profile_stages.py --dim 2 --L0 0.12 --settle 4000
"""

import argparse
import collections
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import grainwarp as gw  # noqa: E402
from grainwarp.scenes import ColumnSetup, column_collapse  # noqa: E402


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--grains", type=int, default=300)
    p.add_argument("--settle", type=int, default=2500, help="steps before the timed window")
    p.add_argument("--steps", type=int, default=300, help="timed steps")
    p.add_argument("--dim", type=int, default=3, choices=(2, 3))
    p.add_argument("--L0", type=float, default=0.05)
    p.add_argument("--width", type=float, default=0.032)
    a = p.parse_args()
    b, _ = column_collapse(ColumnSetup(n_grains=a.grains, diameter=0.005, L0=a.L0, width=a.width, dim=a.dim))
    sim = gw.Simulation(b.finalize("cpu"), dt=2e-4, solver=gw.SolverSettings(tol=1e-3, max_iter=100))
    sim.step(a.settle)
    spent, calls = collections.Counter(), collections.Counter()
    launch, build = sim._launch, sim.grid.build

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

    sim._launch, sim.grid.build = timed_launch, timed_build
    t = time.perf_counter()
    sim.step(a.steps)
    wall = time.perf_counter() - t
    s = sim.stats.arrays()
    print(f"{a.steps / wall:.1f} steps/s, {s['iterations'][-a.steps:].mean():.1f} sweeps/step, "
          f"{s['contacts'][-1]} contacts")
    for k, v in spent.most_common():
        print(f"{k:28s} {100 * v / wall:5.1f} %  ({calls[k]} calls)")


if __name__ == "__main__":
    main()
