"""Atomic-scatter accumulation: the alternative to the per-body gather, kept for the
comparison of speed and reproducibility (`SolverSettings(accumulate="atomic")`, 2D and 3D).

The sweep solves each contact exactly as `jacobi.contact_sweep` does (`solve_contact`),
then adds the change of its impulse straight into per-body velocity increments with float
atomics; a body kernel then applies and clears the increments. Same Jacobi iterate in
exact arithmetic, but float additions land in whatever order the hardware schedules them:
on a GPU two runs differ in the last bits, and a chaotic flow then drifts apart.
"""

from typing import Any

import warp as wp

from .dim import instantiate, moment
from .jacobi import solve_contact


@wp.kernel
def contact_sweep_scatter(
    relaxation: float,
    law: int,
    iter_state: wp.array(dtype=int),
    count: wp.array(dtype=int),
    # Model:
    body_inv_mass: wp.array(dtype=float),
    inv_I_world: wp.array(dtype=Any),
    # Contacts in:
    c_body_a: wp.array(dtype=int),
    c_body_b: wp.array(dtype=int),
    c_normal: wp.array(dtype=Any),
    c_tangent: wp.array(dtype=Any),
    c_ra: wp.array(dtype=Any),
    c_rb: wp.array(dtype=Any),
    c_W: wp.array(dtype=Any),
    c_mu: wp.array(dtype=float),
    c_bias: wp.array(dtype=float),
    # Iterate in:
    body_v: wp.array(dtype=Any),
    body_w: wp.array(dtype=Any),
    # In/out:
    c_P: wp.array(dtype=Any),
    c_code: wp.array(dtype=int),
    iter_max: wp.array(dtype=float),
    # Out (atomic):
    body_dv: wp.array(dtype=Any),
    body_dw: wp.array(dtype=Any),
):
    c = wp.tid()
    if iter_state[1] != 0 or c >= count[0]:
        return
    ba = c_body_a[c]
    bb = c_body_b[c]
    F, P_old, P_new = solve_contact(c, relaxation, law, ba, bb, c_normal, c_tangent, c_ra, c_rb, c_W, c_mu, c_bias,
                                    body_v, body_w, c_P, c_code, iter_max, 0)
    dp = F * (P_new - P_old)
    # signs as in the gather: side a takes -P, side b +P
    wp.atomic_sub(body_dv, ba, body_inv_mass[ba] * dp)
    wp.atomic_sub(body_dw, ba, inv_I_world[ba] * moment(c_ra[c], dp))
    if bb >= 0:
        wp.atomic_add(body_dv, bb, body_inv_mass[bb] * dp)
        wp.atomic_add(body_dw, bb, inv_I_world[bb] * moment(c_rb[c], dp))


@wp.kernel
def apply_increments(
    iter_state: wp.array(dtype=int),
    # In/out:
    body_dv: wp.array(dtype=Any),
    body_dw: wp.array(dtype=Any),
    body_v: wp.array(dtype=Any),
    body_w: wp.array(dtype=Any),
):
    b = wp.tid()
    if iter_state[1] != 0:
        return
    dv = body_dv[b]
    dw = body_dw[b]
    body_v[b] = body_v[b] + dv
    body_w[b] = body_w[b] + dw
    body_dv[b] = type(dv)(0.0)
    body_dw[b] = type(dw)(0.0)


for _k in (contact_sweep_scatter, apply_increments):
    instantiate(_k)
