"""Float64 NumPy references that enumerate every solution of a local contact problem.

Independent of the fast path in `kernels/local_solver.py`: no Newton, no shared code.
u = W P + q in (n, t[, s]); a solution satisfies Signorini and Coulomb exactly.

3D: candidates are separation (P = 0, valid iff q_n >= 0), stick (P = -W^-1 q, valid iff
P_n >= 0 and |P_T| <= mu P_n) and every sliding root: on the cone boundary
P = P_n (1, mu cos phi, mu sin phi), P_n = -q_n / (W_nn + mu W_nT . d) from u_n = 0, and
the slip u_T(phi) must be opposite to d(phi). The function g(phi) = u_T x d is sampled on
`n_phi` angles; each sign change (with positive denominator on both ends) is bisected to
machine precision and kept if P_n > 0 and u_T . d <= 0. Nearby duplicates are merged.
2D: separation, stick and the two sides of the closed form, each checked on its own.
"""

from __future__ import annotations

import numpy as np

from .model import skew_np


def _dedupe(sols, tol=1e-7):
    out = []
    for s in sols:
        if not any(np.linalg.norm(s - o) <= tol * max(1.0, np.linalg.norm(o)) for o in out):
            out.append(s)
    return out


def enumerate_3d(W, q, mu, n_phi: int = 720, cone_tol: float = 1e-9):
    """All solutions of each problem: a list (one entry per problem) of lists of P (3,)."""
    W = np.asarray(W, dtype=np.float64).reshape(-1, 3, 3)
    q = np.asarray(q, dtype=np.float64).reshape(-1, 3)
    n = len(W)
    mu = np.broadcast_to(np.asarray(mu, dtype=np.float64), (n,))
    sols = [[] for _ in range(n)]
    for i in np.nonzero(q[:, 0] >= 0)[0]:
        sols[i].append(np.zeros(3))
    P = -np.linalg.solve(W, q[:, :, None])[:, :, 0]
    ptn = np.hypot(P[:, 1], P[:, 2])
    for i in np.nonzero((P[:, 0] >= 0) & (ptn <= mu * P[:, 0] * (1 + cone_tol)))[0]:
        sols[i].append(P[i])
    # frictionless: the slide family collapses onto P_T = 0
    for i in np.nonzero(mu == 0)[0]:
        pn = -q[i, 0] / W[i, 0, 0]
        if pn > 0:
            sols[i].append(np.array([pn, 0.0, 0.0]))
    idx = np.nonzero((mu > 0) & (q[:, 0] < 0))[0]
    if len(idx):
        phi = np.linspace(0.0, 2 * np.pi, n_phi + 1)

        def ev(ii, ph):
            Wi, qi, mi = W[ii], q[ii], mu[ii]
            c, s = np.cos(ph), np.sin(ph)
            den = Wi[:, 0, 0] + mi * (Wi[:, 0, 1] * c + Wi[:, 0, 2] * s)
            with np.errstate(divide="ignore", invalid="ignore"):
                pn = -qi[:, 0] / den
            xt, xs = mi * pn * c, mi * pn * s
            ut = qi[:, 1] + Wi[:, 1, 0] * pn + Wi[:, 1, 1] * xt + Wi[:, 1, 2] * xs
            us = qi[:, 2] + Wi[:, 2, 0] * pn + Wi[:, 2, 1] * xt + Wi[:, 2, 2] * xs
            return ut * s - us * c, ut * c + us * s, pn, den

        for chunk in np.array_split(idx, max(1, len(idx) // 2000)):
            ii = np.repeat(chunk, n_phi + 1)
            ph = np.tile(phi, len(chunk))
            g, _, _, den = ev(ii, ph)
            g = g.reshape(len(chunk), -1)
            den = den.reshape(len(chunk), -1)
            ok = (den[:, :-1] > 0) & (den[:, 1:] > 0) & (np.sign(g[:, :-1]) != np.sign(g[:, 1:]))
            rows, ks = np.nonzero(ok)
            if not len(rows):
                continue
            pid = chunk[rows]
            a, b = phi[ks].copy(), phi[ks + 1].copy()
            ga, _, _, _ = ev(pid, a)
            for _ in range(60):
                m = 0.5 * (a + b)
                gm, _, _, _ = ev(pid, m)
                same = np.sign(gm) == np.sign(ga)
                a = np.where(same, m, a)
                ga = np.where(same, gm, ga)
                b = np.where(same, b, m)
            m = 0.5 * (a + b)
            g, cdot, pn, den = ev(pid, m)
            mi = mu[pid]
            for j in range(len(pid)):
                i = pid[j]
                if not (pn[j] > 0 and den[j] > 0):
                    continue
                Pc = np.array([pn[j], mi[j] * pn[j] * np.cos(m[j]), mi[j] * pn[j] * np.sin(m[j])])
                u = W[i] @ Pc + q[i]
                scale = np.linalg.norm(q[i]) + np.linalg.norm(W[i]) * np.linalg.norm(Pc)
                if cdot[j] <= 1e-9 * scale and abs(g[j]) <= 1e-8 * scale and abs(u[0]) <= 1e-9 * scale:
                    sols[i].append(Pc)
    return [_dedupe(s) for s in sols]


def enumerate_2d(W, q, mu, cone_tol: float = 1e-9):
    """All solutions of each 2D problem (frame (n, t)): a list of lists of P (2,)."""
    W = np.asarray(W, dtype=np.float64).reshape(-1, 2, 2)
    q = np.asarray(q, dtype=np.float64).reshape(-1, 2)
    n = len(W)
    mu = np.broadcast_to(np.asarray(mu, dtype=np.float64), (n,))
    out = []
    for i in range(n):
        Wi, qi, mi = W[i], q[i], mu[i]
        s = []
        if qi[0] >= 0:
            s.append(np.zeros(2))
        P = -np.linalg.solve(Wi, qi)
        if P[0] >= 0 and abs(P[1]) <= mi * P[0] * (1 + cone_tol):
            s.append(P)
        for side in (-1.0, 1.0):
            den = Wi[0, 0] + side * mi * Wi[0, 1]
            if den <= 0:
                continue
            pn = -qi[0] / den
            if pn <= 0:
                continue
            Pc = np.array([pn, side * mi * pn])
            ut = Wi[1] @ Pc + qi[1]
            scale = np.linalg.norm(qi) + np.linalg.norm(Wi) * np.linalg.norm(Pc)
            if side * ut <= 1e-12 * scale:
                s.append(Pc)
        out.append(_dedupe(s))
    return out


KINDS = ("spheres", "clumps", "rods", "grazing", "small_mu", "tiny_Wtt", "near_painleve")


def random_problems(rng: np.random.Generator, n: int, kind: str = "clumps"):
    """Random 3D two-body contact problems (W, q, mu) of one family:

    spheres: lever arms along the normal (no coupling); clumps: random lever arms and
    inertia tensors; rods: slender bodies (one small principal moment) with long lever
    arms; grazing: q_n -> 0- relative to |q_T|; small_mu: mu in [0, 1e-3]; tiny_Wtt: the
    tangential rows and columns of W scaled by 1e-2 (W_tt ~ 1e-4 W_nn); near_painleve:
    mu chosen so that mu |W_nT| / W_nn lies in [0.9, 0.999]. Friction in [0, 2] otherwise.
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    F, _ = np.linalg.qr(rng.normal(size=(n, 3, 3)))
    K = np.zeros((n, 3, 3))
    for _side in range(2):
        m = rng.uniform(0.5, 2.0, n)
        if kind == "spheres":
            Iinv = np.eye(3)[None] / rng.uniform(0.05, 1.0, n)[:, None, None]
            r = F[:, :, 0] * rng.uniform(0.2, 1.5, (n, 1))
        else:
            Q, _ = np.linalg.qr(rng.normal(size=(n, 3, 3)))
            moments = rng.uniform(0.05, 1.0, (n, 3))
            lever = (0.2, 1.5)
            if kind == "rods":
                moments[:, 0] *= 1e-2
                lever = (1.0, 4.0)
            Iinv = np.einsum("nij,nj,nkj->nik", Q, 1.0 / moments, Q)
            r = rng.normal(size=(n, 3)) * rng.uniform(*lever, (n, 1))
        S = skew_np(r)
        K += np.eye(3)[None] / m[:, None, None] - S @ Iinv @ S
    W = np.transpose(F, (0, 2, 1)) @ K @ F
    q = rng.normal(size=(n, 3))
    mu = rng.uniform(0.0, 2.0, n)
    if kind == "grazing":
        q[:, 0] = -np.abs(q[:, 0]) * 10 ** rng.uniform(-7, -2, n)
    elif kind == "small_mu":
        mu = rng.uniform(0.0, 1e-3, n)
    elif kind == "tiny_Wtt":
        D = np.diag([1.0, 1e-2, 1e-2])
        W = D @ W @ D
    elif kind == "near_painleve":
        wnT = np.hypot(W[:, 0, 1], W[:, 0, 2])
        mu = rng.uniform(0.9, 0.999, n) * W[:, 0, 0] / np.maximum(wnT, 1e-300)
    return W, q, mu


def compare_fast_path(W, q, mu, result):
    """Relative impulse error of a fast-path result against the unique float64 solution.

    Returns (rel_err (N,), n_solutions (N,)); rel_err is NaN where the solution is not
    unique."""
    sols = enumerate_3d(W, q, mu)
    count = np.array([len(s) for s in sols])
    ref = np.array([s[0] if len(s) == 1 else np.full(3, np.nan) for s in sols])
    scale = np.maximum(np.linalg.norm(ref, axis=1), 1e-300)
    return np.linalg.norm(result.P - ref, axis=1) / scale, count
