"""A prototype for issue 12's chain-coupling solve, on the engine's own assembled step
problems (`assemble.assemble`, float64): rounds of Jacobi sweeps (the engine's exact local
solves and mass-split blocks), each followed by one linear solve on the active set of the
natural map at the current impulses (`active_set`): a sticking contact's velocity set to 0
in all its rows; a sliding one's normal velocity set to 0 with r_t = mu r_n t, its direction
t frozen; an open one left at 0. With no sliding contact the system is a principal block of
W (symmetric PSD: CG, which solves a chain of N contacts in about N products where Jacobi
needs about N^2); with sliding ones it is not symmetric (GMRES). The result is projected on
the cones, a backtracking line search on the FCLIB error keeps it only when the error falls,
and the sweeps go on from there.

Cost is counted in products with W (a Jacobi sweep, a CG or GMRES iteration, a line-search
trial: each reads every block once).

    python docs/bench/active_set_cg.py [--json docs/bench/active_set_cg.json] [--sweeps 5,20]

Problems: the 40- and 80-sphere towers' step 201 (3D and 2D; r = 5 mm, dt = 1e-4 s), the
main job's column (3D, 300 rods) settled and 0.05 s after the gate opened; each solved from
zero and from the engine's warm start. Reported: W-products to the FCLIB error 1e-4 and 1e-6
(cap 20,000) for the engine's Jacobi and Nesterov and for the alternation (BENCHMARKS.md,
"Krylov steps on the step problems").
"""

import argparse
import json
import time
import warnings

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from grainwarp import fclib_solvers
from grainwarp.assemble import assemble, diag_blocks
from grainwarp.problems import error
from grainwarp.simulation import SolverSettings

EPS_STICK = 1e-3


def jacobi(problem, D, r, sweeps, method="jacobi"):
    """`sweeps` of the engine's Jacobi (exact local solves, blocks D) from r, or of its
    accelerated form (method "nesterov", restarted from r)."""
    res = fclib_solvers.solve(problem, method, 0.0, sweeps, 1.0, sweeps, "cpu", r, D, safeguard=False)
    return res.r


def active_set(problem, r, mode="substitute"):
    """The active set of the natural map at r (rho_c = 1 / W_nn,c, z = r - rho u): a contact
    is closed when z_n > 0 (pressed, or closing though its impulse is still 0), sticking when
    also |z_t| < mu z_n, else sliding along t = z_t / |z_t|. Returns the map T from the
    reduced unknowns x to r (a sticking contact: its d impulse components; a sliding one:
    r_n, with r_t = mu r_n t), the rows E whose velocity the step sets to 0 (a sticking
    contact: all d; a sliding one: its normal), and the counts. mode "normal": a sliding
    contact's r_n alone, its r_t held (a symmetric system); "stick": the sticking contacts
    alone, every other impulse held."""
    d, n = problem.dim, problem.n_contacts
    u = (problem.W @ r + problem.q).reshape(n, d)
    R = r.reshape(n, d)
    rho = 1.0 / problem.W.diagonal()[::d]
    Z = R - rho[:, None] * u
    zn, zt = Z[:, 0], np.linalg.norm(Z[:, 1:], axis=1)
    closed = zn > 0
    stick = closed & (zt < (1 - EPS_STICK) * problem.mu * zn)
    slide = closed & ~stick
    ti, tj, tv, rows = [], [], [], []
    col = 0
    for c in np.nonzero(closed)[0]:
        if stick[c]:
            for k in range(d):
                ti.append(d * c + k); tj.append(col); tv.append(1.0); rows.append(d * c + k); col += 1
        elif mode not in ("stick", "stick_pcg"):
            t = Z[c, 1:] / zt[c]
            ti.append(d * c); tj.append(col); tv.append(1.0)
            if mode == "substitute":
                for k in range(d - 1):
                    ti.append(d * c + 1 + k); tj.append(col); tv.append(problem.mu[c] * t[k])
            rows.append(d * c); col += 1
    T = sp.csr_matrix((tv, (ti, tj)), shape=(d * n, col))
    return T, np.array(rows, dtype=int), int(stick.sum()), int(slide.sum())


