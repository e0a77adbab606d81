"""Share of each local-solver path, Newton iterations and worst error against the float64
enumeration, per family of random two-body problems.

    grainwarp study local_solvers [--n 100000]
"""

import argparse

import numpy as np

from ..checks import Parser
from .. import local, reference
from ..kernels.enums import LocalPath


def main(argv=None):
    p = Parser(prog="grainwarp study local_solvers", description=__doc__,
               formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n", type=int, default=100000, help="problems per family")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    rng = np.random.default_rng(a.seed)
    print(f"{a.n} problems per family; error = |P - P_ref| / |P_ref| where the solution is unique and well posed")
    print("family        | sep   stick newton fallb unres | ill-posed | non-unique | worst error | newton its p50/p99/max")
    hist = np.zeros(31, dtype=np.int64)
    out = {}
    for kind in reference.KINDS:
        W, q, mu = reference.random_problems(rng, a.n, kind)
        res = local.solve_3d(W, q, mu)
        hist += np.bincount(res.newton_iterations[res.path >= LocalPath.NEWTON], minlength=31)[:31]
        rel, count = reference.compare_fast_path(W, q, mu, res)
        ok = (count == 1) & ~res.ill_posed
        share = [100.0 * np.mean(res.path == k) for k in LocalPath]
        its = res.newton_iterations[res.path >= LocalPath.NEWTON]
        pct = np.percentile(its, [50, 99]).astype(int).tolist() + [int(its.max())] if len(its) else [0, 0, 0]
        print(f"{kind:13s} | " + " ".join(f"{s:5.1f}" for s in share)
              + f" | {res.ill_posed.mean() * 100:8.1f}% | {np.mean(count != 1) * 100:9.2f}% | "
              f"{np.nanmax(rel[ok]) if ok.any() else 0:11.2e} | {pct[0]}/{pct[1]}/{pct[2]}")
        out[kind] = dict(path_percent=share, ill_posed=float(res.ill_posed.mean()),
                         worst_error=float(np.nanmax(rel[ok])) if ok.any() else 0.0)
    print("Newton iterations of the slides (all families; 30 = the cap, then the fallback or a validated last iterate):")
    print("  " + ", ".join(f"{k}: {int(v)}" for k, v in enumerate(hist) if v))
    return out

