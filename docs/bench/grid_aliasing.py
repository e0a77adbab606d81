"""How many candidate spheres a contact query visits in Warp's hash grid, against the
column's size (issue 16: detection grows faster than the grain count beyond 10^6 rods).

Warp's HashGrid(dim_x, dim_y, dim_z) files a point of cell (i, j, k) under bucket
((i + 2^20) mod dim_x, (j + 2^20) mod dim_y, (k + 2^20) mod dim_z): the grid is periodic,
so two cells dim_z apart share a bucket, and a query that visits a cell also visits every
sphere of the cells aliased onto it. This script rebuilds, in NumPy, the sphere centres of
the benchmark's packed column (`scenes.packed_column`: rods of 5 spheres, 50 x 40 rods a
layer, the layers stacked up) and counts, per sphere, the points its query (radius R =
2 r + alert, cells 2.002 R wide: `stages.Scratch.allocate`) reads from the buckets it
visits, for the grid the engine allocates (`stages.grid_dims`) and for the old one
(cubic, g = ceil(2 S^(1/3)) capped at 256), with the count an unaliased grid would give
as the floor.

    python docs/bench/grid_aliasing.py --sizes 1e5,1e6,3e6,6e6,1e7 --json grid_aliasing.json
"""

import argparse
import json

import numpy as np

from grainwarp import shapes
from grainwarp.scenes import packed_column_positions
from grainwarp.stages import grid_dims

ORIGIN = 1 << 20


def column_spheres(n_rods, d=0.005, aspect=3.0, n_spheres=5):
    """Sphere centres (float32) of `scenes.packed_column(n_rods)`, rods along x."""
    rod = shapes.rod(aspect, d, n_spheres=n_spheres)
    pos, _ = packed_column_positions(n_rods, aspect, d)
    return (pos[:, None, :] + rod.centers[None, :, :]).reshape(-1, 3).astype(np.float32), float(rod.radii.max())


def old_dims(n):
    g = int(np.clip(np.ceil(2.0 * n ** (1.0 / 3.0)), 8, 256))
    return g, g, g


def visits(x, R, h, dims, chunk=2_000_000):
    """Mean points read per query (the buckets' counts summed over the cells visited) and
    the mean for an unaliased grid of the same cells."""
    dims = np.asarray(dims, np.int64)
    cell = np.floor(x / h).astype(np.int64)
    bucket = lambda c: (((c[..., 2] + ORIGIN) % dims[2]) * dims[1] + (c[..., 1] + ORIGIN) % dims[1]) * dims[0] \
        + (c[..., 0] + ORIGIN) % dims[0]  # noqa: E731
    counts = np.bincount(bucket(cell), minlength=int(np.prod(dims)))
    # the unaliased count: points per distinct cell (cells keyed by 21 bits an axis)
    flat = lambda c: (c[..., 2] * (1 << 21) + c[..., 1]) * (1 << 21) + c[..., 0]  # noqa: E731
    sflat, sc = np.unique(flat(cell + ORIGIN), return_counts=True)
    total, true = 0.0, 0.0
    for s in range(0, len(x), chunk):
        xs = x[s:s + chunk]
        lo, hi = np.floor((xs - R) / h).astype(np.int64), np.floor((xs + R) / h).astype(np.int64)
        for di in (0, 1):
            for dj in (0, 1):
                for dk in (0, 1):
                    c = lo + np.array([di, dj, dk])
                    ok = np.all(c <= hi, axis=1)
                    c = c[ok]
                    total += counts[bucket(c)].sum()
                    f = flat(c + ORIGIN)
                    i = np.clip(np.searchsorted(sflat, f), 0, len(sflat) - 1)
                    true += np.where(sflat[i] == f, sc[i], 0).sum()
    return total / len(x), true / len(x)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", default="1e5,1e6,3e6,6e6,1e7")
    p.add_argument("--json", default=None)
    a = p.parse_args(argv)
    rows = []
    for n in [int(float(v)) for v in a.sizes.split(",")]:
        x, r = column_spheres(n)
        R = 2 * r + 0.1 * r
        h = 2.002 * R
        lo, hi = x.min(0), x.max(0)
        new = grid_dims(len(x), 3, 1, (lo - R, hi + R), h)
        old = old_dims(len(x))
        v_old, floor = visits(x, R, h, old)
        v_new, _ = visits(x, R, h, new)
        ext = np.ceil((hi - lo + 2 * R) / h).astype(int).tolist()
        rows.append(dict(rods=n, spheres=len(x), extent_cells=ext, old_dims=list(old), new_dims=list(new),
                         visits_old=v_old, visits_new=v_new, visits_unaliased=floor,
                         cells_old=int(np.prod(old)), cells_new=int(np.prod(new))))
        print(f"{n:>10,d} rods: extent {ext} cells; old {old}: {v_old:.1f} points per query; new {tuple(new)}: "
              f"{v_new:.1f}; unaliased {floor:.1f}", flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
