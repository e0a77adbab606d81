"""Plain relaxed Jacobi against mass-split Jacobi on the main job's column (settling).

    grainwarp study jacobi_variants [--grains 300] [--steps 2000]
    grainwarp study jacobi_variants --aspect 1 --grains 1000 --L0 0.05 --width 0.05 \
        --dt 1e-4 --tol 1e-4 --max-iter 1000 --steps 3000 --plain 0.2,1.0   # 1000 spheres

Prints, per variant, sweeps per step, steps that hit the sweep cap and the largest final
residual over the rain (first half), the settled column (last 500 steps, warm-started)
and 50 more steps of the settled column solved cold (warm start off), and the wall time
of the first 2000 steps.
"""

import argparse
import time

from ..checks import Parser
from ..scenes import ColumnSetup, column_collapse
from ..simulation import Simulation, SolverSettings


def run(n, steps, mass_split, relaxation, tol, max_iter, device, aspect=3.0, L0=0.05, width=0.032, dt=2e-4):
    setup = ColumnSetup(n_grains=n, aspect_ratio=aspect, diameter=0.005, L0=L0, width=width)
    b, _ = column_collapse(setup)
    sim = Simulation(b.finalize(device), dt=dt,
                     solver=SolverSettings(tol=tol, max_iter=max_iter, relaxation=relaxation, mass_split=mass_split,
                                                stop="change"))
    t = time.perf_counter()
    sim.step(steps)
    wall = time.perf_counter() - t
    # the settled column solved from zero impulses: the solver's own convergence
    sim.solver.warm_start = False
    sim.step(50)
    s = sim.stats.arrays()
    out = {}
    for name, sl in (("rain", slice(0, steps // 2)), ("settled", slice(max(0, steps - 500), steps)), ("cold", slice(steps, None))):
        it = s["iterations"][sl]
        out[name] = (it.mean(), int((it >= max_iter).sum()), float(s["residual"][sl].max()), float(s["contacts"][sl].mean()))
    return out, wall


def main(argv=None):
    p = Parser(prog="grainwarp study jacobi_variants", description=__doc__,
               formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--grains", type=int, default=300)
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--tol", type=float, default=1e-3)
    p.add_argument("--max-iter", type=int, default=100)
    p.add_argument("--device", default="cpu")
    p.add_argument("--aspect", type=float, default=3.0, help="grain aspect ratio (1: spheres)")
    p.add_argument("--L0", type=float, default=0.05)
    p.add_argument("--width", type=float, default=0.032)
    p.add_argument("--dt", type=float, default=2e-4)
    p.add_argument("--plain", default="0.5,0.3", help="relaxations of the plain sweep to compare")
    a = p.parse_args(argv)
    print(f"{a.grains} grains of aspect {a.aspect:g}, {a.steps} steps of dt = {a.dt:g} s, tol {a.tol:g}, "
          f"cap {a.max_iter} sweeps, {a.device}")
    print("variant                | phase   | sweeps/step | capped steps | max residual | contacts | wall s")
    variants = [("mass-split, omega 1.0", True, 1.0)] + [(f"plain, omega {float(w):g}", False, float(w))
                                                          for w in a.plain.split(",") if w.strip()]
    out = {}
    for label, ms, om in variants:
        try:
            res, wall = run(a.grains, a.steps, ms, om, a.tol, a.max_iter, a.device, a.aspect, a.L0, a.width, a.dt)
        except FloatingPointError as e:
            print(f"{label:22s} | diverged: {e}")
            out[label] = dict(diverged=str(e))
            continue
        out[label] = dict(wall_seconds=wall)
        for phase, (it, capped, r, nc) in res.items():
            print(f"{label:22s} | {phase:7s} | {it:11.1f} | {capped:12d} | {r:12.2e} | {nc:8.0f} | {wall:6.1f}")
            out[label][phase] = dict(sweeps_per_step=float(it), capped_steps=capped, residual_max=r, contacts=float(nc))
    return out

