"""The hash grid's dimensions against detection time on the CPU (issue 16): a tall,
narrow packed column (`scenes.packed_column`, 5 x 4 rods a layer, rods of 5 spheres),
whose height spans far more cells than the old cubic grid (g = ceil(2 S^(1/3)), at most
256 a side) had along z, so that its cells aliased onto each other, timed with the old
dimensions and with `stages.grid_dims` (the start's box, stretched to 4 cells per sphere)
in one process. The contacts found are the same; only the points a query reads differ.

    python docs/bench/grid_dims_cpu.py --rods 20000,200000 --json grid_dims_cpu.json
"""

import argparse
import json

import numpy as np
import warp as wp

import grainwarp as gw
from grainwarp import stages
from grainwarp.bench import _median_time
from grainwarp.scenes import packed_column


def old_dims(n, dim, k, bounds, h):
    if dim == 3:
        g = int(np.clip(np.ceil(2.0 * n ** (1.0 / 3.0)), 8, 256))
        return g, g, g
    g = int(np.clip(np.ceil(np.sqrt(n / k)), 8, 2048))
    return g, g, min(k, 256)


def timed(n, dims_fn, reps):
    new = stages.grid_dims
    stages.grid_dims = dims_fn
    try:
        b, _, geo = packed_column(n, width_rods=4, length_rods=5)
        sim = gw.Simulation(b.finalize("cpu", overlap_tol=float("inf")), dt=2e-4, capacity=4 * 5 * n)
    finally:
        stages.grid_dims = new
    args = sim.stage_args
    stages.sphere_positions(*args)
    stages.build_grid(*args)
    t_find = _median_time(lambda: stages.find_contacts(*args), "cpu", reps)
    t_build = _median_time(lambda: stages.build_grid(*args), "cpu", reps)
    c = sim.detect()
    return dict(dims=list(dims_fn(sim.model.n_spheres, 3, 1, stages.grid_bounds(sim.model, np.zeros((1, 3)),
                                                                                 sim.settings.query_radius),
                                  sim.scratch.cell_width)),
                find_contacts_s=t_find, build_grid_s=t_build, contacts=len(c["sphere_a"]),
                pairs=sorted(zip(c["sphere_a"].tolist(), c["partner"].tolist())), layers=geo["layers"],
                spheres=sim.model.n_spheres)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rods", default="20000,200000")
    p.add_argument("--reps", type=int, default=5)
    p.add_argument("--json", default=None)
    a = p.parse_args(argv)
    wp.init()
    rows = []
    for n in [int(float(v)) for v in a.rods.split(",")]:
        o, w = timed(n, old_dims, a.reps), timed(n, stages.grid_dims, a.reps)
        assert o["pairs"] == w["pairs"], "the two grids found different contacts"
        row = dict(rods=n, spheres=w["spheres"], layers=w["layers"], contacts=w["contacts"], old_dims=o["dims"],
                   new_dims=w["dims"], find_contacts_old_s=o["find_contacts_s"], find_contacts_new_s=w["find_contacts_s"],
                   build_grid_old_s=o["build_grid_s"], build_grid_new_s=w["build_grid_s"],
                   speedup=o["find_contacts_s"] / w["find_contacts_s"])
        rows.append(row)
        print(f"{n:,d} rods ({row['layers']} layers): old {tuple(o['dims'])} {o['find_contacts_s'] * 1e3:.1f} ms, "
              f"new {tuple(w['dims'])} {w['find_contacts_s'] * 1e3:.1f} ms: {row['speedup']:.2f}x "
              f"(grid build {o['build_grid_s'] * 1e3:.1f} / {w['build_grid_s'] * 1e3:.1f} ms); same {row['contacts']} contacts",
              flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
