"""The hash grid's cell budget, 8 against 4 cells per sphere (`stages.GRID_CELLS_PER_SPHERE`),
on the CPU: the grid each gives the packed rod column, its cell table, and the time of
`find_contacts` (median of --reps calls), the two budgets alternated in one process.

    python docs/bench/grid_budget_cpu.py --rods 20000,100000 --rounds 2 --reps 5
"""

import argparse
import time

import numpy as np

import grainwarp as gw
from grainwarp import stages
from grainwarp.scenes import packed_column


def timed(sim, reps):
    stages.sphere_positions(*sim.stage_args)
    stages.build_grid(*sim.stage_args)
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        stages.find_contacts(*sim.stage_args)
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--rods", default="20000,100000")
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--reps", type=int, default=5)
    a = p.parse_args()
    for n in [int(float(t)) for t in a.rods.split(",")]:
        b, _, _ = packed_column(n)
        model = b.finalize("cpu", overlap_tol=float("inf"))
        for r in range(a.rounds):
            for budget in (8, 4):
                stages.GRID_CELLS_PER_SPHERE = budget
                sim = gw.Simulation(model, dt=2e-4, capacity=int(2.2 * model.n_spheres) + 64)
                count = int(sim.detect()["sphere_a"].shape[0])
                t = timed(sim, a.reps)
                print(f"{n} rods, round {r + 1}, {budget} cells/sphere: grid {sim.scratch.grid_shape}, cell table "
                      f"{sim.memory_bytes()['grid'] / n:.0f} B/rod, find_contacts {t * 1e3:.1f} ms, {count} contacts",
                      flush=True)


if __name__ == "__main__":
    main()
