"""Contact preparation: local frame, lever arms, Delassus block, warm start.

With lever arms r_i = c - x_i the point velocity of body i is v_i + w_i x r_i, and an
impulse p at c changes it by K_i p with
    K_i = I / m_i - [r_i]x I_i^-1 [r_i]x          (I_i^-1 in the world frame).
The local relative velocity is U = F^T (v_b + w_b x r_b - v_a - w_a x r_a), F = [n t s],
and the Delassus block is W = F^T (K_a + K_b) F (a wall contributes nothing). For
asymmetric bodies the coupling terms W_nt, W_ns are not zero.

Mass splitting (Tonge et al. 2012): a body with n contacts is seen by each of them as
carrying 1/n of its mass, so the block the Jacobi sweep solves with is
W_s = F^T (n_a K_a + n_b K_b) F. A fixed point still satisfies the contact law at the true
velocities, and the inflated blocks keep the parallel sweep from overshooting where a
body carries many contacts.
"""

import warp as wp

from .bodies import skew

# Laws: the normal part of the local problem is q_n = U_free,n + bias, with the bias fixed
# for the step (computed here, once, not in every sweep):
# - LAW_QUASI_INELASTIC: bias = max(d, 0) / dt (a gap may close within the step; an
#   overlap is not pushed apart);
# - LAW_RESTITUTION: for contacts that close within the step (d + dt U^-_n <= 0, with U^-_n
#   the normal velocity at the start of the step), bias = e min(U^-_n, 0), i.e.
#   U^+_n + e U^-_n >= 0; other contacts follow the quasi-inelastic law.
LAW_QUASI_INELASTIC = wp.constant(0)
LAW_RESTITUTION = wp.constant(1)


@wp.func
def normal_bias(law: int, restitution: float, dt: float, d: float, un0: float):
    if law == LAW_RESTITUTION and d + dt * un0 <= 0.0:
        return restitution * wp.min(un0, 0.0)
    return wp.max(d, 0.0) / dt


@wp.func
def tangent_basis(n: wp.vec3):
    """A unit tangent t orthogonal to n (s = n x t completes the frame)."""
    a = wp.vec3(1.0, 0.0, 0.0)
    if wp.abs(n[0]) > 0.57735:
        a = wp.vec3(0.0, 1.0, 0.0)
    t = wp.normalize(a - wp.dot(a, n) * n)
    return t


@wp.func
def frame_matrix(n: wp.vec3, t: wp.vec3):
    """F = [n t s] with s = n x t (columns)."""
    s = wp.cross(n, t)
    return wp.mat33(n[0], t[0], s[0], n[1], t[1], s[1], n[2], t[2], s[2])


@wp.func
def point_mobility(inv_mass: float, inv_I: wp.mat33, r: wp.vec3):
    S = skew(r)
    return inv_mass * wp.identity(n=3, dtype=float) - S * inv_I * S


@wp.func
def relative_velocity(
    ba: int, bb: int, ra: wp.vec3, rb: wp.vec3,
    body_v: wp.array(dtype=wp.vec3), body_w: wp.array(dtype=wp.vec3),
):
    """World relative velocity v_b(c) - v_a(c)."""
    du = wp.vec3(0.0, 0.0, 0.0)
    if bb >= 0:
        du = body_v[bb] + wp.cross(body_w[bb], rb)
    du = du - (body_v[ba] + wp.cross(body_w[ba], ra))
    return du


