"""Host time of one `Simulation.reorder()` of the packed rod column numbered at random,
after one step (so the warm start is full), on the CPU device: the renumbering's own cost
(permutation, model, state, warm start, grid refit), without the device-host copies a GPU
adds. Also checks that the re-sort brings the median index distance of a contact's two
spheres back to the lattice's.

    python docs/bench/reorder_cost_cpu.py --rods 100000,1000000
"""

import argparse
import time

import numpy as np

import grainwarp as gw
from grainwarp.scenes import packed_column


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--rods", default="100000,1000000")
    a = p.parse_args()
    for n in [int(float(t)) for t in a.rods.split(",")]:
        b, _, _ = packed_column(n, shuffle=True)
        model = b.finalize("cpu", overlap_tol=float("inf"))
        sim = gw.Simulation(model, dt=2e-4, solver=gw.SolverSettings(tol=0.0, max_iter=1, stop="change"),
                            capacity=int(2.2 * model.n_spheres) + 64)
        sim.step(1)
        c = sim.contact_arrays(("sphere_a", "partner"))
        pair = c["partner"] < model.n_spheres
        before = float(np.median(np.abs(c["partner"][pair] - c["sphere_a"][pair])))
        t0 = time.perf_counter()
        sim.reorder()
        t = time.perf_counter() - t0
        sim.step(1)
        c = sim.contact_arrays(("sphere_a", "partner"))
        pair = c["partner"] < model.n_spheres
        after = float(np.median(np.abs(c["partner"][pair] - c["sphere_a"][pair])))
        print(f"{n} rods ({model.n_spheres} spheres, {int(pair.sum())} sphere pairs): reorder {t:.2f} s; median "
              f"index distance of a contact's spheres {before:.0f} -> {after:.0f}", flush=True)


if __name__ == "__main__":
    main()
