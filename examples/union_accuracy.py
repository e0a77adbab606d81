"""Accuracy and speed of the union-of-spheres mass properties (grainwarp.union).

    python examples/union_accuracy.py                          # about 1 minute
    git show b1a9e8e:grainwarp/union.py > /tmp/union_old.py
    python examples/union_accuracy.py --old /tmp/union_old.py  # + the sort-based version it replaced

1. A dense row of 41 balls (r = 0.5, centres 0.05 apart): volume against the exact solid of
   revolution, with and without the per-sphere turn of the quadrature nodes.
2. A 30-ball clump fitted to an ellipsoid mesh: volume against a Monte Carlo estimate
   (2e7 points, its standard error printed).
3. Time for a 100-ball fitted clump (and for the old module's function with --old).
"""

import argparse
import importlib.util
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import trimesh  # noqa: E402

from grainwarp import fitting, shapes  # noqa: E402
from grainwarp.union import union_mass_properties  # noqa: E402


def monte_carlo_volume(c, r, n, rng, chunk=1_000_000):
    lo, hi = (c - r[:, None]).min(0), (c + r[:, None]).max(0)
    hits = 0
    for _ in range(n // chunk):
        p = rng.uniform(lo, hi, (chunk, 3))
        inside = np.zeros(chunk, bool)
        for ci, ri in zip(c, r):
            inside |= ((p - ci) ** 2).sum(1) <= ri * ri
        hits += int(inside.sum())
    f = hits / n
    box = float(np.prod(hi - lo))
    return f * box, box * np.sqrt(f * (1 - f) / n)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--old", default=None, help="path of an older grainwarp/union.py to time against")
    p.add_argument("--mc", type=int, default=20_000_000)
    a = p.parse_args()
    x = np.linspace(-1, 1, 41)
    row = np.stack([x, 0 * x, 0 * x], 1)
    exact = shapes.revolution_mass_properties(x, np.full(41, 0.5))[0]
    for turn in (True, False):
        v, _, _, err = union_mass_properties(row, np.full(41, 0.5), turn=turn)
        print(f"dense row of 41 balls, turn={turn}: volume error {v / exact - 1:+.2e}, estimate {err:.1e}")
    m = trimesh.creation.icosphere(3).apply_scale([1.0, 0.6, 0.4])
    s30 = fitting.from_mesh(m, n_spheres=30, n_samples=8000, mass="clump", report=False)
    v, _, _, err = union_mass_properties(s30.centers, s30.radii)
    vm, sd = monte_carlo_volume(s30.centers, s30.radii, a.mc, np.random.default_rng(0))
    print(f"30-ball fitted clump: volume {v:.6f}, Monte Carlo {vm:.6f} +- {sd:.6f} ({v / vm - 1:+.1e}), estimate {err:.1e}")
    s100 = fitting.from_mesh(m, n_spheres=100, n_samples=20000, mass="clump", report=False)
    t0 = time.perf_counter()
    v_new = union_mass_properties(s100.centers, s100.radii)[0]
    t_new = time.perf_counter() - t0
    print(f"100-ball fitted clump: {t_new:.2f} s")
    if a.old:
        spec = importlib.util.spec_from_file_location("union_old", a.old)
        old = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(old)
        t0 = time.perf_counter()
        v_old = old.union_mass_properties(s100.centers, s100.radii)[0]
        t_old = time.perf_counter() - t0
        print(f"  old version: {t_old:.2f} s ({t_old / t_new:.1f}x), volumes differ by {v_new / v_old - 1:+.1e}")


if __name__ == "__main__":
    main()
