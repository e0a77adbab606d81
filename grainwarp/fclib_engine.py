"""Global 2D frictional-contact problems of rigid bodies, solved by the engine itself.

A global problem M v = H r + f, u = H^T v + w (FCLIB notation) whose M is the diagonal
mass matrix of planar rigid bodies (m, m, I per body) and whose H holds rigid-body
contact rows is turned back into a scene: bodies with those masses, contacts with a
normal, a tangent and lever arms. The engine's own stages then solve it, exactly as in a
simulation step: `prepare_contacts_2d` builds every 2x2 block W and its mass-split
block from the geometry, `contact_sweep_2d` + `body_gather_2d` iterate (with the
closed-form 2D local solver) until the Jacobi criterion holds.

Reading H back into geometry. For contact c and a body with sign sigma (+1: side b, the
normal points towards it; -1: side a), in the engine's frame (n, t = perp(n)):
    H block = sigma [ n          s t        ]   (translation rows)
              sigma [ r x n      s (r x t)  ]   (rotation row, r x a = r_x a_y - r_y a_x)
with s = +-1 the orientation of the file's tangent. Hence r = sigma (s h_t n - h_n t),
where (h_n, h_t) is the rotation row. The lever arms must come from one position per body
(the engine computes r = p - x): positions are the least-squares solution of
x_b - x_a = r_a - r_b over all two-body contacts, the contact point is the mean of
x_a + r_a and x_b + r_b, and `reconstruction_error` reports how far the rebuilt H is
from the file's (relative, max norm): it bounds how closely the engine's problem is the
file's one.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import warp as wp
from scipy.sparse.linalg import lsqr

from .builder import ModelBuilder
from . import stages
from .kernels.enums import Code, LocalPath
from .problems import Problem, error
from .shapes2d import disk
from .simulation import Simulation, SolverSettings


def _perp(a):
    return np.stack([-a[..., 1], a[..., 0]], -1)


def _cross(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def geometry(problem: Problem) -> dict:
    """Bodies and contacts of a global 2D rigid-body problem (float64 on the host).
    Raises ValueError when M or H do not have the rigid-body structure."""
    if problem.form != "global" or "H" not in problem.info:
        raise ValueError("geometry() needs a global problem (M, H, f, w)")
    if problem.dim != 2:
        raise ValueError(f"only 2D global problems map onto 2D rigid bodies, got dim {problem.dim}")
    M = sp.csr_matrix(problem.info["M"])
    H = sp.csc_matrix(problem.info["H"])
    f = np.asarray(problem.info["f"], dtype=np.float64)
    w = np.asarray(problem.info["w"], dtype=np.float64)
    n_dof, nc = M.shape[0], problem.n_contacts
    if n_dof % 3 or abs(M - sp.diags(M.diagonal())).max() > 0:
        raise ValueError("M must be diagonal with 3 DOF (m, m, I) per body")
    md = M.diagonal().reshape(-1, 3)
    if np.any(md <= 0) or np.any(np.abs(md[:, 0] - md[:, 1]) > 1e-12 * md[:, 0]):
        raise ValueError("M must hold (m, m, I) > 0 per body")
    if np.max(np.abs(w[1::2])) > 0:
        raise ValueError("w must have zero tangential entries (the engine's law biases the normal only)")
    nb = n_dof // 3
    body_a = np.full(nc, -1)
    body_b = np.full(nc, -1)
    normal = np.zeros((nc, 2))
    t_sign = np.ones(nc)
    ra = np.zeros((nc, 2))
    rb = np.zeros((nc, 2))
    for c in range(nc):
        blk = H[:, 2 * c: 2 * c + 2].toarray()
        bodies = np.unique(np.nonzero(np.abs(blk).sum(1))[0] // 3)
        if len(bodies) not in (1, 2):
            raise ValueError(f"contact {c} touches {len(bodies)} bodies")
        B = [blk[3 * k: 3 * k + 3] for k in bodies]
        if len(bodies) == 2:
            sides = ((bodies[1], B[1], -1.0), (bodies[0], B[0], 1.0))  # (a, b): the normal points to b
            n = B[0][:2, 0]
        else:
            sides = ((bodies[0], B[0], -1.0),)  # a wall is side b
            n = -B[0][:2, 0]
        if abs(np.linalg.norm(n) - 1.0) > 1e-4:
            raise ValueError(f"contact {c}: the normal row is not a unit vector (|n| = {np.linalg.norm(n):.6g})")
        n = n / np.linalg.norm(n)
        t = _perp(n)
        _, blk_last, sigma_last = sides[-1]
        s = np.sign(sigma_last * blk_last[:2, 1] @ t)
        normal[c], t_sign[c] = n, s
        for k, blk_k, sigma in sides:
            if np.abs(blk_k[:2, 0] - sigma * n).max() > 1e-4 or np.abs(blk_k[:2, 1] - sigma * s * t).max() > 1e-4:
                raise ValueError(f"contact {c}: H rows of body {k} are not those of a rigid contact")
            hn, ht = blk_k[2]
            r = sigma * (s * ht * n - hn * t)
            if sigma > 0:
                body_b[c], rb[c] = k, r
            else:
                body_a[c], ra[c] = k, r
    # one position per body: x_b - x_a = r_a - r_b on two-body contacts
    two = np.nonzero(body_b >= 0)[0]
    rows = np.repeat(np.arange(len(two)), 2)
    cols = np.stack([body_b[two], body_a[two]], 1).ravel()
    vals = np.tile([1.0, -1.0], len(two))
    D = sp.csr_matrix((vals, (rows, cols)), shape=(len(two), nb))
    scale = float(np.abs(np.concatenate([ra, rb])).max())
    x = np.zeros((nb, 2))
    for k in range(2):
        x[:, k] = lsqr(D, (ra - rb)[two, k], damp=1e-8, atol=1e-14, btol=1e-14)[0]
    point = x[body_a] + ra
    point[two] = 0.5 * (point[two] + x[body_b[two]] + rb[two])
    return dict(n_bodies=nb, mass=md[:, 0], inertia=md[:, 2], v_free=(f.reshape(-1, 3) / md), x=x,
                body_a=body_a, body_b=body_b, normal=normal, t_sign=t_sign, point=point, bias=w[0::2].copy(),
                ra_file=ra, rb_file=rb, scale=scale)


def rebuilt_H(g: dict) -> sp.csr_matrix:
    """The H of the geometry as the engine sees it (lever arms p - x), in the file's frame."""
    nc = len(g["body_a"])
    n, s = g["normal"], g["t_sign"]
    t = _perp(n)
    rows, cols, vals = [], [], []
    for side, sigma in (("body_a", -1.0), ("body_b", 1.0)):
        b = g[side]
        for c in np.nonzero(b >= 0)[0]:
            r = g["point"][c] - g["x"][b[c]]
            blk = sigma * np.array([[n[c, 0], s[c] * t[c, 0]], [n[c, 1], s[c] * t[c, 1]],
                                    [_cross(r, n[c]), s[c] * _cross(r, t[c])]])
            for i in range(3):
                for j in range(2):
                    rows.append(3 * b[c] + i)
                    cols.append(2 * c + j)
                    vals.append(blk[i, j])
    return sp.csr_matrix((vals, (rows, cols)), shape=(3 * g["n_bodies"], 2 * nc))


