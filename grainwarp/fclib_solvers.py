"""Host side of the assembled-problem solvers (`grainwarp.fclib.solve`)."""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp
import warp as wp

from .kernels import assembled as ka
from .kernels.enums import Method
from .problems import SolveResult, error

METHODS = Method.names()
PARALLEL = ("jacobi", "jacobi_scaled", "nesterov")  # methods whose sweep writes a second buffer
PATIENCE = 5  # checks without a new best error before the safeguard steps in
BACKOFF = 0.7  # relaxation factor of each safeguard restart
MAX_RESTARTS = 8


def block_csr(W: sp.csr_matrix, d: int):
    """Split W into d x d blocks: (row_ptr, col, blocks, diag). Every diagonal block is
    kept even when it is zero, so each contact has its W_aa."""
    B = sp.bsr_matrix(W + sp.identity(W.shape[0], format="csr") * 0.0, blocksize=(d, d))
    B.sort_indices()
    n = W.shape[0] // d
    row_ptr = B.indptr.astype(np.int32)
    col = B.indices.astype(np.int32)
    blocks = B.data
    diag = np.full(n, -1, dtype=np.int32)
    for a in range(n):
        s, e = row_ptr[a], row_ptr[a + 1]
        k = np.nonzero(col[s:e] == a)[0]
        if len(k):
            diag[a] = s + k[0]
    if np.any(diag < 0):
        raise ValueError("W has a zero diagonal block: a contact without its own Delassus block")
    return row_ptr, col, blocks, diag


def greedy_colors(row_ptr, col) -> np.ndarray:
    """Colour contacts so that no two of one colour share a block of W (greedy, in
    contact order: deterministic)."""
    n = len(row_ptr) - 1
    color = np.full(n, -1, dtype=np.int64)
    for a in range(n):
        nb = col[row_ptr[a]:row_ptr[a + 1]]
        used = set(color[nb][color[nb] >= 0].tolist())
        k = 0
        while k in used:
            k += 1
        color[a] = k
    return color


