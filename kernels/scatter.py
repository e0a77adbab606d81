"""Atomic-scatter accumulation: the alternative to the per-body gather, kept for the
comparison of speed and reproducibility (`SolverSettings(accumulate="atomic")`, 3D).

The sweep solves each contact exactly as `jacobi.contact_sweep` does (`solve_contact`),
then adds the change
of its impulse straight into per-body velocity increments with float atomics; a body
kernel then applies and clears the increments. Same Jacobi iterate in exact arithmetic,
but float additions land in whatever order the hardware schedules them: on a GPU two
runs differ in the last bits, and a chaotic flow then drifts apart.
"""

import warp as wp

from .jacobi import solve_contact


@wp.kernel
def contact_sweep_scatter(
    relaxation: float,
    iter_state: wp.array(dtype=int),
    count: wp.array(dtype=int),
    # Model:
    body_inv_mass: wp.array(dtype=float),
    inv_I_world: wp.array(dtype=wp.mat33),
    # Contacts in:
    c_body_a: wp.array(dtype=int),
    c_body_b: wp.array(dtype=int),
    c_normal: wp.array(dtype=wp.vec3),
    c_tangent: wp.array(dtype=wp.vec3),
    c_ra: wp.array(dtype=wp.vec3),
    c_rb: wp.array(dtype=wp.vec3),
    c_W: wp.array(dtype=wp.mat33),
    c_mu: wp.array(dtype=float),
    c_bias: wp.array(dtype=float),
    # Iterate in:
    body_v: wp.array(dtype=wp.vec3),
    body_w: wp.array(dtype=wp.vec3),
    # In/out:
    c_P: wp.array(dtype=wp.vec3),
    c_code: wp.array(dtype=int),
    iter_max: wp.array(dtype=float),
    # Out (atomic):
    body_dv: wp.array(dtype=wp.vec3),
    body_dw: wp.array(dtype=wp.vec3),
):
    c = wp.tid()
    if iter_state[1] != 0 or c >= count[0]:
        return
    ba = c_body_a[c]
    bb = c_body_b[c]
    F, P_old, P_new = solve_contact(c, relaxation, ba, bb, c_normal, c_tangent, c_ra, c_rb, c_W, c_mu, c_bias,
                                    body_v, body_w, c_P, c_code, iter_max)
    dp = F * (P_new - P_old)
    # signs as in the gather: side a takes -P, side b +P
    wp.atomic_sub(body_dv, ba, body_inv_mass[ba] * dp)
    wp.atomic_sub(body_dw, ba, inv_I_world[ba] * wp.cross(c_ra[c], dp))
    if bb >= 0:
        wp.atomic_add(body_dv, bb, body_inv_mass[bb] * dp)
        wp.atomic_add(body_dw, bb, inv_I_world[bb] * wp.cross(c_rb[c], dp))


@wp.kernel
def apply_increments(
    iter_state: wp.array(dtype=int),
    # In/out:
    body_dv: wp.array(dtype=wp.vec3),
    body_dw: wp.array(dtype=wp.vec3),
    body_v: wp.array(dtype=wp.vec3),
    body_w: wp.array(dtype=wp.vec3),
):
    b = wp.tid()
    if iter_state[1] != 0:
        return
    body_v[b] = body_v[b] + body_dv[b]
    body_w[b] = body_w[b] + body_dw[b]
    body_dv[b] = wp.vec3(0.0, 0.0, 0.0)
    body_dw[b] = wp.vec3(0.0, 0.0, 0.0)
