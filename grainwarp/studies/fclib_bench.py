"""Solve frictional-contact problems from other codes (Siconos dumps, FCLIB HDF5) with
the engine's local solvers: Gauss-Seidel (reference) and the Jacobi variants.

    grainwarp study fclib_bench [FILE ...] [--max-iter 10000] [--out docs/fclib]

Prints per problem and method: contacts, iterations, error reached, time; writes
OUT.json, OUT.png (error against sweeps and against time) and OUT.md (the table).
Without FILE arguments it runs every problem in tests/data/fclib (the eight Siconos
problems the repository ships; GRAINWARP_FCLIB names another folder).
"""

import argparse
import glob
import json
import os

import numpy as np

from ..checks import Parser
from .. import fclib

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
DEFAULT_DIR = os.environ.get("GRAINWARP_FCLIB", os.path.join(REPO, "tests", "data", "fclib"))
# (label, method, relaxation, tolerance)
METHODS = [
    ("Gauss-Seidel", "gauss_seidel", 1.0, 1e-6),
    ("Gauss-Seidel coloured", "colored_gauss_seidel", 1.0, 1e-6),
    ("Jacobi w=1", "jacobi", 1.0, 1e-4),
    ("Jacobi w=0.5", "jacobi", 0.5, 1e-4),
    ("Jacobi scaled w=1", "jacobi_scaled", 1.0, 1e-4),
]


def main(argv=None):
    p = Parser(prog="grainwarp study fclib_bench", description=__doc__,
               formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("files", nargs="*")
    p.add_argument("--max-iter", type=int, default=10000)
    p.add_argument("--out", default="results/fclib")
    p.add_argument("--device", default="cpu")
    p.add_argument("--no-safeguard", action="store_true", help="plain sweeps (fclib.solve(safeguard=False))")
    a = p.parse_args(argv)
    files = a.files or sorted(f for f in glob.glob(os.path.join(DEFAULT_DIR, "*")) if not f.endswith(".md"))
    if not files:
        raise SystemExit(f"no problem files given and none found in {DEFAULT_DIR}")
    rows, curves = [], {}
    print(f"{'problem':42s} {'d':>1s} {'contacts':>8s} {'method':18s} {'sweeps':>6s} {'error':>9s} {'seconds':>8s}")
    for f in files:
        prob = fclib.load(f)
        name = os.path.basename(f)
        for label, method, om, tol in METHODS:
            check = 1 if prob.n_contacts < 50 else 10
            res = fclib.solve(prob, method=method, tol=tol, max_iter=a.max_iter, relaxation=om, check_every=check,
                              device=a.device, safeguard=not a.no_safeguard)
            reached = res.error <= tol
            to4 = next(((it, sec) for it, e, sec in res.history if e <= 1e-4), (None, None))
            rows.append(dict(problem=name, dim=prob.dim, contacts=prob.n_contacts, form=prob.form, method=label,
                             tol=tol, iterations=res.iterations, error=res.error, seconds=res.seconds, reached=reached,
                             sweeps_to_1e4=to4[0], seconds_to_1e4=to4[1], status=res.status, restarts=res.restarts,
                             final_relaxation=res.relaxation))
            curves[(name, label)] = res.history
            back = f"  ({res.restarts} safeguard restarts, relaxation {res.relaxation:.2f})" if res.restarts else ""
            print(f"{name:42s} {prob.dim:1d} {prob.n_contacts:8d} {label:18s} {res.iterations:6d} {res.error:9.2e} "
                  f"{res.seconds:8.3f}{'' if reached else '  (tol not reached)'}{back}")
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    with open(a.out + ".json", "w") as fh:
        json.dump(dict(device=str(a.device), max_iter=a.max_iter, rows=rows), fh, indent=1)
    write_table(rows, a.out + ".md", a.max_iter, a.device, not a.no_safeguard)
    plot(curves, files, a.out + ".png")
    print(f"wrote {a.out}.json, {a.out}.md, {a.out}.png")
    return dict(rows=rows)


def write_table(rows, path, max_iter, device, safeguard=True):
    with open(path, "w") as fh:
        flag = "" if safeguard else " --no-safeguard"
        fh.write(f"Command: `grainwarp study fclib_bench --max-iter {max_iter}{flag} --out OUT` on {device}. Tolerance 1e-6 "
                 "for Gauss-Seidel and 1e-4 for the Jacobi variants; an error in *italics* did not reach it. Restarts: "
                 "the safeguard's returns to the best iterate with the relaxation times 0.7.\n\n")
        fh.write("| problem | d | contacts | method | sweeps | error | seconds | sweeps to 1e-4 | seconds to 1e-4 | "
                 "restarts (final relaxation) |\n|---|---|---|---|---|---|---|---|---|---|\n")
        for r in rows:
            e = f"{r['error']:.2e}" if r["reached"] else f"*{r['error']:.2e}*"
            s4 = "-" if r["sweeps_to_1e4"] is None else str(r["sweeps_to_1e4"])
            t4 = "-" if r["seconds_to_1e4"] is None else f"{r['seconds_to_1e4']:.4f}"
            rs = f"{r['restarts']} ({r['final_relaxation']:.2f})" if r.get("restarts") else "0"
            fh.write(f"| {r['problem']} | {r['dim']} | {r['contacts']} | {r['method']} | {r['iterations']} | {e} | "
                     f"{r['seconds']:.3f} | {s4} | {t4} | {rs} |\n")


def plot(curves, files, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [os.path.basename(f) for f in files]
    fig, axes = plt.subplots(len(names), 2, figsize=(11, 2.6 * len(names)), squeeze=False)
    for i, name in enumerate(names):
        for label, *_ in METHODS:
            h = np.array(curves[(name, label)], dtype=float)
            err = np.clip(np.where(np.isfinite(h[:, 1]), h[:, 1], np.nan), 1e-17, None)
            axes[i, 0].loglog(np.maximum(h[:, 0], 1), err, label=label)
            axes[i, 1].semilogy(np.maximum(h[:, 2], 1e-6), err, label=label)
        axes[i, 0].set_title(name, fontsize=9)
        axes[i, 0].set_xlabel("sweeps (the start drawn at 1)")
        axes[i, 1].set_xlabel("seconds (sweeps only)")
        axes[i, 1].set_xscale("log")
        for ax in axes[i]:
            ax.set_ylabel("error")
            ax.axhline(1e-6, color="0.7", lw=0.8, ls=":")
            ax.axhline(1e-4, color="0.7", lw=0.8, ls="--")
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)

