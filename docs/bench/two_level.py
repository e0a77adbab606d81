"""A prototype for issue 12: a two-level solve on the engine's own assembled step problems
(`assemble.assemble`, float64), the direction the Krylov tries point to (BENCHMARKS.md,
"Krylov steps on the step problems"): the engine's sweeps as the smoother, and a coarse
correction that carries load across many contacts at once.

Cycle: one coarse correction, then s sweeps (Jacobi or Nesterov, the engine's exact local
solves). The coarse space holds one normal-impulse mode per aggregate: the contacts
closed at the current impulses (natural map, z_n > 0) are grouped by the cell of size h
their point falls in, and a mode raises every normal impulse of its group by one unit.
With Q those modes (columns), the correction c solves the Galerkin system
Q'WQ c = -Q'u_closed (the closed contacts' mean approach velocity per group set to 0,
least squares on a singular Q'WQ). The corrected impulses are projected on the cones and
always kept (`coarse_correction`); the best error reached counts. `--modes linear` adds,
per aggregate, one mode per coordinate that raises its normal impulses in proportion to
the contact point's offset from the aggregate's centroid (`coarse_modes`): a load that
grows with depth is then in the coarse space, where the constant modes leave steps.

Cost in products with W: a sweep or the coarse right-hand side one each, Q'WQ one (W Q
is one pass over the blocks). The coarse solve is dense least squares by default (one
unknown per mode), or with `--coarse sparse` least squares by LSMR on the sparse Q'WQ,
for columns whose coarse systems are too large to solve densely each cycle; a solver would recurse on it (more levels) instead.

    python docs/bench/two_level.py [--json docs/bench/two_level.json] [--h 2,4,8] [--sweeps 10]
        [--grains 300,1200 --only "rods"] [--methods jacobi] [--modes const|linear] [--coarse dense|sparse]
"""

import argparse
import warnings

import sys
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from grainwarp.problems import error

sys.path.insert(0, str(Path(__file__).resolve().parent))
from active_set_cg import jacobi, mark_reached, plain, project, report  # noqa: E402


def closed_groups(problem, r, u, points, h):
    """(contact index, group index) of the contacts closed at impulses r and velocities u,
    grouped by cells of size h."""
    d, n = problem.dim, problem.n_contacts
    rho = 1.0 / problem.W.diagonal()[::d]
    zn = r.reshape(n, d)[:, 0] - rho * u.reshape(n, d)[:, 0]
    closed = np.nonzero(zn > 0)[0]
    cells = np.floor(points[closed] / h).astype(np.int64)
    _, group = np.unique(cells, axis=0, return_inverse=True)
    return closed, group.ravel()


def coarse_modes(closed, group, points, h, d, n, modes):
    """Q: the coarse modes as columns over the d n impulse components, on the normal
    impulses of the closed contacts. "const": one per aggregate (each of its normal impulses
    raised by one unit); "linear": also one per coordinate, the normal impulses raised in
    proportion to the contact point's offset from the aggregate's centroid (in units of h),
    so that a load growing with depth, as under a column's weight, is in the coarse space."""
    m = group.max() + 1
    rows, cols, vals = [d * closed], [group], [np.ones(len(closed))]
    if modes == "linear":
        p = points[closed]
        count = np.bincount(group, minlength=m)
        for k in range(p.shape[1]):
            off = (p[:, k] - np.bincount(group, p[:, k], minlength=m)[group] / count[group]) / h
            rows.append(d * closed), cols.append(m * (k + 1) + group), vals.append(off)
    Q = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(d * n, m * (1 + (points.shape[1] if modes == "linear" else 0))))
    return Q


def coarse_correction(problem, r, points, h, modes="const", coarse="dense"):
    """r after one coarse correction, projected on the cones, and the products spent. It is
    always taken, as a multigrid cycle takes its coarse correction: the error measured
    right after it is larger than after the next sweeps (the aggregates' piecewise-constant
    modes leave jumps at their edges, which the sweeps smooth), so judging it there would
    reject the corrections that help."""
    d, n = problem.dim, problem.n_contacts
    u = problem.W @ r + problem.q
    closed, group = closed_groups(problem, r, u, points, h)
    if len(closed) == 0:
        return r, 1
    Q = coarse_modes(closed, group, points, h, d, n, modes)
    WQ = problem.W @ Q
    A = (Q.T @ WQ).tocsc()
    b = -(Q.T @ u)
    if coarse == "dense":
        c = np.linalg.lstsq(A.toarray(), b, rcond=1e-12)[0]
    else:  # least squares by LSMR on the sparse Q'WQ (singular where modes repeat: its least-norm solution)
        c = spla.lsmr(A, b, atol=1e-12, btol=1e-12, maxiter=4 * A.shape[0])[0]
    return project(problem, r + Q @ c), 2


def two_level(problem, D, points, targets, h, sweeps=10, method="jacobi", r0=None, cap=20000, modes="const",
              coarse="dense"):
    """Cycles of a coarse correction and `sweeps` sweeps: products to each target."""
    r = np.zeros(problem.W.shape[0]) if r0 is None else r0.copy()
    best = error(problem, r)
    reached = {t: 0 for t in targets if best <= t}
    spent, cycles = 0, 0
    while spent < cap and len(reached) < len(targets):
        r, k = coarse_correction(problem, r, points, h, modes, coarse)
        r = jacobi(problem, D, r, sweeps, method)
        spent += k + sweeps
        best = min(best, error(problem, r))
        cycles += 1
        mark_reached(reached, best, spent, targets)
    return dict(products={str(t): reached.get(t) for t in targets}, cycles=cycles, error=best)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--json", default=None)
    p.add_argument("--only", default=None)
    p.add_argument("--h", default="2,4,8", help="aggregate cell sizes, in grain diameters (comma-separated)")
    p.add_argument("--sweeps", type=int, default=10, help="sweeps between coarse corrections")
    p.add_argument("--cap", type=int, default=20000)
    p.add_argument("--grains", default="300", help="rods of the columns (comma-separated; 300: the main job's)")
    p.add_argument("--methods", default="jacobi,nesterov", help="smoothers (comma-separated)")
    p.add_argument("--modes", default="const", choices=("const", "linear"),
                   help="coarse modes per aggregate: one constant, or also linear in the contact point")
    p.add_argument("--coarse", default="dense", choices=("dense", "sparse"),
                   help="the coarse solve: dense least squares, or LSMR on the sparse Q'WQ")
    a = p.parse_args(argv)
    warnings.simplefilter("ignore")
    targets = (1e-4, 1e-6)

    def row(name, prob, D, warm, sim):
        pts = np.asarray(sim.contact_arrays()["point"], dtype=np.float64)[: prob.n_contacts]
        size = 2.0 * float(sim.model.r_max)
        out = dict(problem=name, contacts=prob.n_contacts, warm_start_error=error(prob, warm))
        for start, r0 in (("zero", None), ("warm", warm)):
            for method in a.methods.split(","):
                out[f"{method}_{start}"] = plain(prob, D, targets, r0=r0, method=method, cap=a.cap)
                for hh in (float(x) for x in a.h.split(",")):
                    out[f"{method}_two_level_h{hh:g}_{start}"] = two_level(
                        prob, D, pts, targets, hh * size, a.sweeps, method, r0, a.cap, a.modes, a.coarse)
        return out

    report(row, a.only, a.json, tuple(int(g) for g in a.grains.split(",")))


if __name__ == "__main__":
    main()
