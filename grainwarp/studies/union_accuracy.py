"""Accuracy and speed of the union-of-spheres mass properties (grainwarp.union).

    grainwarp study union_accuracy                              # about 1 minute
    git show b1a9e8e:grainwarp/union.py > /tmp/union_old.py
    grainwarp study union_accuracy --old /tmp/union_old.py      # + the sort-based version it replaced

1. A dense row of 41 balls (r = 0.5, centres 0.05 apart): volume against the exact solid of
   revolution, with and without the per-sphere turn of the quadrature nodes.
2. A 30-ball clump fitted to an ellipsoid mesh: volume against a Monte Carlo estimate
   (2e7 points, its standard error printed).
3. Time for a 100-ball fitted clump (and for the old module's function with --old).
"""

import argparse
import importlib.util
import time

import numpy as np
import trimesh

from ..checks import Parser
from .. import fitting, shapes
from ..union import union_mass_properties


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


def main(argv=None):
    p = Parser(prog="grainwarp study union_accuracy", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--old", default=None, help="path of an older grainwarp/union.py to time against")
    p.add_argument("--mc", type=int, default=20_000_000)
    p.add_argument("--fit-samples", type=int, default=20000, help="interior points of the 100-ball fit")
    a = p.parse_args(argv)
    out = {}
    x = np.linspace(-1, 1, 41)
    row = np.stack([x, 0 * x, 0 * x], 1)
    exact = shapes.revolution_mass_properties(x, np.full(41, 0.5))[0]
    for turn in (True, False):
        v, _, _, err = union_mass_properties(row, np.full(41, 0.5), turn=turn)
        print(f"dense row of 41 balls, turn={turn}: volume error {v / exact - 1:+.2e}, estimate {err:.1e}")
        out[f"row_error_turn_{turn}"] = float(v / exact - 1)
        out[f"row_estimate_turn_{turn}"] = float(err)
    m = trimesh.creation.icosphere(3).apply_scale([1.0, 0.6, 0.4])
    s30 = fitting.from_mesh(m, n_spheres=30, n_samples=8000, mass="clump", report=False)
    v, _, _, err = union_mass_properties(s30.centers, s30.radii)
    vm, sd = monte_carlo_volume(s30.centers, s30.radii, a.mc, np.random.default_rng(0))
    print(f"30-ball fitted clump: volume {v:.6f}, Monte Carlo {vm:.6f} +- {sd:.6f} ({v / vm - 1:+.1e}), estimate {err:.1e}")
    out.update(clump_volume=float(v), monte_carlo_volume=float(vm), monte_carlo_stderr=float(sd))
    s100 = fitting.from_mesh(m, n_spheres=100, n_samples=a.fit_samples, mass="clump", report=False)
    t0 = time.perf_counter()
    v_new = union_mass_properties(s100.centers, s100.radii)[0]
    t_new = time.perf_counter() - t0
    print(f"100-ball fitted clump: {t_new:.2f} s")
    out["seconds_100"] = t_new
    if a.old:
        spec = importlib.util.spec_from_file_location("union_old", a.old)
        old = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(old)
        t0 = time.perf_counter()
        v_old = old.union_mass_properties(s100.centers, s100.radii)[0]
        t_old = time.perf_counter() - t0
        print(f"  old version: {t_old:.2f} s ({t_old / t_new:.1f}x), volumes differ by {v_new / v_old - 1:+.1e}")
        out["seconds_100_old"] = t_old
    return out

