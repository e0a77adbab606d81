"""The engine's local contact solver on NumPy arrays, and float64 checks of its answers.

`solve_3d` launches the very `wp.func` the engine's Jacobi sweep calls
(`grainwarp.kernels.local_solver.solve_local_3d`) on a batch of independent problems

    u = W P + u_free,   Signorini on (u_n, P_n),   Coulomb on (u_T, P_T),

with the frame order (n, t, s). `u_free` already holds any gap term of the law
(max(d, 0)/dt for the quasi-inelastic law).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

from .kernels import local_solver as _ls
from .kernels.enums import PATH_NAMES, Code


@dataclass
class LocalResult:
    """Result of a batch of local solves.

    P: (N, 3) float64 impulses in (n, t, s).
    path: (N,) int, index into PATH_NAMES.
    ill_posed: (N,) bool, mu |W_nT| >= W_nn (the cone boundary is no ellipse).
    newton_iterations: (N,) int, Newton iterations spent (0 when Newton was not tried).
    """

    P: np.ndarray
    path: np.ndarray
    ill_posed: np.ndarray
    newton_iterations: np.ndarray

    def path_counts(self) -> dict:
        return {name: int(np.sum(self.path == k)) for k, name in enumerate(PATH_NAMES)}


def decode(code: np.ndarray):
    """Split the packed solver code into (path, ill_posed, newton_iterations)."""
    code = np.asarray(code)
    return code & Code.PATH_MASK, (code & Code.ILL_POSED) != 0, code >> Code.ITER_SHIFT


def _check_batch(W, u_free, mu, d: int = 3):
    """Validate and broadcast a batch of d-dimensional problems (float64 copies)."""
    W = np.asarray(W, dtype=np.float64)
    u_free = np.asarray(u_free, dtype=np.float64)
    if W.ndim == 2:
        W = W[None]
    if u_free.ndim == 1:
        u_free = u_free[None]
    if W.shape[1:] != (d, d):
        raise ValueError(f"W must have shape (N, {d}, {d}), got {W.shape}")
    n = W.shape[0]
    if u_free.shape != (n, d):
        raise ValueError(f"u_free must have shape ({n}, {d}) to match W, got {u_free.shape}")
    mu = np.broadcast_to(np.asarray(mu, dtype=np.float64), (n,)).copy()
    if np.any(~np.isfinite(mu)) or np.any(mu < 0):
        raise ValueError("mu must be finite and >= 0")
    if not (np.all(np.isfinite(W)) and np.all(np.isfinite(u_free))):
        raise ValueError("W and u_free must be finite (no NaN or inf)")
    if np.any(W[:, 0, 0] <= 0):
        raise ValueError("W[:, 0, 0] (W_nn) must be > 0")
    return W, u_free, mu


def _solve(W, u_free, mu, d, device) -> LocalResult:
    W, u_free, mu = _check_batch(W, u_free, mu, d)
    n = W.shape[0]
    vec, mat = (wp.vec3, wp.mat33) if d == 3 else (wp.vec2, wp.mat22)
    with wp.ScopedDevice(device):
        w_d = wp.array(W.astype(np.float32), dtype=mat)
        q_d = wp.array(u_free.astype(np.float32), dtype=vec)
        mu_d = wp.array(mu.astype(np.float32), dtype=float)
        p_d = wp.zeros(n, dtype=vec)
        c_d = wp.zeros(n, dtype=int)
        wp.launch(_ls.solve_local_batch, n, inputs=[w_d, q_d, mu_d], outputs=[p_d, c_d])
        P = p_d.numpy().astype(np.float64)
        code = c_d.numpy()
    path, ill, iters = decode(code)
    return LocalResult(P=P, path=path, ill_posed=ill, newton_iterations=iters)


def solve_3d(W, u_free, mu, device="cpu") -> LocalResult:
    """Solve N independent 3D frictional contacts with the engine's local solver.

    W: (N, 3, 3) Delassus blocks, u_free: (N, 3) free local velocities, mu: scalar or (N,).
    Computation is float32 on `device`, as in the engine.
    """
    return _solve(W, u_free, mu, 3, device)


def solve_2d(W, u_free, mu, device="cpu") -> LocalResult:
    """Solve N independent 2D frictional contacts (frame (n, t)) with the engine's
    closed-form local solver. W: (N, 2, 2), u_free: (N, 2), mu: scalar or (N,).
    The closed-form slide is reported on the "newton" path."""
    return _solve(W, u_free, mu, 2, device)


def project_cone(z: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """Euclidean projection of z = (z_n, z_T) rows onto {|P_T| <= mu P_n}."""
    z = np.asarray(z, dtype=np.float64)
    mu = np.broadcast_to(mu, z.shape[:1])
    zn = z[:, 0]
    zt = z[:, 1:]
    nt = np.linalg.norm(zt, axis=1)
    out = np.zeros_like(z)
    inside = nt <= mu * zn
    out[inside] = z[inside]
    polar = mu * nt <= -zn
    side = ~inside & ~polar
    a = (zn[side] + mu[side] * nt[side]) / (1.0 + mu[side] ** 2)
    out[side, 0] = a
    out[side, 1:] = (mu[side] * a / nt[side])[:, None] * zt[side]
    return out


def natural_map_residual(W, u_free, mu, P) -> np.ndarray:
    """Per-problem natural-map residual |P - proj_K(P - u_hat)| / max(|q|, |P|, |u|), float64,
    with u = W P + q and u_hat = u + mu |u_T| e_n (De Saxce's modified velocity). Zero iff
    (P, u) satisfies Signorini and Coulomb exactly."""
    W = np.asarray(W, dtype=np.float64)
    if W.shape[-2:] == (2, 2):  # 2D: embed in 3D with a decoupled third direction
        W2, q2, mu = _check_batch(W, u_free, mu, 2)
        W = np.zeros((len(W2), 3, 3))
        W[:, :2, :2] = W2
        W[:, 2, 2] = 1.0
        q = np.concatenate([q2, np.zeros((len(q2), 1))], 1)
        P = np.concatenate([np.asarray(P, dtype=np.float64).reshape(q2.shape), np.zeros((len(q2), 1))], 1)
    else:
        W, q, mu = _check_batch(W, u_free, mu)
        P = np.asarray(P, dtype=np.float64).reshape(q.shape)
    u = np.einsum("nij,nj->ni", W, P) + q
    uh = u.copy()
    uh[:, 0] += mu * np.linalg.norm(u[:, 1:], axis=1)
    r = np.linalg.norm(P - project_cone(P - uh, mu), axis=1)
    scale = np.maximum.reduce(
        [np.linalg.norm(q, axis=1), np.linalg.norm(P, axis=1), np.linalg.norm(u, axis=1), np.full(len(q), 1e-300)]
    )
    return r / scale


def ill_posed_2d(W, mu) -> np.ndarray:
    """mu |W_nt| >= W_nn: the 2D Painleve condition -1 < -mu W_nt / W_nn < 1 fails."""
    W = np.asarray(W, dtype=np.float64).reshape(-1, 2, 2)
    return np.broadcast_to(mu, W.shape[:1]) * np.abs(W[:, 0, 1]) >= W[:, 0, 0]


def ill_posed_3d(W, mu) -> np.ndarray:
    """mu |W_nT| >= W_nn: the cone boundary is no ellipse and uniqueness is lost."""
    W = np.asarray(W, dtype=np.float64).reshape(-1, 3, 3)
    return np.broadcast_to(mu, W.shape[:1]) * np.hypot(W[:, 0, 1], W[:, 0, 2]) >= W[:, 0, 0]


def solve_rolling(A, normal, w0, g):
    """The engine's exact rolling-resistance solve (`kernels.rolling.rolling_solve`) on a
    batch: M in the plane normal to `normal` with |M| <= g minimising
    M.A M / 2 + w0.M (stick, or the circle where the rolling velocity opposes M).
    3D: A (N, 3, 3) symmetric positive definite, normal (N, 3) unit, w0 (N, 3), g (N,);
    2D: A (N,), normal (N, 2), w0 (N,), g (N,). Returns M, float64 (N, 3) or (N,)."""
    from .kernels import rolling as _rl

    A = np.asarray(A, dtype=np.float64)
    normal = np.asarray(normal, dtype=np.float64)
    types = (wp.mat33, wp.vec3, wp.vec3) if normal.shape[-1] == 3 else (float, wp.vec2, float)
    f32 = np.float32
    arrays = [wp.array(np.asarray(x).astype(f32), dtype=ty, device="cpu") for x, ty in zip((A, normal, w0), types)]
    g = wp.array(np.asarray(g, dtype=f32), dtype=float, device="cpu")
    out = wp.zeros(len(normal), dtype=types[2], device="cpu")
    wp.launch(_rl.solve_batch, dim=len(normal), inputs=[*arrays, g], outputs=[out], device="cpu")
    return out.numpy().astype(np.float64)