@wp.kernel
def prepare_contacts(
    dt: float,
    law: int,
    restitution: float,
    # Model:
    body_inv_mass: wp.array(dtype=float),
    # Data in:
    count: wp.array(dtype=int),
    body_x: wp.array(dtype=wp.vec3),
    body_v: wp.array(dtype=wp.vec3),
    body_w: wp.array(dtype=wp.vec3),
    inv_I_world: wp.array(dtype=wp.mat33),
    c_sphere_a: wp.array(dtype=int),
    c_partner: wp.array(dtype=int),
    c_body_a: wp.array(dtype=int),
    c_body_b: wp.array(dtype=int),
    c_normal: wp.array(dtype=wp.vec3),
    c_gap: wp.array(dtype=float),
    c_point: wp.array(dtype=wp.vec3),
    prev_sphere_start: wp.array(dtype=int),
    prev_sphere_count: wp.array(dtype=int),
    prev_partner: wp.array(dtype=int),
    prev_P_world: wp.array(dtype=wp.vec3),
    warm_start: int,
    mass_split: int,
    body_count: wp.array(dtype=int),
    # Contacts out:
    c_tangent: wp.array(dtype=wp.vec3),
    c_ra: wp.array(dtype=wp.vec3),
    c_rb: wp.array(dtype=wp.vec3),
    c_W: wp.array(dtype=wp.mat33),
    c_Ws: wp.array(dtype=wp.mat33),
    c_bias: wp.array(dtype=float),
    c_P: wp.array(dtype=wp.vec3),
):
    c = wp.tid()
    if c >= count[0]:
        return
    n = c_normal[c]
    t = tangent_basis(n)
    F = frame_matrix(n, t)
    ba = c_body_a[c]
    bb = c_body_b[c]
    p = c_point[c]
    ra = p - body_x[ba]
    Ka = point_mobility(body_inv_mass[ba], inv_I_world[ba], ra)
    K = Ka
    Ks = Ka
    if mass_split != 0:
        Ks = float(body_count[ba]) * Ka
    rb = wp.vec3(0.0, 0.0, 0.0)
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
    c_W[c] = W
    c_Ws[c] = Ws
    un0 = wp.dot(n, relative_velocity(ba, bb, ra, rb, body_v, body_w))
    c_bias[c] = normal_bias(law, restitution, dt, c_gap[c], un0)
    # warm start: same sphere pair last step, impulse re-expressed in the new frame
    P = wp.vec3(0.0, 0.0, 0.0)
    if warm_start != 0:
        i = c_sphere_a[c]
        j = c_partner[c]
        k0 = prev_sphere_start[i]
        for k in range(k0, k0 + prev_sphere_count[i]):
            if prev_partner[k] == j:
                P = wp.transpose(F) * prev_P_world[k]
    c_P[c] = P


