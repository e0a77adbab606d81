"""Contact preparation: local frame, lever arms, Delassus block, law bias, warm start.

With lever arms r_i = c - x_i the point velocity of body i is v_i + w_i x r_i (2D:
v_i + w_i perp(r_i)), and an impulse p at c changes it by K_i p with
    K_i = I / m_i - [r_i]x I_i^-1 [r_i]x          (2D: I / m_i + perp(r_i) perp(r_i)^T / I_i).
The local relative velocity is U = F^T (v_b(c) - v_a(c)), F = [n t s] (2D: [n t],
t = perp(n)), and the Delassus block is W = F^T (K_a + K_b) F (a wall contributes
nothing). For asymmetric bodies the coupling terms W_nt, W_ns are not zero.

Mass splitting (Tonge et al. 2012): a body with n contacts is seen by each of them as
carrying 1/n of its mass, so the block the Jacobi sweep solves with is
W_s = F^T (n_a K_a + n_b K_b) F. A fixed point still satisfies the contact law at the true
velocities, and the inflated blocks keep the parallel sweep from overshooting where a
body carries many contacts.
"""

from typing import Any

import warp as wp

from .dim import frame, instantiate, point_mobility, point_velocity, sym_pack, tangent, zero
from .rolling import tangential
from .enums import Law


@wp.func
def normal_bias(law: int, restitution: float, recovery: float, dt: float, d: float, un0: float):
    """The normal term of the local problem, q_n = U_free,n + bias, fixed for the step:
    - Law.QUASI_INELASTIC: bias = max(d, 0) / dt (a gap may close within the step; an
      overlap is not pushed apart);
    - Law.RESTITUTION: for contacts that close within the step (d + dt U^-_n <= 0, U^-_n the
      normal velocity at the start of the step), bias = e min(U^-_n, 0), i.e.
      U^+_n + e U^-_n >= 0; other contacts follow the quasi-inelastic law.
    recovery (Simulation's overlap_recovery, in [0, 1]) adds recovery min(d, 0) / dt to
    either: an overlap d < 0 must open at recovery |d| / dt, so that the fraction recovery
    of it is gone by the end of the step (1: the gap after the step is >= 0, a Signorini
    condition on positions; 0, the default: the laws above)."""
    push = recovery * wp.min(d, 0.0) / dt
    if law == Law.RESTITUTION and d + dt * un0 <= 0.0:
        return restitution * wp.min(un0, 0.0) + push
    return wp.max(d, 0.0) / dt + push


@wp.func
def relative_velocity(ba: int, bb: int, ra: Any, rb: Any, body_v: wp.array(dtype=Any), body_w: wp.array(dtype=Any)):
    """World relative velocity v_b(c) - v_a(c) (a wall, bb < 0, does not move)."""
    du = type(ra)(0.0)
    if bb >= 0:
        du = point_velocity(body_v[bb], body_w[bb], rb)
    return du - point_velocity(body_v[ba], body_w[ba], ra)


