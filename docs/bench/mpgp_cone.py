"""A prototype for issue 12: a projected Krylov solve that keeps the friction cones inside
the solve, on the engine's own assembled step problems (`assemble.assemble`, float64).

Coulomb's problem is the fixed point of a cone-constrained QP (De Saxce; Cadoux's fixed
point on s): with s_c = mu_c |u_T,c| frozen, the impulses minimise

    f(r) = 1/2 r'Wr + (q + s e_n)'r   over   r_c in K_c = {|r_T| <= mu r_n}

whose optimality conditions are the cone complementarity of r and u + s e_n. The outer loop
updates s from the solution's velocities; the inner solve is MPGP (Dostal and Kozubek's
modified proportioning with gradient projections, for separable convex sets): conjugate
gradients on the contacts strictly inside their cones while the free gradient dominates,
a gradient-projection expansion step when CG would leave a cone, a proportioning step on
the contacts at a cone's boundary (or apex) when their chopped gradient dominates. Each
contact's unknowns are scaled by sqrt(W_nn,c), which keeps the cones (W's diagonal then
holds ones in the normal rows). Unlike the active-set step of `active_set_cg.py`, no
contact is ever outside its cone, and a redundant network's impulses are chosen inside
the cones by the minimisation.

Cost is counted in products with W: one for each CG, expansion or proportioning step, one
to recompute the gradient after an expansion, and the power iterations for the step
length.

    python docs/bench/mpgp_cone.py [--json docs/bench/mpgp_cone.json] [--cap 5000]

Results: BENCHMARKS.md, "Krylov steps on the step problems".

Variants: `mpgp` as above; `mpgp_projected`, where a CG step that would leave a cone is
projected on the cones whole and kept if f falls (else the expansion step), with the CG
steps preconditioned by the inverses of each free contact's own block of the scaled W.
"""

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np

from grainwarp.local import project_cone

sys.path.insert(0, str(Path(__file__).resolve().parent))
from active_set_cg import mark_reached  # noqa: E402


def _cones(x, d):
    """(n, 3) view of the contacts' impulses (2D: a zero third component)."""
    X = x.reshape(-1, d)
    return X if d == 3 else np.concatenate([X, np.zeros((len(X), 1))], 1)


def project(x, mu, d):
    return project_cone(_cones(x, d), mu)[:, :d].ravel()


def free_set(x, mu, d, eps=1e-12):
    """Contacts strictly inside their cones (not at the boundary nor the apex)."""
    X = x.reshape(-1, d)
    xt = np.linalg.norm(X[:, 1:], axis=1)
    return (X[:, 0] > 0) & (xt < (1 - eps) * mu * X[:, 0])


