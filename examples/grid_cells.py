"""Hash-grid cell width: detection time with cells R wide (27 cells per 3D query; the
first 2D version: disks at z = 0, a grid 3 layers deep) against cells 2.002 R wide (the
engine's choice: at most 8 cells per 3D query, 4 in 2D), on one settled column each.

    python examples/grid_cells.py [--grains 300] [--repeats 300]
"""

import argparse
import os
import sys
import time

import numpy as np
import warp as wp

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import grainwarp as gw  # noqa: E402
from grainwarp.scenes import ColumnSetup, column_collapse  # noqa: E402


def per_call(fn, repeats):
    fn()
    t = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - t) / repeats


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--grains", type=int, default=300)
    p.add_argument("--repeats", type=int, default=300)
    a = p.parse_args()
    for dim, L0, settle in ((3, 0.05, 2500), (2, 0.12, 4000)):
        b, _ = column_collapse(ColumnSetup(n_grains=a.grains, diameter=0.005, L0=L0, width=0.032, dim=dim))
        sim = gw.Simulation(b.finalize("cpu"), dt=2e-4, solver=gw.SolverSettings(tol=1e-3, max_iter=100))
        sim.step(settle)
        R = sim.query_radius
        engine = (sim.grid, sim.cell_width, getattr(sim, "grid_z", None))
        n = sim.model.n_spheres
        if dim == 3:
            gn = int(np.clip(np.ceil(2.0 * n ** (1.0 / 3.0)), 8, 128))
            narrow = (wp.HashGrid(gn, gn, gn), R, None)
        else:
            gn = int(np.clip(np.ceil(np.sqrt(n)), 8, 2048))
            narrow = (wp.HashGrid(gn, gn, 3), R, 0.0)
        out = {}
        for label, (grid, width, z) in (("cells R", narrow), ("cells 2.002 R", engine)):
            sim.grid, sim.cell_width = grid, width
            if z is not None:
                sim.grid_z = z
            contacts = len(sim.detect()["gap"])
            out[label] = (per_call(sim._detect, a.repeats), contacts)
        sim.grid, sim.cell_width = engine[0], engine[1]
        if engine[2] is not None:
            sim.grid_z = engine[2]
        (t0, c0), (t1, c1) = out["cells R"], out["cells 2.002 R"]
        assert c0 == c1, "both grids must find the same contacts"
        print(f"{dim}D, {n} spheres, {c0} contacts: detection {1e6 * t0:.0f} us (cells R) -> {1e6 * t1:.0f} us "
              f"(cells 2.002 R), {t0 / t1:.2f}x")


if __name__ == "__main__":
    main()
