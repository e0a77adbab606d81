"""Rolling resistance: each contact's rolling moment impulse and its exact local solve
(docs/method.md, section 4).

A contact with rolling coefficient mu_r and effective radius R (r_i r_j / (r_i + r_j);
a wall: the sphere's radius) carries a moment impulse M, acting on side b as +M and on
side a as -M. Its law, with omega_r the relative rolling velocity (the part of
w_b - w_a in the contact's tangent plane; 2D: the scalar w_b - w_a):

    |M| <= mu_r R P_n,   and omega_r != 0  implies  M = -mu_r R P_n omega_r / |omega_r|.

For the contact alone, omega_r = omega_0 + A M with A = I_a^-1 + I_b^-1 projected on the
tangent plane (2x2, symmetric positive definite; 2D: the scalar sum). Given P_n the
local problem is solved exactly: stick M = -A^-1 omega_0 when it lies in the disk of
radius g = mu_r R P_n, else the point of the circle |M| = g where omega_r = -s M, s >= 0:
M(s) = -(A + s I)^-1 omega_0, s the root of 1/|M(s)| = 1/g, which Newton's method from
s = 0 reaches monotonically (the function is concave and increasing, as in trust-region
solvers).

Per-contact storage (only when the model has rolling resistance; else the arrays have
no entries and nothing here runs): c_roll (vec2: mu_r R, R), c_M (ang: world frame, in the
tangent plane in 3D).
"""

from typing import Any

import warp as wp

from .dim import moment, zero

NEWTON_ITERATIONS = wp.constant(30)


@wp.func
def rolling_on(c_roll: wp.array(dtype=wp.vec2)):
    return c_roll.shape[0] > 0


@wp.func
def rolling_moment(c: int, c_M: wp.array(dtype=Any), like: wp.array(dtype=Any)):
    """Contact c's rolling moment impulse, or the zero of like's element type when the
    model has none."""
    m = zero(like)
    if c_M.shape[0] > 0:
        m = c_M[c]
    return m


@wp.func
def tangential(m: wp.vec3, n: wp.vec3):
    """The part of m in the plane normal to n."""
    return m - wp.dot(m, n) * n


@wp.func
def tangential(m: float, n: wp.vec2):  # noqa: F811
    return m


@wp.func
def rolling_block(Ia: Any, Ib: Any, sa: float, sb: float, bb: int):
    """A = sa I_a^-1 + sb I_b^-1 (world; sa, sb: the mass-splitting factors, or 1)."""
    A = sa * Ia
    if bb >= 0:
        A = A + sb * Ib
    return A


@wp.func
def spin_coupling(Ia: Any, Ib: Any, sa: float, sb: float, bb: int, ra: Any, rb: Any, dp: Any):
    """The change of w_b - w_a that a world impulse change dp at the contact causes:
    sa I_a^-1 (r_a x dp) + sb I_b^-1 (r_b x dp) (a wall, bb < 0: only side a)."""
    dw = sa * (Ia * moment(ra, dp))
    if bb >= 0:
        dw = dw + sb * (Ib * moment(rb, dp))
    return dw


@wp.func
def relative_spin(ba: int, bb: int, body_w: wp.array(dtype=Any)):
    """w_b - w_a (a wall does not turn)."""
    w = -body_w[ba]
    if bb >= 0:
        w = w + body_w[bb]
    return w


@wp.func
def plane_block(A: wp.mat33, t: wp.vec3, s: wp.vec3):
    """(a_tt, a_ts, a_ss): A in the tangent basis (t, s)."""
    return wp.vec3(wp.dot(t, A * t), wp.dot(t, A * s), wp.dot(s, A * s))


@wp.func
def rolling_solve(A: wp.mat33, n: wp.vec3, t: wp.vec3, w0: wp.vec3, g: float):
    """The exact rolling impulse (world, in the tangent plane) for omega_r = P_T (w0 + A M),
    |M| <= g (module docstring)."""
    zero = wp.vec3(0.0, 0.0, 0.0)
    if not (g > 0.0):
        return zero
    s = wp.cross(n, t)
    a = plane_block(A, t, s)
    b0 = wp.dot(t, w0)
    b1 = wp.dot(s, w0)
    det = a[0] * a[2] - a[1] * a[1]
    if not (det > 0.0):
        return zero
    m0 = -(a[2] * b0 - a[1] * b1) / det
    m1 = -(a[0] * b1 - a[1] * b0) / det
    nm = wp.sqrt(m0 * m0 + m1 * m1)
    if nm <= g:
        return m0 * t + m1 * s
    lam = float(0.0)
    for _ in range(NEWTON_ITERATIONS):
        d0 = a[0] + lam
        d2 = a[2] + lam
        det = d0 * d2 - a[1] * a[1]
        m0 = -(d2 * b0 - a[1] * b1) / det
        m1 = -(d0 * b1 - a[1] * b0) / det
        nm = wp.sqrt(m0 * m0 + m1 * m1)
        psi = 1.0 / nm - 1.0 / g
        if wp.abs(psi) * g <= 1.0e-7:
            break
        y0 = (d2 * m0 - a[1] * m1) / det  # (A + lam I)^-1 M
        y1 = (d0 * m1 - a[1] * m0) / det
        lam = lam - psi * nm * nm * nm / (m0 * y0 + m1 * y1)
    k = g / nm  # onto the circle exactly
    return (k * m0) * t + (k * m1) * s


@wp.func
def rolling_solve(A: float, n: wp.vec2, t: wp.vec2, w0: float, g: float):  # noqa: F811
    """2D: M = clamp(-w0 / A, -g, g)."""
    if not (g > 0.0 and A > 0.0):
        return float(0.0)
    return wp.clamp(-w0 / A, -g, g)


@wp.func
def rolling_residual(A: wp.mat33, n: wp.vec3, t: wp.vec3, w: wp.vec3, M: wp.vec3, g: float, R: float):
    """The rolling law's natural-map residual in velocity units, R a |M - proj(M - w_r / a)|
    with a = the mean of A's tangent-plane diagonal and proj onto the disk |M| <= g: zero
    iff (M, w_r) satisfy the law for this P_n (g = mu_r R P_n)."""
    s = wp.cross(n, t)
    ab = plane_block(A, t, s)
    a = 0.5 * (ab[0] + ab[2])
    if not (a > 0.0):
        return float(0.0)
    wr = tangential(w, n)
    z = M - wr / a
    nz = wp.length(z)
    gp = wp.max(g, 0.0)
    if nz > gp:
        z = z * (gp / nz)
    return R * a * wp.length(M - z)


@wp.func
def rolling_residual(A: float, n: wp.vec2, t: wp.vec2, w: float, M: float, g: float, R: float):  # noqa: F811
    if not (A > 0.0):
        return float(0.0)
    gp = wp.max(g, 0.0)
    z = wp.clamp(M - w / A, -gp, gp)
    return R * A * wp.abs(M - z)