def cg(A, b, x0, tol, maxit, M=None):
    """CG on a symmetric PSD matrix, preconditioned by M (a matrix applied to the residual)
    when given; returns x and the iterations used."""
    x = x0.copy()
    res = b - A @ x
    z = res if M is None else M @ res
    p = z.copy()
    rr = res @ z
    b_norm = max(np.linalg.norm(b), 1e-300)
    for k in range(maxit):
        if k == 0 and np.linalg.norm(res) <= tol * b_norm:
            return x, k
        Ap = A @ p
        pAp = p @ Ap
        if pAp <= 0:
            return x, k
        alpha = rr / pAp
        x += alpha * p
        res -= alpha * Ap
        if np.linalg.norm(res) <= tol * b_norm:
            return x, k + 1
        z = res if M is None else M @ res
        rr_new = res @ z
        p = z + (rr_new / rr) * p
        rr = rr_new
    return x, maxit


def project(problem, r):
    from grainwarp.local import project_cone

    d = problem.dim
    R = r.reshape(-1, d)
    Z = R if d == 3 else np.concatenate([R, np.zeros((len(R), 1))], 1)
    return project_cone(Z, problem.mu)[:, :d].ravel()


def alternate(problem, D, targets, sweeps=10, cg_tol=1e-10, cg_max=400, cap=20000, r0=None,
              line_search=True, mode="substitute", sweep_method="jacobi"):
    """Rounds of `sweeps` Jacobi sweeps then one active-set CG; W-products to each target."""
    d, m = problem.dim, problem.W.shape[0]
    r = np.zeros(m) if r0 is None else r0.copy()
    best = error(problem, r)
    spent, rounds, cg_total = 0, 0, 0
    reached = {}
    while spent < cap and len(reached) < len(targets):
        r = jacobi(problem, D, r, sweeps, sweep_method)
        spent += sweeps
        e = error(problem, r)
        mark_reached(reached, e, spent, targets)
        T, rows, n_stick, n_slide = active_set(problem, r, mode)
        if len(rows):
            # r = r_free + T x, with r_free the impulses the active set does not solve for
            # (open contacts' zeros); the closed rows' velocities set to 0. With no sliding
            # contact the matrix is a principal block of W (symmetric PSD: CG); with sliding
            # ones it is not symmetric (Coulomb's law is not associated): GMRES.
            keep = np.asarray(abs(T).sum(axis=1)).ravel() == 0
            r_free = np.where(keep, r, 0.0)  # held: open contacts' zeros, and what `mode` holds
            A = (problem.W @ T)[rows]
            b = -(problem.q[rows] + (problem.W @ r_free)[rows])
            x0 = r[rows]
            if n_slide == 0 or mode != "substitute":
                M = None
                if mode == "stick_pcg":  # the inverse of each sticking contact's own 3x3 (2x2) block of W
                    nb = len(rows) // d
                    Ab = sp.csr_matrix(A)
                    inv = [np.linalg.pinv(Ab[d * i:d * i + d, d * i:d * i + d].toarray()) for i in range(nb)]
                    M = sp.block_diag(inv, format="csr") if inv else None
                x, k = cg(A, b, x0, cg_tol, cg_max, M)
            else:
                count = [0]
                x, _ = spla.gmres(A, b, x0=x0, rtol=cg_tol, restart=cg_max, maxiter=1,
                                  callback=lambda _: count.__setitem__(0, count[0] + 1),
                                  callback_type="pr_norm")
                k = count[0]
            spent += k
            cg_total += k
            step = project(problem, r_free + T @ x) - r
            for alpha in (1.0, 0.5, 0.25, 0.125)[: 4 if line_search else 1]:  # backtracking on the error
                trial = project(problem, r + alpha * step)
                et = error(problem, trial)
                spent += alpha < 1.0  # each extra trial costs one product with W
                if et < e:
                    r, e = trial, et
                    break
        rounds += 1
        if e < best:
            best = e
        mark_reached(reached, best, spent, targets)
    return dict(products={str(t): reached.get(t) for t in targets}, rounds=rounds, cg_iterations=cg_total,
                error=best, stick=n_stick, slide=n_slide)


