"""The packed start against the lattice rain for the large run's column (BENCHMARKS "A packed
start for large columns"): the highest grain centre and the time to place 10^6 rods, and the
whole scene's build and finalize on the CPU device.

    python docs/bench/packed_rain.py [N]
"""
import sys
import time

import numpy as np

from grainwarp.scenes import ColumnSetup, column_collapse, packed_positions, rain_positions

n = int(float(sys.argv[1])) if len(sys.argv) > 1 else 1_000_000
base = dict(n_grains=n, diameter=0.005, n_spheres=5, L0=1.2, width=0.4)
for o in ("lying", "flow"):
    t = time.perf_counter()
    p, _ = rain_positions(ColumnSetup(orientation=o, **base), np.random.default_rng(0))
    print(f"lattice rain, {o}: highest centre {p[:, 2].max():.3f} m, placed in {time.perf_counter() - t:.2f} s")
setup = ColumnSetup(orientation="flow", rain="packed", **base)
t = time.perf_counter()
p, _ = packed_positions(setup, np.random.default_rng(0))
print(f"packed, flow: highest centre {p[:, 2].max():.3f} m, placed in {time.perf_counter() - t:.2f} s")
t = time.perf_counter()
b, _ = column_collapse(ColumnSetup(orientation="flow", rain="packed", floor="glued", floor_length=4.0, **base))
t1 = time.perf_counter()
m = b.finalize("cpu")
print(f"scene {t1 - t:.1f} s, finalize {time.perf_counter() - t1:.1f} s: {m.n_bodies} bodies, {m.n_spheres} spheres")
