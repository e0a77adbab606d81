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

from .dim import instantiate, moment, tangent, zero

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
def inverse_inertias(ba: int, bb: int, inv_I_world: wp.array(dtype=Any)):
    """The world inverse inertias of a contact's two bodies (a wall, bb < 0: I_a^-1 twice,
    the second unused)."""
    Ia = inv_I_world[ba]
    Ib = Ia
    if bb >= 0:
        Ib = inv_I_world[bb]
    return Ia, Ib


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
def hypot(x: float, y: float):
    """sqrt(x^2 + y^2) without the squares' underflow (or overflow): a moment of 1e-23 has
    a square below float32's smallest number, and its unit direction would be 0 / 0."""
    q = x * x + y * y
    if q > 1.0e-30 and q < 1.0e30:  # the squares are exact enough: the plain formula (its bits)
        return wp.sqrt(q)
    m = wp.max(wp.abs(x), wp.abs(y))
    if m == 0.0:
        return float(0.0)
    u = x / m
    v = y / m
    return m * wp.sqrt(u * u + v * v)


@wp.func
def rolling_solve(A: wp.mat33, n: wp.vec3, t: wp.vec3, w0: wp.vec3, g: float):
    """The exact rolling impulse (world, in the tangent plane) for omega_r = P_T (w0 + A M),
    |M| <= g (module docstring). Computed on the tangent block normalised by its mean
    diagonal (so that no product over- or underflows float32 for tiny or huge grains)."""
    zero = wp.vec3(0.0, 0.0, 0.0)
    if not (g > 0.0):
        return zero
    s = wp.cross(n, t)
    a = plane_block(A, t, s)
    abar = 0.5 * (a[0] + a[2])
    if not (abar > 0.0):
        return zero
    p0 = a[0] / abar  # the normalised block: trace 2, eigenvalues in (0, 2)
    p1 = a[1] / abar
    p2 = a[2] / abar
    b0 = wp.dot(t, w0) / abar  # (impulse units)
    b1 = wp.dot(s, w0) / abar
    det = p0 * p2 - p1 * p1
    if not (det > 0.0):
        return zero
    m0 = -(p2 * b0 - p1 * b1) / det  # stick
    m1 = -(p0 * b1 - p1 * b0) / det
    nm = hypot(m0, m1)
    if nm <= g:
        return m0 * t + m1 * s
    nb = hypot(b0, b1)
    if nb > 1.0e6 * g:  # the bound is tiny against the stick moment: M = -g b / |b| to 1e-6
        return (-g / nb) * (b0 * t + b1 * s)
    # slide: M(lam) = -(P + lam I)^-1 b with |M| = g; the root lies in
    # [|b|/g - p_max, |b|/g - p_min]: Newton from the lower end rises to it monotonically
    p_max = 1.0 + wp.sqrt(0.25 * (p0 - p2) * (p0 - p2) + p1 * p1)
    lam = wp.max(0.0, nb / g - p_max)
    for _ in range(NEWTON_ITERATIONS):
        # (P + lam I)^-1 = c E^-1 with c = 1 / (1 + lam) and E = I + c (P - I), bounded
        c = 1.0 / (1.0 + lam)
        e00 = 1.0 + c * (p0 - 1.0)
        e01 = c * p1
        e11 = 1.0 + c * (p2 - 1.0)
        de = e00 * e11 - e01 * e01
        m0 = -c * (e11 * b0 - e01 * b1) / de
        m1 = -c * (e00 * b1 - e01 * b0) / de
        nm = hypot(m0, m1)
        if wp.abs(nm - g) <= 1.0e-7 * g:
            break
        # Newton on 1/|M| - 1/g, scale-free: step = (1 - |M| / g) / (u^T (P + lam I)^-1 u), u = M / |M|
        u0 = m0 / nm
        u1 = m1 / nm
        curv = c * (u0 * (e11 * u0 - e01 * u1) + u1 * (e00 * u1 - e01 * u0)) / de
        lam = lam - (1.0 - nm / g) / curv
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


@wp.kernel
def solve_batch(
    roll_A: wp.array(dtype=Any),
    roll_n: wp.array(dtype=Any),
    roll_w0: wp.array(dtype=Any),
    g: wp.array(dtype=float),
    # Out:
    roll_M: wp.array(dtype=Any),
):
    """`rolling_solve` on a batch of independent problems (`grainwarp.local.solve_rolling`)."""
    i = wp.tid()
    n = roll_n[i]
    roll_M[i] = rolling_solve(roll_A[i], n, tangent(n), roll_w0[i], g[i])


instantiate(solve_batch)