@wp.kernel
def prepare_contacts(
    dt: float,
    law: int,
    restitution: float,
    recovery: float,
    # Model:
    body_inv_mass: wp.array(dtype=float),
    # Data in:
    count: wp.array(dtype=int),
    body_x: wp.array(dtype=Any),
    body_v: wp.array(dtype=Any),
    body_w: wp.array(dtype=Any),
    inv_I_world: wp.array(dtype=Any),
    c_sphere_a: wp.array(dtype=int),
    c_partner: wp.array(dtype=int),
    c_body_a: wp.array(dtype=int),
    c_body_b: wp.array(dtype=int),
    c_normal: wp.array(dtype=Any),
    c_gap: wp.array(dtype=float),
    c_point: wp.array(dtype=Any),
    prev_sphere_start: wp.array(dtype=int),
    prev_sphere_count: wp.array(dtype=int),
    prev_partner: wp.array(dtype=int),
    prev_P_world: wp.array(dtype=Any),
    warm_start: int,
    mass_split: int,
    body_count: wp.array(dtype=int),
    # Contacts out:
    c_tangent: wp.array(dtype=Any),
    c_ra: wp.array(dtype=Any),
    c_rb: wp.array(dtype=Any),
    c_W: wp.array(dtype=Any),
    c_Ws: wp.array(dtype=Any),
    c_bias: wp.array(dtype=float),
    c_P: wp.array(dtype=Any),
    # Rolling resistance (no entries: none): the warm start of the moment impulse
    prev_M_world: wp.array(dtype=Any),
    c_M: wp.array(dtype=Any),
):
    c = wp.tid()
    if c >= count[0]:
        return
    n = c_normal[c]
    t = tangent(n)
    F = frame(n, t)
    ba = c_body_a[c]
    bb = c_body_b[c]
    p = c_point[c]
    ra = p - body_x[ba]
    Ka = point_mobility(body_inv_mass[ba], inv_I_world[ba], ra)
    K = Ka
    Ks = Ka
    if mass_split != 0:
        Ks = float(body_count[ba]) * Ka
    rb = type(ra)(0.0)
    if bb >= 0:
        rb = p - body_x[bb]
        Kb = point_mobility(body_inv_mass[bb], inv_I_world[bb], rb)
        K = K + Kb
        if mass_split != 0:
            Ks = Ks + float(body_count[bb]) * Kb
        else:
            Ks = Ks + Kb
    # symmetric by construction; remove float round-off asymmetry
    W = wp.transpose(F) * K * F
    W = 0.5 * (W + wp.transpose(W))
    Ws = wp.transpose(F) * Ks * F
    Ws = 0.5 * (Ws + wp.transpose(Ws))
    c_tangent[c] = t
    c_ra[c] = ra
    c_rb[c] = rb
    c_W[c] = sym_pack(W)
    c_Ws[c] = sym_pack(Ws)
    un0 = wp.dot(n, relative_velocity(ba, bb, ra, rb, body_v, body_w))
    c_bias[c] = normal_bias(law, restitution, recovery, dt, c_gap[c], un0)
    # warm start: same sphere pair last step, impulse re-expressed in the new frame
    # (the moment impulse: the part of last step's in the new tangent plane)
    P = type(n)(0.0)
    rolling = c_M.shape[0] > 0
    M = zero(c_M)
    if warm_start != 0:
        i = c_sphere_a[c]
        j = c_partner[c]
        k0 = prev_sphere_start[i]
        for k in range(k0, k0 + prev_sphere_count[i]):
            if prev_partner[k] == j:
                P = wp.transpose(F) * prev_P_world[k]
                if rolling:
                    M = tangential(prev_M_world[k], n)
    c_P[c] = P
    if rolling:
        c_M[c] = M


@wp.kernel
def save_warm_start(
    capacity: int,
    count: wp.array(dtype=int),
    sphere_start: wp.array(dtype=int),
    sphere_count: wp.array(dtype=int),
    c_partner: wp.array(dtype=int),
    c_normal: wp.array(dtype=Any),
    c_tangent: wp.array(dtype=Any),
    c_P: wp.array(dtype=Any),
    c_M: wp.array(dtype=Any),
    # Out:
    prev_sphere_start: wp.array(dtype=int),
    prev_sphere_count: wp.array(dtype=int),
    prev_partner: wp.array(dtype=int),
    prev_P_world: wp.array(dtype=Any),
    prev_M_world: wp.array(dtype=Any),
):
    """Thread k copies contact k (k < capacity) and, for k < n_spheres, sphere k's range."""
    k = wp.tid()
    if k < sphere_start.shape[0]:
        s0 = sphere_start[k]
        prev_sphere_start[k] = s0
        # clamp to what was actually written
        prev_sphere_count[k] = wp.max(0, wp.min(sphere_count[k], capacity - s0))
    if k < capacity:
        if k < count[0]:
            prev_partner[k] = c_partner[k]
            prev_P_world[k] = frame(c_normal[k], c_tangent[k]) * c_P[k]
            if c_M.shape[0] > 0:
                prev_M_world[k] = c_M[k]
        else:
            prev_partner[k] = -1


for _k in (prepare_contacts, save_warm_start):
    instantiate(_k)
