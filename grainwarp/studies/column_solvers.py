"""Global solvers on a settled column: plain relaxed Jacobi, the engine's mass-split
Jacobi, the row-scaled Jacobi and the Gauss-Seidel reference, all from zero reactions on
the same assembled problem (the step that would start from the settled state).

    grainwarp study column_solvers --grains 300 [--aspect 1] [--device cuda:0]

The column is rained and settled with the engine (mass-split Jacobi, tol 1e-3), then the
problem u = W r + q of the next step is assembled (grainwarp.assemble) and each method is
run from zero reactions until the natural-map error reaches --tol or --max-iter sweeps.
Prints, per method, the sweeps (and seconds) to reach errors 1e-4, 1e-5 and 1e-6, and the
final error; writes OUT.json and OUT.png (error against sweeps and time). |q| includes
the gap terms max(d, 0)/dt of open contacts inside the alert distance, which makes the
error at r = 0 small (about 1e-3): read the levels against that start.
"""

import argparse
import json
import os
import time

import numpy as np

from ..checks import Parser
from .. import assemble, fclib
from ..scenes import ColumnSetup, column_collapse
from ..simulation import Simulation, SolverSettings

LEVELS = (1e-4, 1e-5, 1e-6)  # natural-map errors at which sweeps and seconds are reported


def settled_column(a):
    setup = ColumnSetup(n_grains=a.grains, aspect_ratio=a.aspect, diameter=a.diameter, n_spheres=a.spheres,
                        L0=a.L0, width=a.width, seed=a.seed)
    b, _ = column_collapse(setup)
    sim = Simulation(b.finalize(a.device), dt=a.dt, solver=SolverSettings(tol=1e-3, max_iter=100, stop="change"))
    m = sim.model.templates[0].mass
    rest = 1e-4 * sim.model.n_bodies * m * 9.81 * a.diameter
    t0 = time.perf_counter()
    while sim.time < a.settle_max:
        sim.step(100)
        if sim.time > 0.1 and sim.kinetic_energy() < rest:
            break
    return sim, time.perf_counter() - t0


def main(argv=None):
    p = Parser(prog="grainwarp study column_solvers", description=__doc__,
               formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--grains", type=int, default=300)
    p.add_argument("--aspect", type=float, default=3.0)
    p.add_argument("--spheres", type=int, default=3)
    p.add_argument("--diameter", type=float, default=0.005)
    p.add_argument("--L0", type=float, default=0.05)
    p.add_argument("--width", type=float, default=0.032)
    p.add_argument("--dt", type=float, default=2e-4)
    p.add_argument("--settle-max", type=float, default=1.0)
    p.add_argument("--tol", type=float, default=1e-6, help="natural-map error at which a method stops")
    p.add_argument("--max-iter", type=int, default=3000)
    p.add_argument("--gs-max-iter", type=int, default=3000)
    p.add_argument("--device", default="cpu")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="results/column_solvers")
    p.add_argument("--skip", default="", help="comma-separated method labels to leave out")
    a = p.parse_args(argv)
    sim, t_settle = settled_column(a)
    prob = assemble.assemble(sim, name=f"column{a.grains}")
    Ds = assemble.diag_blocks(sim, mass_split=True)
    print(f"settled {sim.model.n_bodies} grains (aspect {a.aspect:g}) in {t_settle:.1f} s to t = {sim.time:.3f} s on "
          f"{sim.device}; {prob.n_contacts} contacts, W nnz {prob.W.nnz}")
    methods = [
        ("Gauss-Seidel", dict(method="gauss_seidel", max_iter=a.gs_max_iter)),
        ("Gauss-Seidel coloured", dict(method="colored_gauss_seidel", max_iter=a.gs_max_iter)),
        ("Jacobi mass-split w=1", dict(method="jacobi", diag_blocks=Ds)),
        ("Jacobi mass-split w=1.6", dict(method="jacobi", diag_blocks=Ds, relaxation=1.6)),
        ("Jacobi plain w=1", dict(method="jacobi", relaxation=1.0)),
        ("Jacobi plain w=0.5", dict(method="jacobi", relaxation=0.5)),
        ("Jacobi plain w=0.3", dict(method="jacobi", relaxation=0.3)),
        ("Jacobi row-scaled w=1", dict(method="jacobi_scaled")),
    ]
    rows, curves = [], {}
    print(f"{'method':26s} " + " ".join(f"{'to ' + format(v, 'g'):>18s}" for v in LEVELS) + f" {'sweeps':>7s} {'error':>9s}")
    skip = {x.strip() for x in a.skip.split(",") if x.strip()}
    for label, kw in methods:
        if label in skip:
            continue
        kw = dict(kw)
        mi = kw.pop("max_iter", a.max_iter)
        res = fclib.solve(prob, tol=a.tol, max_iter=mi, check_every=10, device=a.device, **kw)
        row = dict(method=label, sweeps=res.iterations, error=res.error, seconds=res.seconds,
                   reached=bool(res.error <= a.tol))
        cells = []
        for level in LEVELS:
            hit = next(((it, sec) for it, e, sec in res.history if e <= level), None)
            row[f"sweeps_to_{level:g}"] = None if hit is None else hit[0]
            row[f"seconds_to_{level:g}"] = None if hit is None else hit[1]
            cells.append("-" if hit is None else f"{hit[0]} ({hit[1]:.2f} s)")
        rows.append(row)
        curves[label] = res.history
        print(f"{label:26s} " + " ".join(f"{c:>18s}" for c in cells) + f" {res.iterations:7d} {res.error:9.2e}")
    os.makedirs(os.path.dirname(os.path.abspath(a.out)) or ".", exist_ok=True)
    with open(a.out + ".json", "w") as fh:
        json.dump(dict(args=vars(a), contacts=prob.n_contacts, device=str(sim.device), rows=rows,
                       curves={k: v for k, v in curves.items()}), fh, indent=1)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(11, 3.8))
    for label, h in curves.items():
        h = np.array(h, dtype=float)
        e = np.where(np.isfinite(h[:, 1]), h[:, 1], np.nan)
        ax[0].loglog(np.maximum(h[:, 0], 1), e, label=label)
        ax[1].loglog(np.maximum(h[:, 2], 1e-4), e, label=label)
    ax[0].set_xlabel("sweeps")
    ax[1].set_xlabel(f"seconds (sweeps only, {sim.device})")
    for x in ax:
        x.set_ylabel("natural-map error")
        x.axhline(a.tol, color="0.6", ls="--", lw=0.8)
        x.grid(alpha=0.3)
    ax[0].set_title(f"settled column, {sim.model.n_bodies} grains of aspect {a.aspect:g}, {prob.n_contacts} contacts",
                    fontsize=9)
    ax[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(a.out + ".png", dpi=90)
    print(f"wrote {a.out}.json and {a.out}.png")
    return dict(contacts=prob.n_contacts, rows=rows)

