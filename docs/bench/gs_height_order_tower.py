"""Gauss-Seidel swept in height order, tried and not kept (issue 12; BENCHMARKS.md "Gauss-Seidel in
height order"): the sweeps per step of a 40-sphere tower (r = 5 mm, dt = 1e-4 s, the law stop
at 1e-3 g dt, cap 2000) with the coloured sweep, the symmetric sweep in contact order, and the
symmetric sweep in the contacts' height order (top down, then bottom up), with and without the
warm start. The height order needs docs/bench/gs_height_order.patch applied first:

    git apply docs/bench/gs_height_order.patch && python docs/bench/gs_height_order_tower.py 40
"""
import numpy as np, warp as wp, sys
import grainwarp as gw
from grainwarp.studies import towers
N = int(sys.argv[1])
for order in ("color", "symmetric", "height"):
    for ws in (True, False):
        sim = towers.tower(3, N, gw.SolverSettings(method="gauss_seidel", order=order, warm_start=ws, max_iter=2000), dt=1e-4, r=0.005)
        sim.step(200)
        it = sim.stats.iterations
        print(f"{order:9s} warm={ws}: sweeps first {it[:3]}, mean last 100 {it[-100:].mean():.1f}, error {towers.impulse_error(sim, N):.2e}")
