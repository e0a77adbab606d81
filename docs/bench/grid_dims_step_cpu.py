"""Steps of a 300-grain column (the main job's size) with the box-fitted hash grid and with
the old cubic one, back to back in one process (CPU; issue 16). 50 steps of warm-up, then
300 timed.

    python docs/bench/grid_dims_step_cpu.py
"""
import time, numpy as np, warnings
warnings.simplefilter("ignore")
import grainwarp as gw
from grainwarp import stages
from grainwarp.scenes import ColumnSetup, column_collapse
def run(dim):
    setup = ColumnSetup(n_grains=300, diameter=0.005, L0=0.05, width=0.032, dim=dim)
    b, walls = column_collapse(setup)
    sim = gw.Simulation(b.finalize("cpu"), dt=2e-4, solver=gw.SolverSettings(tol=1e-3, max_iter=50))
    sim.step(50)
    t = time.perf_counter(); sim.step(300); return time.perf_counter() - t, sim.scratch.grid_shape
new = {d: run(d) for d in (3, 2)}
def old(n, dim, k, bounds, h):
    if dim == 3:
        g = int(np.clip(np.ceil(2.0 * n ** (1.0 / 3.0)), 8, 256)); return g, g, g
    g = int(np.clip(np.ceil(np.sqrt(n / k)), 8, 2048)); return g, g, min(k, 256)
stages.grid_dims = old
for d in (3, 2):
    print(d, "new", new[d], "old", run(d))