def reconstruction_error(problem: Problem, g: dict) -> float:
    """max |H_rebuilt - H_file| / max |H_file| over the rotation rows (the translation
    rows are reproduced exactly by construction of the frame)."""
    Hf = sp.csr_matrix(problem.info["H"]).toarray()
    Hr = rebuilt_H(g).toarray()
    rot = np.arange(Hf.shape[0]) % 3 == 2
    return float(np.abs(Hf[rot] - Hr[rot]).max() / np.abs(Hf[rot]).max())


def solve_global_2d(problem: Problem, solver: SolverSettings | None = None, device="cpu") -> dict:
    """Solve a global 2D rigid-body problem with the engine's own contact stages.

    Returns r (the reactions in the file's frame), error (the FCLIB measure on the
    file's condensed problem), iterations, reconstruction_error and the engine's
    local-solver paths."""
    solver = solver or SolverSettings(tol=1e-7, max_iter=5000, warm_start=False, stop="change")
    g = geometry(problem)
    nb, nc = g["n_bodies"], len(g["body_a"])
    b = ModelBuilder(dim=2, mu=0.0)
    t = b.add_shape(disk(1.0), 1.0)  # a placeholder: masses are set from M below
    b.add_grains(t, g["x"])
    model = b.finalize(device, overlap_tol=np.inf)
    model.body_inv_mass.assign((1.0 / g["mass"]).astype(np.float32))
    model.body_inertia.assign(g["inertia"].astype(np.float32))
    model.body_inv_inertia.assign((1.0 / g["inertia"]).astype(np.float32))
    model.body_mass_host = g["mass"].copy()
    sim = Simulation(model, dt=1.0, gravity=(0.0, 0.0), solver=solver, capacity=nc)
    sim.state.set_velocities(model, v=g["v_free"][:, :2], w=g["v_free"][:, 2])
    c = sim.contacts
    f32 = np.float32
    c.count.assign(np.array([nc], dtype=np.int32))
    c.sphere_a.assign(np.arange(nc, dtype=np.int32))
    c.partner.assign(np.where(g["body_b"] >= 0, g["body_b"], nb).astype(np.int32))
    c.body_a.assign(g["body_a"].astype(np.int32))
    c.body_b.assign(g["body_b"].astype(np.int32))
    c.normal.assign(g["normal"].astype(f32))
    c.point.assign(g["point"].astype(f32))
    c.gap.assign(np.zeros(nc, dtype=f32))
    c.mu.assign(problem.mu.astype(f32))
    stages.free_velocities(*sim.stage_args)
    stages.prepare_contacts(*sim.stage_args)  # W, W_s, body lists, as in a step
    c.bias.assign(g["bias"].astype(f32))  # the file's w_n in place of the law's bias
    stages.solve(*sim.stage_args)
    wp.synchronize_device(sim.device)
    P = c.P.numpy()[:nc].astype(np.float64)
    r = np.stack([P[:, 0], g["t_sign"] * P[:, 1]], 1).ravel()
    codes = c.code.numpy()[:nc] & Code.PATH_MASK
    return dict(r=r, error=error(problem, r), iterations=int(sim.scratch.iter_state.numpy()[0]),
                reconstruction_error=reconstruction_error(problem, g),
                paths=np.bincount(codes, minlength=len(LocalPath)), geometry=g)
