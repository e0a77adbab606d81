"""Sweeps and time each engine method needs to bring one step's error to 1e-4 and 1e-6.

    grainwarp study sweeps_to_error [--scenes settled,collapse,tower,pile2d] [--grains 300]
        [--methods jacobi,nesterov,gauss_seidel] [--sweeps 1,2,5,...,2000] [--out OUT]

The scenes are those of `speed_accuracy` (prepared once, then forked). For each method and
each sweep count k, the same step runs from the prepared state with exactly k sweeps
(stop="law", tol = 0) and its impulses are scored with the FCLIB natural-map error of the
step's own assembled problem (float64). The sweeps to an error are interpolated in
log(error) between the two sweep counts around it; the time is those sweeps times the
method's cost per sweep, measured in the same run (`speed_accuracy.sweep_cost`). Prints
the error curves and the table, and writes OUT.json and OUT.png (error against sweeps).
"""

from __future__ import annotations

import argparse
import json
import os

import numpy as np

from ..checks import Parser
from ..journal import Journal
from ..simulation import SolverSettings
from . import speed_accuracy

TARGETS = (1e-4, 1e-6)


def sweeps_to(target: float, ks, errs) -> float:
    """The first sweep count at which the error curve reaches target (log-interpolated);
    inf when it never does."""
    for i, (k, e) in enumerate(zip(ks, errs)):
        if e <= target:
            if i == 0:
                return float(k)
            k0, e0 = ks[i - 1], errs[i - 1]
            f = (np.log(e0) - np.log(target)) / (np.log(e0) - np.log(e))
            return float(k0 + f * (k - k0))
    return float("inf")


def plot(path: str, results: dict):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(results), figsize=(4.0 * len(results), 3.6), squeeze=False)
    for ax, (scene, by_method) in zip(axes[0], results.items()):
        for method, r in by_method.items():
            ax.loglog(r["sweeps"], r["errors"], "o-", ms=3, label=method)
        for t in TARGETS:
            ax.axhline(t, color="grey", lw=0.6, ls=":")
        ax.set_title(scene)
        ax.set_xlabel("sweeps in the step")
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].set_ylabel("FCLIB error of the step")
    axes[0][-1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def measure(base, method: str, ks: list) -> dict:
    """One method on one prepared scene: the FCLIB error after each sweep count of ks,
    the cost of a sweep, and the sweeps and time to each target error."""
    errs = []
    for k in ks:
        f = base.fork(solver=SolverSettings(stop="law", tol=0.0, max_iter=k, method=method), use_graph=False)
        errs.append(speed_accuracy.step_error(f))
    us = speed_accuracy.sweep_cost(base, "law", method)
    r = dict(sweeps=ks, errors=errs, us_per_sweep=us)
    for t in TARGETS:
        n = sweeps_to(t, ks, errs)
        r[f"sweeps_to_{t:g}"] = n
        r[f"ms_to_{t:g}"] = n * us * 1e-3
    return r


def main(argv=None):
    p = Parser(prog="grainwarp study sweeps_to_error", description=__doc__,
               formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenes", default=",".join(speed_accuracy.SCENES))
    p.add_argument("--methods", default="jacobi,nesterov,gauss_seidel")
    p.add_argument("--sweeps", default="1,2,5,10,20,50,100,200,500,1000,2000")
    p.add_argument("--grains", type=int, default=300)
    p.add_argument("--tower", type=int, default=80)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="cpu")
    p.add_argument("--out", default=None, help="OUT.json and OUT.png; each finished method goes to OUT.journal.json")
    p.add_argument("--resume", action="store_true", help="skip what an interrupted run with this --out measured")
    a = p.parse_args(argv)
    journal = Journal(a.out, vars(a), resume=a.resume)
    ks = [int(k) for k in a.sweeps.split(",")]
    methods = a.methods.split(",")
    results = {}
    rows = []
    for scene, base in speed_accuracy.prepare(a).items():
        results[scene] = {}
        for method in methods:
            r = journal.run((scene, method), lambda: measure(base, method, ks))
            errs = r["errors"]
            results[scene][method] = r
            rows.append((scene, method, r))
            print(f"{scene} {method}: " + ", ".join(f"{k}: {e:.1e}" for k, e in zip(ks, errs)), flush=True)
    print("\n| scene | method | us/sweep | sweeps to 1e-4 | ms to 1e-4 | sweeps to 1e-6 | ms to 1e-6 |\n"
          "|---|---|---|---|---|---|---|")
    for scene, method, r in rows:
        cells = []
        for t in TARGETS:
            n = r[f"sweeps_to_{t:g}"]
            cells += ([f"{n:.0f}", f"{r[f'ms_to_{t:g}']:.1f}"] if np.isfinite(n) else [f"> {ks[-1]}", "-"])
        print(f"| {scene} | {method} | {r['us_per_sweep']:.0f} | " + " | ".join(cells) + " |")
    if a.out:
        os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
        with open(a.out + ".json", "w") as f:
            json.dump(dict(args=vars(a), results=results), f, indent=1)
        plot(a.out + ".png", results)
        print(f"\nwrote {a.out}.json and {a.out}.png")
        journal.done()
    return results