def solve(problem, method, tol, max_iter, relaxation, check_every, device, r0, diag_blocks=None, safeguard=True):
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if not (0 < relaxation <= 2):
        raise ValueError(f"relaxation must be in (0, 2], got {relaxation}")
    if max_iter < 1 or check_every < 1:
        raise ValueError("max_iter and check_every must be >= 1")
    d, n = problem.dim, problem.n_contacts
    row_ptr, col, blocks, diag = block_csr(problem.W, d)
    if np.any(blocks[diag][:, 0, 0] <= 0):
        raise ValueError("W_nn must be > 0 for every contact")
    vec, mat = (wp.vec3, wp.mat33) if d == 3 else (wp.vec2, wp.mat22)
    scale = np.diff(row_ptr).astype(np.float64) if method in ("jacobi_scaled", "nesterov") else np.ones(n)
    if diag_blocks is not None:  # Jacobi with given diagonal blocks D_a (e.g. the engine's mass-split W_s)
        if method not in ("jacobi", "nesterov"):
            raise ValueError(f"diag_blocks is for method='jacobi' or 'nesterov', got {method!r}")
        D = np.asarray(diag_blocks, dtype=np.float64).reshape(n, d, d)
    else:
        D = scale[:, None, None] * blocks[diag]
    with wp.ScopedDevice(device):
        a_row = wp.array(row_ptr, dtype=int)
        a_col = wp.array(col, dtype=int)
        a_blk = wp.array(blocks.astype(np.float32), dtype=mat)
        a_diag = wp.array(diag, dtype=int)
        a_q = wp.array(problem.q.reshape(n, d).astype(np.float32), dtype=vec)
        a_mu = wp.array(problem.mu.astype(np.float32), dtype=float)
        a_D = wp.array(D.astype(np.float32), dtype=mat)
        r_init = np.zeros((n, d)) if r0 is None else np.asarray(r0, dtype=np.float64).reshape(n, d)
        r = wp.array(r_init.astype(np.float32), dtype=vec)
        r2 = wp.zeros_like(r)
        code = wp.zeros(n, dtype=int)
        omega = [float(relaxation)]  # the safeguard lowers it
        if method == "gauss_seidel":
            kern = ka.gauss_seidel_sweep

            def sweep():
                wp.launch(kern, 1, inputs=[n, a_row, a_col, a_blk, a_diag, a_q, a_mu, omega[0], r, code])
        elif method == "colored_gauss_seidel":
            color = greedy_colors(row_ptr, col)
            groups = [wp.array(np.nonzero(color == k)[0].astype(np.int32), dtype=int) for k in range(color.max() + 1)]

            def sweep():
                for g in groups:
                    wp.launch(ka.colored_gauss_seidel_sweep, g.shape[0], inputs=[g, a_row, a_col, a_blk, a_diag, a_q,
                                                                                  a_mu, omega[0], r, code])
        elif method == "nesterov":
            # bufs[0] = x^k (the result), bufs[1] = x^{k-1}, y: the extrapolated point
            y = wp.zeros_like(r)
            bufs = [r, r2]
            accel = {"theta": 1.0}

            def sweep():
                wp.launch(ka.jacobi_sweep, n, inputs=[a_row, a_col, a_blk, a_D, a_q, a_mu, omega[0], y, bufs[1], code])
                theta = accel["theta"]
                theta_next = 0.5 * (1.0 + np.sqrt(1.0 + 4.0 * theta * theta))
                accel["theta"] = theta_next
                wp.launch(ka.extrapolate, n, inputs=[float((theta - 1.0) / theta_next), bufs[1], bufs[0], y])
                bufs.reverse()
        else:
            kern = ka.jacobi_sweep
            bufs = [r, r2]

            def sweep():
                wp.launch(kern, n, inputs=[a_row, a_col, a_blk, a_D, a_q, a_mu, omega[0],
                                           bufs[0], bufs[1], code])
                bufs.reverse()

        def current():
            return (bufs[0] if method in PARALLEL else r).numpy().astype(np.float64).ravel()

        def restart(x):
            """Back to x: the iterate (and, for nesterov, the extrapolated point, with no momentum)."""
            r.assign(x.reshape(n, d).astype(np.float32))
            if method in PARALLEL:
                bufs[:] = [r, r2]
            if method == "nesterov":
                wp.copy(y, r)
                wp.copy(r2, r)
                accel["theta"] = 1.0

        sweep()  # compile and warm up outside the timing
        wp.synchronize_device()
        restart(r_init.ravel())
        history = [(0, error(problem, r_init.ravel()), 0.0)]
        spent = 0.0
        it = 0
        err = history[0][1]
        best_err, best_x = err, r_init.ravel().copy()
        stale, restarts, diverged = 0, 0, False
        while it < max_iter and err > tol:
            k = min(check_every, max_iter - it)
            t = time.perf_counter()
            for _ in range(k):
                sweep()
            wp.synchronize_device()
            spent += time.perf_counter() - t
            it += k
            x = current()
            err = error(problem, x) if np.all(np.isfinite(x)) else float("inf")
            history.append((it, err, spent))
            if method == "nesterov" and err > history[-2][1]:
                restart(x)  # adaptive restart: the error rose since the last check, drop the momentum
            if err < best_err:
                best_err, best_x, stale = err, x.copy(), 0
            else:
                stale += 1
            if not np.isfinite(err) or (safeguard and stale >= PATIENCE):
                if not safeguard or restarts >= MAX_RESTARTS:
                    diverged = not np.isfinite(err) or err > 10.0 * best_err
                    break
                # back to the best iterate, with a smaller relaxation
                restarts += 1
                omega[0] *= BACKOFF
                stale = 0
                restart(best_x)
                err = best_err
        x = current()
        if safeguard and not (err <= best_err):
            x, err = best_x, best_err
    status = "converged" if err <= tol else ("diverged" if diverged or not np.isfinite(err) else "unconverged")
    return SolveResult(r=x, u=problem.W @ x + problem.q, error=err, iterations=it, seconds=spent,
                       method=method, history=history, status=status, restarts=restarts, relaxation=omega[0])