def step_limit(x, p, mu, d, free):
    """The largest alpha with x - alpha p inside every free contact's cone."""
    X, P = x.reshape(-1, d)[free], p.reshape(-1, d)[free]
    m = mu[free]
    xn, pn, xt, pt = X[:, 0], P[:, 0], X[:, 1:], P[:, 1:]
    a = m**2 * pn**2 - np.sum(pt * pt, 1)
    b = -2.0 * (m**2 * xn * pn - np.sum(xt * pt, 1))
    c = m**2 * xn**2 - np.sum(xt * xt, 1)  # > 0 inside
    alpha = np.full(len(X), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = b * b - 4 * a * c
        sq = np.sqrt(np.maximum(disc, 0.0))
        quad = np.abs(a) > 1e-300
        r1 = np.where(quad, (-b - sq) / (2 * a), np.where(b < 0, -c / b, np.inf))
        r2 = np.where(quad, (-b + sq) / (2 * a), np.inf)
        for r in (r1, r2):
            ok = (disc >= 0) | ~quad
            ok &= np.isfinite(r) & (r > 0)
            alpha = np.where(ok, np.minimum(alpha, r), alpha)
        apex = np.where(pn > 0, xn / pn, np.inf)  # the cone's axis ends at its apex
    return float(min(alpha.min(initial=np.inf), apex.min(initial=np.inf)))


STEPS = dict(cg=0, expansion=0, projected=0, proportioning=0)  # counts of each kind of step, over every solve


def mpgp(A, b, x, mu, d, tol, max_products, gamma=1.0, alpha_bar=None, M=None, project_full=False):
    """min 1/2 x'Ax - b'x over the cones from a feasible x; returns x, products spent.
    M: (n, d, d) inverses of A's diagonal blocks, to precondition the CG steps on the
    free contacts (Dostal's preconditioning in face); None: plain CG."""
    spent = 0
    if alpha_bar is None:
        v = np.random.default_rng(0).standard_normal(len(b))
        for _ in range(30):
            v = A @ v
            v /= np.linalg.norm(v)
        alpha_bar = 1.9 / float(v @ (A @ v))
        spent += 31
    g = A @ x - b
    spent += 1
    b_norm = max(np.linalg.norm(b), 1e-300)

    def parts(x, g):
        free = free_set(x, mu, d)
        fr = np.repeat(free, d)
        phi = np.where(fr, g, 0.0)
        red = (x - project(x - alpha_bar * g, mu, d)) / alpha_bar  # reduced gradient
        return free, phi, np.where(fr, 0.0, red), np.where(fr, red, 0.0), red

    def precond(phi, free):
        if M is None:
            return phi
        z = np.einsum("nij,nj->ni", M, phi.reshape(-1, d))
        z[~free] = 0.0
        return z.ravel()

    free, phi, beta, phi_t, red = parts(x, g)
    p = precond(phi, free)
    kinds = STEPS
    while spent < max_products and np.linalg.norm(red) > tol * b_norm:
        if beta @ beta <= gamma**2 * (phi_t @ phi):
            Ap = A @ p
            spent += 1
            pAp = p @ Ap
            if pAp <= 0:
                p = precond(phi, free)
                continue
            a_cg = (g @ p) / pAp
            a_f = step_limit(x, p, mu, d, free)
            if a_cg <= a_f:  # conjugate gradient step
                kinds["cg"] += 1
                x = x - a_cg * p
                g = g - a_cg * Ap
                free, phi, beta, phi_t, red = parts(x, g)
                z = precond(phi, free)
                p = z - ((z @ Ap) / pAp) * p
            else:
                done = False
                if project_full:  # the whole CG step projected on the cones, kept if f falls
                    xp = project(x - a_cg * p, mu, d)
                    gp = A @ xp - b
                    spent += 1
                    if 0.5 * (xp @ (gp - b)) < 0.5 * (x @ (g - b)):
                        kinds["projected"] += 1
                        x, g, done = xp, gp, True
                if not done:  # expansion: to the boundary, then a projected gradient step
                    kinds["expansion"] += 1
                    x = x - a_f * p
                    g = g - a_f * Ap
                    fr = np.repeat(free_set(x, mu, d), d)
                    x = project(x - alpha_bar * np.where(fr, g, 0.0), mu, d)
                    g = A @ x - b
                    spent += 1
                free, phi, beta, phi_t, red = parts(x, g)
                p = precond(phi, free)
        else:  # proportioning: release the contacts at the boundary along their chopped gradient
            kinds["proportioning"] += 1
            Ad = A @ beta
            spent += 1
            dAd = beta @ Ad
            a_cg = (g @ beta) / dAd if dAd > 0 else alpha_bar
            x = project(x - a_cg * beta, mu, d)  # stays in the cones for a short enough step
            g = A @ x - b
            spent += 1
            free, phi, beta, phi_t, red = parts(x, g)
            p = precond(phi, free)
    return x, spent, alpha_bar


def solve(problem, targets, r0=None, cap=20000, inner_tol=0.1, precondition=False, project_full=False):
    """Cadoux's fixed point on s around MPGP: products to each target (FCLIB error)."""
    from grainwarp.problems import error

    d, n = problem.dim, problem.n_contacts
    mu = problem.mu
    scale = np.sqrt(problem.W.diagonal()[::d])  # per contact: keeps the cones
    S = np.repeat(1.0 / scale, d)
    import scipy.sparse as sp

    A = (sp.diags(S) @ problem.W @ sp.diags(S)).tocsr()
    M = None
    if precondition:
        blocks = np.stack([A[d * c:d * c + d, d * c:d * c + d].toarray() for c in range(n)])
        M = np.linalg.pinv(blocks)
    r = np.zeros(d * n) if r0 is None else project(r0, mu, d)
    e = error(problem, r)
    reached, spent, outer, alpha_bar = {}, 0, 0, None
    for t in targets:
        if e <= t:
            reached[t] = 0
    while spent < cap and len(reached) < len(targets):
        u = problem.W @ r + problem.q
        spent += 1
        U = u.reshape(-1, d)
        s = np.zeros(d * n)
        s[0::d] = mu * np.linalg.norm(U[:, 1:], axis=1)
        b = -S * (problem.q + s)
        y, k, alpha_bar = mpgp(A, b, r / S, mu, d, max(inner_tol * e, 1e-13), cap - spent, alpha_bar=alpha_bar, M=M, project_full=project_full)
        spent += k
        r = S * y
        e = error(problem, r)
        outer += 1
        mark_reached(reached, e, spent, targets)
    return dict(products={str(t): reached.get(t) for t in targets}, outer=outer, error=e)


def main(argv=None):
    from active_set_cg import plain, report
    from grainwarp.problems import error

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--json", default=None)
    p.add_argument("--only", default=None)
    p.add_argument("--cap", type=int, default=5000, help="products a solve may spend")
    a = p.parse_args(argv)
    warnings.simplefilter("ignore")
    targets = (1e-4, 1e-6)

    def counted(**kw):
        for k in STEPS:
            STEPS[k] = 0
        return dict(solve(**kw), steps=dict(STEPS))

    def row(name, prob, D, warm, sim):
        out = dict(problem=name, contacts=prob.n_contacts, warm_start_error=error(prob, warm))
        for start, r0 in (("zero", None), ("warm", warm)):
            out[f"nesterov_{start}"] = plain(prob, D, targets, r0=r0, method="nesterov", cap=a.cap)
            out[f"mpgp_{start}"] = counted(problem=prob, targets=targets, r0=r0, cap=a.cap)
            out[f"mpgp_projected_{start}"] = counted(problem=prob, targets=targets, r0=r0, cap=a.cap,
                                                     precondition=True, project_full=True)
        return out

    report(row, a.only, a.json)


if __name__ == "__main__":
    main()
