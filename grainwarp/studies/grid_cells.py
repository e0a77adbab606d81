"""Hash-grid cell width: detection time with cells R wide (27 cells per 3D query; the
first 2D version: disks at z = 0, a grid 3 layers deep) against cells 2.002 R wide (the
engine's choice: at most 8 cells per 3D query, 4 in 2D), on one settled column each,
both on Warp's HashGrid (CUDA's search; the CPU's own cell list visits the same cells).

    grainwarp study grid_cells [--grains 300] [--repeats 300]
"""

import argparse
import time
from dataclasses import replace

import numpy as np
import warp as wp

from ..checks import Parser
from .. import stages
from ..scenes import ColumnSetup, column_collapse
from ..simulation import Simulation, SolverSettings


def per_call(fn, repeats):
    fn()
    t = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - t) / repeats


def main(argv=None):
    p = Parser(prog="grainwarp study grid_cells", description=__doc__,
               formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--grains", type=int, default=300)
    p.add_argument("--repeats", type=int, default=300)
    p.add_argument("--settle-3d", type=int, default=2500, help="steps before timing, 3D column")
    p.add_argument("--settle-2d", type=int, default=4000, help="steps before timing, 2D column")
    a = p.parse_args(argv)
    out = {}
    for dim, L0, settle in ((3, 0.05, a.settle_3d), (2, 0.12, a.settle_2d)):
        b, _ = column_collapse(ColumnSetup(n_grains=a.grains, diameter=0.005, L0=L0, width=0.032, dim=dim))
        sim = Simulation(b.finalize("cpu"), dt=2e-4, solver=SolverSettings(tol=1e-3, max_iter=100, stop="change"))
        sim.step(settle)
        R = sim.settings.query_radius
        n = sim.model.n_spheres
        if dim == 3:
            gn = int(np.clip(np.ceil(2.0 * n ** (1.0 / 3.0)), 8, 128))
            grid = wp.HashGrid(gn, gn, gn)
            narrow = replace(sim.scratch, grid=grid, grid_id=wp.uint64(grid.id), cell_width=R)
        else:
            gn = int(np.clip(np.ceil(np.sqrt(n)), 8, 2048))
            grid = wp.HashGrid(gn, gn, 3)
            narrow = replace(sim.scratch, grid=grid, grid_id=wp.uint64(grid.id), cell_width=R, grid_z=0.0)
        narrow = replace(narrow, cells=None)  # on the HashGrid, whatever the CPU's own search
        wide_grid = wp.HashGrid(*sim.scratch.grid_shape)
        wide = replace(sim.scratch, grid=wide_grid, grid_id=wp.uint64(wide_grid.id), cells=None)
        times, counts = {}, {}
        for label, scratch in (("cells R", narrow), ("cells 2.002 R", wide)):
            args = (sim.model, sim.state, sim.contacts, scratch, sim.settings)
            stages.detect(*args)
            counts[label] = int(sim.contacts.count.numpy()[0])
            times[label] = per_call(lambda: stages.detect(*args), a.repeats)
        (t0, c0), (t1, c1) = (times["cells R"], counts["cells R"]), (times["cells 2.002 R"], counts["cells 2.002 R"])
        if c0 != c1:
            raise RuntimeError(f"{dim}D: the two grids found {c0} and {c1} contacts; they must find the same")
        print(f"{dim}D, {n} spheres, {c0} contacts: detection {1e6 * t0:.0f} us (cells R) -> {1e6 * t1:.0f} us "
              f"(cells 2.002 R), {t0 / t1:.2f}x")
        out[f"{dim}d"] = dict(spheres=n, contacts=c0, seconds_cells_R=t0, seconds_cells_2R=t1, speedup=t0 / t1)
    return out