def mark_reached(reached: dict, err: float, spent: int, targets) -> None:
    """Record in `reached` the products `spent` at which each target error is first met."""
    for t in targets:
        if err <= t and t not in reached:
            reached[t] = spent


def plain(problem, D, targets, cap=20000, check=10, r0=None, method="jacobi"):
    """The engine's sweeps alone (Warp's float32 kernels, as in the engine; the Krylov
    steps above run in float64): products to each target, checked every `check` sweeps."""
    res = fclib_solvers.solve(problem, method, min(targets), cap, 1.0, check, "cpu", r0, D, safeguard=False)
    got = {}
    for it, e, _ in res.history:
        for t in targets:
            if e <= t and t not in got:
                got[t] = it
    return dict(products={str(t): got.get(t) for t in targets}, error=res.error)


def problems(grains=(300,)):
    """The towers, then for each count of `grains` the main job's column of that many rods
    (300: the main job's), settled and 0.05 s after its gate opened. A column other than
    the main job's settles for 2,500 steps and then 500 at a time until the main job's rest
    energy (1e-4 m g d a grain) is reached, at most 10,000 steps."""
    from grainwarp.studies import towers

    for dim in (3, 2):
        for n in (40, 80):
            sim = towers.tower(dim, n, SolverSettings(), dt=1e-4, r=0.005)
            sim.step(200)  # the first step's problem has contacts the float32 gaps leave open
            yield f"tower {n}, {dim}D, step 201", sim
    from grainwarp import collapse
    from grainwarp.mainjob import open_gate

    from grainwarp.mainjob import free_masses, rest_energy

    for n in grains:
        a = collapse.parse(["--out", "/tmp/active_set_cg_unused.h5", "--overwrite", "--quiet", "--grains", str(n)])
        sim, walls = collapse.build(a)
        sim.step(2500)  # the main job settles in about 0.5 s (2,500 steps)
        rest = rest_energy(a.rest, free_masses(sim.model), a.diameter)
        while n != 300 and sim.kinetic_energy() > rest and sim.steps_done < 10000:
            sim.step(500)
        label = "main job column" if n == 300 else f"column of {n} rods"
        yield f"{label}, settled (t = {sim.time:.1f} s)" if n == 300 else f"{label}, settled (t = {sim.time:.2f} s)", sim
        open_gate(a, sim, walls)
        sim.step(int(round(0.05 / a.dt)))
        yield f"{label}, 0.05 s after the gate opened", sim