@wp.kernel
def save_warm_start(
    capacity: int,
    count: wp.array(dtype=int),
    sphere_start: wp.array(dtype=int),
    sphere_count: wp.array(dtype=int),
    c_partner: wp.array(dtype=int),
    c_normal: wp.array(dtype=wp.vec3),
    c_tangent: wp.array(dtype=wp.vec3),
    c_P: wp.array(dtype=wp.vec3),
    # Out:
    prev_sphere_start: wp.array(dtype=int),
    prev_sphere_count: wp.array(dtype=int),
    prev_partner: wp.array(dtype=int),
    prev_P_world: wp.array(dtype=wp.vec3),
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
            prev_P_world[k] = frame_matrix(c_normal[k], c_tangent[k]) * c_P[k]
        else:
            prev_partner[k] = -1


# ---------------------------------------------------------------------- 2D
# Frame (n, t) with t = perp(n) = (-n_y, n_x). The point velocity of a planar body is
# v + w perp(r), and an impulse p at c changes it by K p with
#     K = I / m + perp(r) perp(r)^T / I_polar,
# so W = F^T (K_a + K_b) F is 2x2 with the coupling term
#     W_nt = -sum_i (r_i . n)(r_i . t) / I_i,
# non-zero whenever a lever arm is not along the normal (grains that are not disks).


@wp.func
def perp(a: wp.vec2):
    return wp.vec2(-a[1], a[0])


@wp.func
def cross_2d(a: wp.vec2, b: wp.vec2):
    return a[0] * b[1] - a[1] * b[0]


@wp.func
def frame_matrix_2d(n: wp.vec2):
    """F = [n t] (columns), t = perp(n)."""
    return wp.mat22(n[0], -n[1], n[1], n[0])


@wp.func
def point_mobility_2d(inv_mass: float, inv_I: float, r: wp.vec2):
    p = perp(r)
    return wp.mat22(inv_mass + inv_I * p[0] * p[0], inv_I * p[0] * p[1],
                    inv_I * p[1] * p[0], inv_mass + inv_I * p[1] * p[1])


@wp.func
def relative_velocity_2d(
    ba: int, bb: int, ra: wp.vec2, rb: wp.vec2,
    body_v: wp.array(dtype=wp.vec2), body_w: wp.array(dtype=float),
):
    du = wp.vec2(0.0, 0.0)
    if bb >= 0:
        du = body_v[bb] + body_w[bb] * perp(rb)
    return du - (body_v[ba] + body_w[ba] * perp(ra))


@wp.kernel
def prepare_contacts_2d(
    dt: float,
    law: int,
    restitution: float,
    # Model:
    body_inv_mass: wp.array(dtype=float),
    # Data in:
    count: wp.array(dtype=int),
    body_x: wp.array(dtype=wp.vec2),
    body_v: wp.array(dtype=wp.vec2),
    body_w: wp.array(dtype=float),
    inv_I_world: wp.array(dtype=float),
    c_sphere_a: wp.array(dtype=int),
    c_partner: wp.array(dtype=int),
    c_body_a: wp.array(dtype=int),
    c_body_b: wp.array(dtype=int),
    c_normal: wp.array(dtype=wp.vec2),
    c_gap: wp.array(dtype=float),
    c_point: wp.array(dtype=wp.vec2),
    prev_sphere_start: wp.array(dtype=int),
    prev_sphere_count: wp.array(dtype=int),
    prev_partner: wp.array(dtype=int),
    prev_P_world: wp.array(dtype=wp.vec2),
    warm_start: int,
    mass_split: int,
    body_count: wp.array(dtype=int),
    # Contacts out:
    c_tangent: wp.array(dtype=wp.vec2),
    c_ra: wp.array(dtype=wp.vec2),
    c_rb: wp.array(dtype=wp.vec2),
    c_W: wp.array(dtype=wp.mat22),
    c_Ws: wp.array(dtype=wp.mat22),
    c_bias: wp.array(dtype=float),
    c_P: wp.array(dtype=wp.vec2),
):
    """The 2D twin of `prepare_contacts`."""
    c = wp.tid()
    if c >= count[0]:
        return
    n = c_normal[c]
    F = frame_matrix_2d(n)
    ba = c_body_a[c]
    bb = c_body_b[c]
    p = c_point[c]
    ra = p - body_x[ba]
    Ka = point_mobility_2d(body_inv_mass[ba], inv_I_world[ba], ra)
    K = Ka
    Ks = Ka
    if mass_split != 0:
        Ks = float(body_count[ba]) * Ka
    rb = wp.vec2(0.0, 0.0)
    if bb >= 0:
        rb = p - body_x[bb]
        Kb = point_mobility_2d(body_inv_mass[bb], inv_I_world[bb], rb)
        K = K + Kb
        if mass_split != 0:
            Ks = Ks + float(body_count[bb]) * Kb
        else:
            Ks = Ks + Kb
    W = wp.transpose(F) * K * F
    W = 0.5 * (W + wp.transpose(W))
    Ws = wp.transpose(F) * Ks * F
    Ws = 0.5 * (Ws + wp.transpose(Ws))
    c_tangent[c] = perp(n)
    c_ra[c] = ra
    c_rb[c] = rb
    c_W[c] = W
    c_Ws[c] = Ws
    un0 = wp.dot(n, relative_velocity_2d(ba, bb, ra, rb, body_v, body_w))
    c_bias[c] = normal_bias(law, restitution, dt, c_gap[c], un0)
    P = wp.vec2(0.0, 0.0)
    if warm_start != 0:
        i = c_sphere_a[c]
        j = c_partner[c]
        k0 = prev_sphere_start[i]
        for k in range(k0, k0 + prev_sphere_count[i]):
            if prev_partner[k] == j:
                P = wp.transpose(F) * prev_P_world[k]
    c_P[c] = P


@wp.kernel
def save_warm_start_2d(
    capacity: int,
    count: wp.array(dtype=int),
    sphere_start: wp.array(dtype=int),
    sphere_count: wp.array(dtype=int),
    c_partner: wp.array(dtype=int),
    c_normal: wp.array(dtype=wp.vec2),
    c_tangent: wp.array(dtype=wp.vec2),
    c_P: wp.array(dtype=wp.vec2),
    # Out:
    prev_sphere_start: wp.array(dtype=int),
    prev_sphere_count: wp.array(dtype=int),
    prev_partner: wp.array(dtype=int),
    prev_P_world: wp.array(dtype=wp.vec2),
):
    k = wp.tid()
    if k < sphere_start.shape[0]:
        s0 = sphere_start[k]
        prev_sphere_start[k] = s0
        prev_sphere_count[k] = wp.max(0, wp.min(sphere_count[k], capacity - s0))
    if k < capacity:
        if k < count[0]:
            prev_partner[k] = c_partner[k]
            prev_P_world[k] = frame_matrix_2d(c_normal[k]) * c_P[k]
        else:
            prev_partner[k] = -1
