"""The engine's contact problem of one step, assembled as u = W r + q (fclib form).

With F_c = [n t s] and lever arms r_a, r_b, contact c's relative velocity is
    U_c = F_c^T (v_b - [r_b]x w_b - v_a + [r_a]x w_a) = H_c u,
so W = H M^-1 H^T (M^-1: 1/m and the world inverse inertia of each body) and
q = H u_free + e_n bias (the law's normal term, e.g. max(d, 0) / dt for the quasi-inelastic
law). In 2D, F_c = [n t], u = (v, w) per body with w a scalar and the rotation column of H
is F_c^T perp(r) (3 DOF per body, 2 rows per contact). The Jacobi sweep of the
engine is, iterate for iterate, the block Jacobi of this problem with diagonal blocks
W_s (mass-split) or W_cc (plain): `diag_blocks()` returns the ones it uses.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .problems import Problem
from .model import skew_np


def assemble(sim, name: str = "engine") -> Problem:
    """The local-form problem of the step that would start from the current state."""
    sim.prepare()
    if sim.model.dim == 2:
        return _assemble_2d(sim, name)
    c = sim.contact_arrays()
    nc = len(c["body_a"])
    nb = sim.model.n_bodies
    if nc == 0:
        raise ValueError("no contacts in the current state")
    t = sim.contacts.tangent.numpy()[:nc].astype(np.float64)
    n = c["normal"].astype(np.float64)
    F = np.stack([n, t, np.cross(n, t)], axis=2)  # columns n, t, s
    FT = np.transpose(F, (0, 2, 1))
    ra = sim.contacts.r_a.numpy()[:nc].astype(np.float64)
    rb = sim.contacts.r_b.numpy()[:nc].astype(np.float64)
    rows, cols, vals = [], [], []

    def add(body, sign, r):
        keep = body >= 0
        cc = np.nonzero(keep)[0]
        lin = sign * FT[keep]  # 3x3 on v
        ang = -sign * FT[keep] @ skew_np(r[keep])  # 3x3 on w: -F^T [r]x w for +v term
        for blk, off in ((lin, 0), (ang, 3)):
            i = (3 * cc)[:, None, None] + np.arange(3)[None, :, None]
            j = (6 * body[keep] + off)[:, None, None] + np.arange(3)[None, None, :]
            rows.append(np.broadcast_to(i, blk.shape).ravel())
            cols.append(np.broadcast_to(j, blk.shape).ravel())
            vals.append(blk.ravel())

    add(c["body_a"], -1.0, ra)
    add(c["body_b"], +1.0, rb)
    H = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(3 * nc, 6 * nb))
    inv_m = sim.model.body_inv_mass.numpy().astype(np.float64)
    inv_I = sim.scratch.inv_I_world.numpy().astype(np.float64)
    blocks = np.zeros((nb, 6, 6))
    blocks[:, :3, :3] = inv_m[:, None, None] * np.eye(3)
    blocks[:, 3:, 3:] = inv_I
    Minv = sp.block_diag(list(blocks), format="csr")
    u_free = np.concatenate([sim.scratch.v_free.numpy(), sim.scratch.w_free.numpy()], axis=1).astype(np.float64).ravel()
    q = H @ u_free
    q[0::3] += sim.contacts.bias.numpy()[:nc].astype(np.float64)
    W = (H @ Minv @ H.T).tocsr()
    return Problem(3, W, q, c["mu"].astype(np.float64), name=name, form="engine",
                   info={"H": H, "Minv": Minv, "u_free": u_free})


def _assemble_2d(sim, name):
    c = sim.contact_arrays()
    nc = len(c["body_a"])
    nb = sim.model.n_bodies
    if nc == 0:
        raise ValueError("no contacts in the current state")
    n = c["normal"].astype(np.float64)
    t = np.stack([-n[:, 1], n[:, 0]], 1)
    ra = sim.contacts.r_a.numpy()[:nc].astype(np.float64)
    rb = sim.contacts.r_b.numpy()[:nc].astype(np.float64)
    rows, cols, vals = [], [], []
    for body, sign, r in ((c["body_a"], -1.0, ra), (c["body_b"], 1.0, rb)):
        cc = np.nonzero(body >= 0)[0]
        pr = np.stack([-r[cc, 1], r[cc, 0]], 1)  # perp(r): point velocity v + w perp(r)
        for k, axis in enumerate((n[cc], t[cc])):
            for j in range(2):
                rows.append(2 * cc + k)
                cols.append(3 * body[cc] + j)
                vals.append(sign * axis[:, j])
            rows.append(2 * cc + k)
            cols.append(3 * body[cc] + 2)
            vals.append(sign * np.sum(axis * pr, 1))
    H = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(2 * nc, 3 * nb))
    inv_m = sim.model.body_inv_mass.numpy().astype(np.float64)
    inv_I = sim.scratch.inv_I_world.numpy().astype(np.float64)
    Minv = sp.diags(np.stack([inv_m, inv_m, inv_I], 1).ravel(), format="csr")
    u_free = np.concatenate([sim.scratch.v_free.numpy(), sim.scratch.w_free.numpy()[:, None]], axis=1).astype(np.float64).ravel()
    q = H @ u_free
    q[0::2] += sim.contacts.bias.numpy()[:nc].astype(np.float64)
    W = (H @ Minv @ H.T).tocsr()
    return Problem(2, W, q, c["mu"].astype(np.float64), name=name, form="engine",
                   info={"H": H, "Minv": Minv, "u_free": u_free})


def diag_blocks(sim, mass_split: bool = True) -> np.ndarray:
    """The (nc, d, d) blocks the engine's sweep solves with: W_s or W_cc."""
    return sim.contacts.blocks("Ws" if mass_split else "W").astype(np.float64)