def diagnose(sweeps=3000):
    """Why the column is not helped: from the settled column's warm start and `sweeps`
    Jacobi sweeps, the sticking block of the natural map's active set, its spectrum, CG
    on it (and proximal CG, (A + eps mean(diag A) I) dx = b - A x0), and the cones the exact
    linear solution leaves."""
    for name, sim in problems():
        if "settled" in name:
            break
    prob, D = assemble(sim), diag_blocks(sim)
    d, nc = prob.dim, prob.n_contacts
    r = jacobi(prob, D, sim.contacts.P.numpy()[:nc, :d].astype(np.float64).ravel(), sweeps)
    T, rows, n_stick, n_slide = active_set(prob, r, "stick")
    r_free = np.where(np.asarray(abs(T).sum(axis=1)).ravel() == 0, r, 0.0)
    A = (prob.W @ T)[rows].tocsr()
    b = -(prob.q[rows] + (prob.W @ r_free)[rows])
    x0 = r[rows]
    ev = np.linalg.eigvalsh(A.toarray())
    null = ev < 1e-10 * ev.max()
    out = dict(problem=name, jacobi_sweeps=sweeps, jacobi_error=error(prob, r), stick=n_stick, slide=n_slide,
               rows=len(rows), null_directions=int(null.sum()), cond_nonzero=float(ev[~null].max() / ev[~null].min()))
    x, k = cg(A, b, x0, 1e-12, 4000)
    R = (r_free + T @ x).reshape(-1, d)
    out.update(cg_iterations=k, cg_error_projected=error(prob, project(prob, R.ravel())),
               negative_normals=int((R[:, 0] < 0).sum()),
               outside_cone=int((np.linalg.norm(R[:, 1:], axis=1) > prob.mu * R[:, 0] * (1 + 1e-9)).sum()))
    mean = A.diagonal().mean()
    prox = {}
    for eps in (1e-6, 1e-4, 1e-3, 1e-2):
        dx, k = cg(A + eps * mean * sp.identity(A.shape[0], format="csr"), b - A @ x0, np.zeros_like(x0), 1e-10, 4000)
        prox[f"{eps:g}"] = dict(iterations=k, error=error(prob, project(prob, r_free + T @ (x0 + dx))))
    out["proximal"] = prox
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--json", default=None)
    p.add_argument("--sweeps", default="5,20")
    p.add_argument("--modes", default="substitute", help="comma-separated: substitute, normal, stick (active_set)")
    p.add_argument("--only", default=None, help="run the problems whose name contains this")
    p.add_argument("--diagnose", action="store_true", help="only `diagnose()` on the settled column")
    p.add_argument("--hybrid", action="store_true", help="also rounds of 20 Nesterov sweeps and a preconditioned CG "
                   "on the sticking block of at most 100 iterations (`hybrid_*`)")
    a = p.parse_args(argv)
    warnings.simplefilter("ignore")
    if a.diagnose:
        out = diagnose()
        print(json.dumps(out, indent=1))
        if a.json:
            with open(a.json, "w") as f:
                json.dump(out, f, indent=1)
        return
    targets = (1e-4, 1e-6)

    def row(name, prob, D, warm, sim):
        out = dict(problem=name, contacts=prob.n_contacts, warm_start_error=error(prob, warm))
        t = time.perf_counter()
        for start, r0 in (("zero", None), ("warm", warm)):
            out[f"jacobi_{start}"] = plain(prob, D, targets, r0=r0)
            out[f"nesterov_{start}"] = plain(prob, D, targets, r0=r0, method="nesterov")
            for s in (int(x) for x in a.sweeps.split(",")):
                for mode in [m for m in a.modes.split(",") if m]:
                    key = f"alternate_{s}_{start}" + ("" if mode == "substitute" else f"_{mode}")
                    out[key] = alternate(prob, D, targets, sweeps=s, r0=r0, mode=mode)
            if a.hybrid:
                out[f"hybrid_{start}"] = alternate(prob, D, targets, sweeps=20, r0=r0, mode="stick_pcg",
                                                   sweep_method="nesterov", cg_max=100)
        out["seconds"] = time.perf_counter() - t
        return out

    report(row, a.only, a.json)


def report(row, only=None, path=None, grains=(300,)):
    """row(name, problem, diag_blocks, warm_start, simulation) for each of `problems(grains)`
    whose name contains `only`: printed a line each as JSON, and all written to `path`."""
    rows = []
    for name, sim in problems(grains):
        if only and only not in name:
            continue
        prob = assemble(sim)
        nc = prob.n_contacts
        warm = sim.contacts.P.numpy()[:nc, : prob.dim].astype(np.float64).ravel()  # the engine's warm start
        rows.append(row(name, prob, diag_blocks(sim), warm, sim))
        print(json.dumps(rows[-1]), flush=True)
    if path:
        with open(path, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
