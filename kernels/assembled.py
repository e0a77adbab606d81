"""Sweeps of the global solvers on assembled problems u = W r + q (fclib), W stored as
block CSR: the blocks W_ab of contact row a are blocks[row_ptr[a] : row_ptr[a + 1]] with
columns col[...]; diag[a] is the index of W_aa.

Jacobi: every contact, in parallel, against the reactions of the previous sweep r_in:
    q_a = sum_b W_ab r_in_b + q_a - D_a r_in_a,   P = local(D_a, q_a),
    r_out_a = r_in_a + omega (P - r_in_a),
with D_a = W_aa (plain), s_a W_aa with s_a the number of blocks in the row (scaled) or
any given block (the engine's mass-split W_s).
Nesterov: the Jacobi sweep taken from the extrapolated point y = x + beta (x - x_prev)
(`extrapolate`), beta from Nesterov's sequence, restarted by the host when the error rises.
Gauss-Seidel: one thread visits the contacts in order, each against the latest r (the
sequential reference; no parallelism).
"""

from typing import Any

import warp as wp

from .dim import instantiate
from .local_solver import contact_update


@wp.func
def row_velocity(a: int, row_ptr: wp.array(dtype=int), col: wp.array(dtype=int),
                 blocks: wp.array(dtype=Any), q: wp.array(dtype=Any), r: wp.array(dtype=Any)):
    """(W r + q)_a over the blocks of row a."""
    u = q[a]
    for k in range(row_ptr[a], row_ptr[a + 1]):
        u = u + blocks[k] * r[col[k]]
    return u


@wp.func
def row_update(a: int, D: Any, row_ptr: wp.array(dtype=int), col: wp.array(dtype=int),
               blocks: wp.array(dtype=Any), q: wp.array(dtype=Any), mu: float, relaxation: float,
               r: wp.array(dtype=Any)):
    """Contact a against reactions r: its own contribution D r_a removed, then the contact
    update every sweep makes (`local_solver.contact_update`). Returns (new r_a, code)."""
    ra = r[a]
    qa = row_velocity(a, row_ptr, col, blocks, q, r) - D * ra
    return contact_update(D, qa, ra, mu, relaxation)


@wp.kernel
def jacobi_sweep(
    # Problem:
    row_ptr: wp.array(dtype=int),
    col: wp.array(dtype=int),
    blocks: wp.array(dtype=Any),
    D_blocks: wp.array(dtype=Any),
    q: wp.array(dtype=Any),
    mu: wp.array(dtype=float),
    relaxation: float,
    # In:
    r_in: wp.array(dtype=Any),
    # Out:
    r_out: wp.array(dtype=Any),
    code: wp.array(dtype=int),
):
    a = wp.tid()
    ra, c = row_update(a, D_blocks[a], row_ptr, col, blocks, q, mu[a], relaxation, r_in)
    r_out[a] = ra
    code[a] = c


@wp.kernel
def gauss_seidel_sweep(
    n: int,
    row_ptr: wp.array(dtype=int),
    col: wp.array(dtype=int),
    blocks: wp.array(dtype=Any),
    diag: wp.array(dtype=int),
    q: wp.array(dtype=Any),
    mu: wp.array(dtype=float),
    relaxation: float,
    # In/out:
    r: wp.array(dtype=Any),
    code: wp.array(dtype=int),
):
    for a in range(n):
        ra, c = row_update(a, blocks[diag[a]], row_ptr, col, blocks, q, mu[a], relaxation, r)
        r[a] = ra
        code[a] = c


@wp.kernel
def colored_gauss_seidel_sweep(
    # Contacts of one colour (no two share a block of W):
    members: wp.array(dtype=int),
    row_ptr: wp.array(dtype=int),
    col: wp.array(dtype=int),
    blocks: wp.array(dtype=Any),
    diag: wp.array(dtype=int),
    q: wp.array(dtype=Any),
    mu: wp.array(dtype=float),
    relaxation: float,
    # In/out:
    r: wp.array(dtype=Any),
    code: wp.array(dtype=int),
):
    """Gauss-Seidel over one colour in parallel: contacts of a colour are not coupled, so
    each reads the latest reactions of every other colour and updates its own in place."""
    a = members[wp.tid()]
    ra, c = row_update(a, blocks[diag[a]], row_ptr, col, blocks, q, mu[a], relaxation, r)
    r[a] = ra
    code[a] = c


@wp.kernel
def extrapolate(
    beta: float,
    r_out: wp.array(dtype=Any),  # x^{k+1}
    r_in: wp.array(dtype=Any),  # x^k
    # Out:
    r: wp.array(dtype=Any),  # y = x^{k+1} + beta (x^{k+1} - x^k)
):
    a = wp.tid()
    r[a] = r_out[a] + beta * (r_out[a] - r_in[a])


for _k in (jacobi_sweep, gauss_seidel_sweep, colored_gauss_seidel_sweep, extrapolate):
    instantiate(_k)
