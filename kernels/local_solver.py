"""Exact local solvers of one frictional contact, 3D and 2D (docs/method.md).

Problem, in the contact frame (n, t, s), everything else frozen:

    u = W P + q,          W: 3x3 Delassus block, q: free local velocity (+ gap term)
    u_n >= 0, P_n >= 0, u_n P_n = 0                              (Signorini)
    |P_T| <= mu P_n,  u_T != 0  =>  P_T = -mu P_n u_T / |u_T|    (Coulomb)

Order of the tests:
1. separation: q_n >= 0, then P = 0;
2. stick: P = -W^-1 q, accepted when P_n > 0 and |P_T| <= mu P_n;
3. slide (every path solves q / qs, qs the power of two nearest max |q_i|, and scales
   the impulse back: the problem is homogeneous in q, and no square leaves float32's
   range whatever the units): a grazing slide, where friction changes the slip velocity by less than GRAZING of itself, in
   closed form (P_T = -mu P_n along the frictionless slip); otherwise u_n = 0 eliminates
   P_n = -(q_n + W_nT . x) / W_nn, leaving x = P_T on the
   intersection of the cone-boundary conic |x|^2 = mu^2 P_n(x)^2 (an ellipse iff
   mu |W_nT| < W_nn) and the colinearity hyperbola u_t x_s - u_s x_t = 0, solved by a
   2x2 Newton-Raphson from the frictionless-slip guess. The root is validated
   (P_n > 0, u_T opposite to P_T, residuals small);
4. fallback: a bracketed search over the slip direction phi on the cone boundary,
   P = P_n (1, mu cos phi, mu sin phi), with g(phi) = u_T(phi) x d(phi) sampled on
   FALLBACK_SAMPLES points then bisected, keeping roots with u_T . d <= 0;
5. unresolved: nothing valid found (seen in ill-posed contacts). Rule: return, of the
   frictionless impulse (P_n = -q_n / W_nn, P_T = 0), the stick solution projected on the
   cone and Newton's last iterate projected on the cone, the one with the smallest
   natural-map residual, and report the path so it is counted, never hidden.

A stick solution outside the cone by less than STICK_TOL (relative) is float32 round-off
of a contact on the stick-slip boundary: it is projected radially onto the cone and
counted as stick.

Ill-posed (Painleve-like) contacts, mu |W_nT| >= W_nn, get the ILL_POSED bit in the
returned code whatever path solved them.

The returned code packs  path | Code.ILL_POSED | newton_iterations << Code.ITER_SHIFT
(kernels/enums.py).
"""

from typing import Any

import warp as wp

from .dim import instantiate
from .enums import Code, LocalPath

NEWTON_MAX_ITER = wp.constant(30)
NEWTON_TOL = wp.constant(5.0e-7)  # relative residual of both conics (float32: eps 6e-8)
FALLBACK_SAMPLES = wp.constant(48)
FALLBACK_BISECT = wp.constant(40)
# relative tolerances of the validation (float32 work)
ROOT_TOL = wp.constant(2.0e-5)
CONE_TOL = wp.constant(1.0e-5)
# a stick solution this far outside the cone (relative) is float32 round-off: stick
STICK_TOL = wp.constant(2.0e-6)
SCALE_LO = wp.constant(1.0e-6)  # velocities outside [SCALE_LO, SCALE_HI] are scaled by a power of two
SCALE_HI = wp.constant(1.0e6)
GRAZING = wp.constant(1.0e-8)  # a slide whose friction moves the slip by less than this is solved in closed form


@wp.func
def project_cone(z: wp.vec3, mu: float):
    """Euclidean projection of z = (z_n, z_t, z_s) onto the cone |P_T| <= mu P_n."""
    zt = wp.sqrt(z[1] * z[1] + z[2] * z[2])
    if zt <= mu * z[0]:
        return z
    if mu * zt <= -z[0]:
        return wp.vec3(0.0, 0.0, 0.0)
    a = (z[0] + mu * zt) / (1.0 + mu * mu)
    f = mu * a / zt
    return wp.vec3(a, f * z[1], f * z[2])


@wp.func
def natural_map_residual(W: wp.mat33, q: wp.vec3, mu: float, P: wp.vec3):
    """|P - proj_K(P - u_hat)| with u = W P + q and u_hat = u + mu |u_T| e_n: zero iff P
    solves the contact problem (De Saxce's bipotential form)."""
    u = W * P + q
    uh = wp.vec3(u[0] + mu * wp.sqrt(u[1] * u[1] + u[2] * u[2]), u[1], u[2])
    return wp.length(P - project_cone(P - uh, mu))


@wp.func
def _tangent_velocity(W: wp.mat33, q: wp.vec3, pn: float, x: wp.vec2):
    """u_T = q_T + W_Tn P_n + W_TT x."""
    ut = q[1] + W[1, 0] * pn + W[1, 1] * x[0] + W[1, 2] * x[1]
    us = q[2] + W[2, 0] * pn + W[2, 1] * x[0] + W[2, 2] * x[1]
    return wp.vec2(ut, us)


@wp.func
def _normal_impulse(W: wp.mat33, q: wp.vec3, x: wp.vec2):
    """P_n from u_n = 0: P_n = -(q_n + W_nt x_t + W_ns x_s) / W_nn."""
    return -(q[0] + W[0, 1] * x[0] + W[0, 2] * x[1]) / W[0, 0]


@wp.func
def _velocity_scale(W: wp.mat33, q: wp.vec3, P: wp.vec3):
    """|q| + |W|_F |P|: the size of the terms whose sum is u."""
    wf = wp.sqrt(wp.ddot(W, W))
    return wp.length(q) + wf * wp.length(P)


@wp.func
def _slide_valid(W: wp.mat33, q: wp.vec3, mu: float, x: wp.vec2):
    """A slide root is valid if P_n > 0, |x| = mu P_n and u_T = -lambda x, lambda >= 0."""
    pn = _normal_impulse(W, q, x)
    if not (pn > 0.0):
        return False
    ut = _tangent_velocity(W, q, pn, x)
    xn = wp.length(x)
    cone_err = wp.abs(xn - mu * pn)
    if cone_err > CONE_TOL * mu * pn + 1.0e-30:
        return False
    # velocity scale of the problem: float32 cancellation in u_T is relative to it
    vs = _velocity_scale(W, q, wp.vec3(pn, x[0], x[1]))
    # colinear and opposite, both to float32 accuracy of u_T
    cr = ut[0] * x[1] - ut[1] * x[0]
    if wp.abs(cr) > ROOT_TOL * vs * xn:
        return False
    return wp.dot(ut, x) <= ROOT_TOL * vs * xn


@wp.func
def _newton_slide(W: wp.mat33, q: wp.vec3, mu: float, x0: wp.vec2):
    """2x2 Newton-Raphson on (ellipse, hyperbola) in x = P_T. Returns (x, iterations, ok)."""
    a = W[0, 0]
    b = wp.vec2(W[0, 1], W[0, 2])
    # du_T/dx = W_TT - W_Tn b^T / a
    A = wp.mat22(
        W[1, 1] - W[1, 0] * b[0] / a,
        W[1, 2] - W[1, 0] * b[1] / a,
        W[2, 1] - W[2, 0] * b[0] / a,
        W[2, 2] - W[2, 0] * b[1] / a,
    )
    x = x0
    mu2 = mu * mu
    it = int(0)
    polish = bool(False)
    while it < NEWTON_MAX_ITER:
        pn = _normal_impulse(W, q, x)
        ut = _tangent_velocity(W, q, pn, x)
        f1 = wp.dot(x, x) - mu2 * pn * pn
        f2 = ut[0] * x[1] - ut[1] * x[0]
        # scales for a relative stopping test
        s1 = mu2 * pn * pn + wp.dot(x, x)
        s2 = _velocity_scale(W, q, wp.vec3(pn, x[0], x[1])) * wp.length(x)
        if polish:
            break
        if wp.abs(f1) <= NEWTON_TOL * s1 and wp.abs(f2) <= NEWTON_TOL * s2 + 1.0e-30:
            # the scaled residual can pass while the impulse is still ~1e-5 off where
            # |u_T| is small against |q|: one more (quadratically convergent) step
            # brings it to float32 accuracy; not counted as an iteration
            polish = True
        j11 = 2.0 * x[0] + 2.0 * mu2 * pn * b[0] / a
        j12 = 2.0 * x[1] + 2.0 * mu2 * pn * b[1] / a
        j21 = x[1] * A[0, 0] - x[0] * A[1, 0] - ut[1]
        j22 = x[1] * A[0, 1] + ut[0] - x[0] * A[1, 1]
        det = j11 * j22 - j12 * j21
        if wp.abs(det) < 1.0e-30:
            break
        dx0 = (j22 * f1 - j12 * f2) / det
        dx1 = (-j21 * f1 + j11 * f2) / det
        x = wp.vec2(x[0] - dx0, x[1] - dx1)
        if not polish:
            it += 1
    # converged or not, only a validated root is accepted
    ok = _slide_valid(W, q, mu, x)
    return x, it, ok


@wp.func
def _phi_eval(W: wp.mat33, q: wp.vec3, mu: float, phi: float):
    """On the cone boundary at slip direction phi: returns (g, u_T . d, P_n, denom)."""
    d = wp.vec2(wp.cos(phi), wp.sin(phi))
    denom = W[0, 0] + mu * (W[0, 1] * d[0] + W[0, 2] * d[1])
    pn = -q[0] / denom
    x = mu * pn * d
    ut = _tangent_velocity(W, q, pn, x)
    g = ut[0] * d[1] - ut[1] * d[0]
    return g, wp.dot(ut, d), pn, denom


@wp.func
def _fallback_slide(W: wp.mat33, q: wp.vec3, mu: float, phi0: float):
    """Bracketed search over the slip direction; returns (x, ok). Picks the valid root
    closest in angle to phi0 (the frictionless-slip direction)."""
    two_pi = 6.283185307179586
    best = wp.vec2(0.0, 0.0)
    best_dist = float(1.0e30)
    found = bool(False)
    dphi = two_pi / float(FALLBACK_SAMPLES)
    ga, ca, pa, da = _phi_eval(W, q, mu, phi0)
    for k in range(FALLBACK_SAMPLES):
        lo = phi0 + float(k) * dphi
        hi = lo + dphi
        gb, cb, pb, db = _phi_eval(W, q, mu, hi)
        if da > 0.0 and db > 0.0 and ((ga <= 0.0 and gb >= 0.0) or (ga >= 0.0 and gb <= 0.0)):
            a0 = lo
            a1 = hi
            # the side of the root the left end is on (ga == 0: the root is lo itself)
            s0 = float(1.0)
            if ga < 0.0:
                s0 = -1.0
            if ga == 0.0:
                a1 = lo
            for _i in range(FALLBACK_BISECT):
                m = 0.5 * (a0 + a1)
                gm, cm, pm, dm = _phi_eval(W, q, mu, m)
                if gm == 0.0:
                    a0 = m
                    a1 = m
                elif gm * s0 > 0.0:
                    a0 = m
                else:
                    a1 = m
            phi = 0.5 * (a0 + a1)
            gr, cr, pr, dr = _phi_eval(W, q, mu, phi)
            if pr > 0.0 and cr <= 0.0:
                d = wp.vec2(wp.cos(phi), wp.sin(phi))
                x = mu * pr * d
                if _slide_valid(W, q, mu, x):
                    dist = wp.min(phi - phi0, two_pi - (phi - phi0))
                    if dist < best_dist:
                        best_dist = dist
                        best = x
                        found = True
        ga = gb
        ca = cb
        pa = pb
        da = db
    return best, found


@wp.func
def solve_local_3d(W: wp.mat33, q: wp.vec3, mu: float):
    """Solve one 3D Signorini-Coulomb contact. Returns (P, code)."""
    code = int(0)
    wnT = wp.sqrt(W[0, 1] * W[0, 1] + W[0, 2] * W[0, 2])
    if mu * wnT >= W[0, 0]:
        code = Code.ILL_POSED
    if q[0] >= 0.0:
        return wp.vec3(0.0, 0.0, 0.0), code | LocalPath.SEPARATE
    # The problem is homogeneous of degree one in q: when max |q_i| lies outside [1e-6, 1e6]
    # it is solved for q / qs, qs the power of two nearest max |q_i| (an exact scaling),
    # and the impulse scaled back, so that no square of a velocity or impulse leaves
    # float32's range, whatever the units.
    qs = float(1.0)
    qm = wp.max(wp.abs(q[0]), wp.max(wp.abs(q[1]), wp.abs(q[2])))
    if qm < SCALE_LO or qm > SCALE_HI:  # rare: the transcendental functions only then
        qs = wp.pow(2.0, wp.round(wp.log2(qm)))
        q = q / qs
    # stick; a stick solution outside the cone by float32 round-off only is put back on it
    P = -(wp.inverse(W) * q)
    ptn = wp.sqrt(P[1] * P[1] + P[2] * P[2])
    if P[0] > 0.0 and ptn <= mu * P[0] * (1.0 + STICK_TOL):
        if ptn > mu * P[0]:
            f = mu * P[0] / ptn
            P = wp.vec3(P[0], f * P[1], f * P[2])
        return qs * P, code | LocalPath.STICK
    if mu == 0.0:
        return qs * wp.vec3(-q[0] / W[0, 0], 0.0, 0.0), code | LocalPath.STICK
    # initial guess: friction opposite to the frictionless slip velocity
    pn0 = -q[0] / W[0, 0]
    ut0 = wp.vec2(q[1] + W[1, 0] * pn0, q[2] + W[2, 0] * pn0)
    # A grazing slide: the most friction can do, mu P_n through the tangential block, moves
    # the slip velocity by less than GRAZING of itself, so the slip keeps the frictionless
    # direction to float32 precision and P_T = -mu P_n u_T0 / |u_T0| is the solution (its
    # conics, |P_T|^2 ~ (1e-15 P)^2, would underflow float32: sphere columns' floor contacts).
    wtt = wp.abs(W[1, 1]) + wp.abs(W[2, 2]) + 2.0 * wp.abs(W[1, 2]) + wp.abs(W[1, 0]) + wp.abs(W[2, 0])
    ut0n = wp.length(ut0)
    if pn0 > 0.0 and mu * pn0 * wtt <= GRAZING * ut0n:
        d = -ut0 / ut0n
        den = W[0, 0] + mu * (W[0, 1] * d[0] + W[0, 2] * d[1])  # u_n = 0 with P_T = mu P_n d
        if den > 0.0:
            pn = -q[0] / den
            return qs * wp.vec3(pn, mu * pn * d[0], mu * pn * d[1]), code | LocalPath.NEWTON
    phi0 = float(0.0)
    if wp.length(ut0) > 0.0:
        phi0 = wp.atan2(-ut0[1], -ut0[0])
    else:
        phi0 = wp.atan2(P[2], P[1])
    g0, c0, pg, dg = _phi_eval(W, q, mu, phi0)
    if dg <= 0.0:
        pg = pn0
    x0 = mu * pg * wp.vec2(wp.cos(phi0), wp.sin(phi0))
    x, iters, ok = _newton_slide(W, q, mu, x0)
    code = code | (iters << Code.ITER_SHIFT)
    if ok:
        return qs * wp.vec3(_normal_impulse(W, q, x), x[0], x[1]), code | LocalPath.NEWTON
    xf, okf = _fallback_slide(W, q, mu, phi0)
    if okf:
        return qs * wp.vec3(_normal_impulse(W, q, xf), xf[0], xf[1]), code | LocalPath.FALLBACK
    # unresolved: the admissible candidate of smallest natural-map residual among the
    # frictionless impulse, the stick solution projected on the cone and Newton's last iterate
    best = wp.vec3(pn0, 0.0, 0.0)
    best_r = natural_map_residual(W, q, mu, best)
    cand = project_cone(P, mu)
    r = natural_map_residual(W, q, mu, cand)
    if r < best_r:
        best = cand
        best_r = r
    cand = project_cone(wp.vec3(_normal_impulse(W, q, x), x[0], x[1]), mu)
    r = natural_map_residual(W, q, mu, cand)
    if r < best_r:
        best = cand
    return qs * best, code | LocalPath.UNRESOLVED


@wp.func
def natural_map_residual_2d(W: wp.mat22, q: wp.vec2, mu: float, P: wp.vec2):
    """2D natural-map residual |P - proj_K(P - u_hat)|, u_hat = u + mu |u_t| e_n."""
    u = W * P + q
    z = P - wp.vec2(u[0] + mu * wp.abs(u[1]), u[1])
    pr = project_cone(wp.vec3(z[0], z[1], 0.0), mu)
    return wp.length(P - wp.vec2(pr[0], pr[1]))


@wp.func
def solve_local_2d(W: wp.mat22, q: wp.vec2, mu: float):
    """Closed-form 2D Signorini-Coulomb contact (lecture seed; docs/method.md).

    u = W P + q in (n, t). Separation if q_n >= 0; else the stick solution
    P = -W^-1 q if it lies in the cone; else sliding on the violated side:
    P_t = -mu P_n, P_n = -q_n / (W_nn - mu W_nt)   (slip u_t > 0), or
    P_t = +mu P_n, P_n = -q_n / (W_nn + mu W_nt)   (slip u_t < 0).
    Well posed iff mu |W_nt| < W_nn (Painleve: -1 < -mu W_nt / W_nn < 1); otherwise the
    Code.ILL_POSED bit is set and, if neither side gives a valid slide, the admissible
    candidate of smallest natural-map residual is returned as UNRESOLVED.
    Returns (P, code) with the same codes as the 3D solver (Newton iterations 0)."""
    code = int(0)
    if mu * wp.abs(W[0, 1]) >= W[0, 0]:
        code = Code.ILL_POSED
    if q[0] >= 0.0:
        return wp.vec2(0.0, 0.0), code | LocalPath.SEPARATE
    P = -(wp.inverse(W) * q)
    if P[0] > 0.0 and wp.abs(P[1]) <= mu * P[0] * (1.0 + STICK_TOL):
        return wp.vec2(P[0], wp.clamp(P[1], -mu * P[0], mu * P[0])), code | LocalPath.STICK
    # the side the stick solution violates first, then the other one
    s = float(-1.0)
    if P[1] > 0.0:
        s = 1.0
    for _k in range(2):
        den = W[0, 0] + s * mu * W[0, 1]
        if den > 0.0:
            pn = -q[0] / den
            ut = W[1, 0] * pn + W[1, 1] * s * mu * pn + q[1]
            # friction s mu P_n must oppose the slip: s ut <= 0 (to round-off)
            vs = wp.length(q) + (wp.abs(W[1, 0]) + wp.abs(W[1, 1])) * pn * (1.0 + mu)
            if pn > 0.0 and s * ut <= ROOT_TOL * vs:
                return wp.vec2(pn, s * mu * pn), code | LocalPath.NEWTON
        s = -s
    # unresolved (ill-posed only): smallest residual of frictionless / clamped stick
    best = wp.vec2(-q[0] / W[0, 0], 0.0)
    best_r = natural_map_residual_2d(W, q, mu, best)
    pc = wp.max(P[0], 0.0)
    cand = wp.vec2(pc, wp.clamp(P[1], -mu * pc, mu * pc))
    if natural_map_residual_2d(W, q, mu, cand) < best_r:
        best = cand
    return best, code | LocalPath.UNRESOLVED


# the dispatchers and the contact update are inlined: the sweeps reach the dimension's
# solver through no extra call level
@wp.func
def law_residual(W: wp.mat33, u: wp.vec3, P: wp.vec3, mu: float):
    """The contact law's residual in velocity units: the natural map with step 1/W_nn,
    W_nn |P - proj_K(P - u_hat / W_nn)|, u_hat = u + mu |u_T| e_n, u the contact's local
    velocity (bias included). Zero iff (P, u) satisfies Signorini-Coulomb; an open contact
    (P = 0, u_n > 0) contributes nothing, whatever its speed."""
    s = W[0, 0]
    uh = wp.vec3(u[0] + mu * wp.sqrt(u[1] * u[1] + u[2] * u[2]), u[1], u[2])
    return s * wp.length(P - project_cone(P - uh / s, mu))


@wp.func
def law_residual(W: wp.mat22, u: wp.vec2, P: wp.vec2, mu: float):  # noqa: F811
    s = W[0, 0]
    uh = wp.vec2(u[0] + mu * wp.abs(u[1]), u[1])
    z = P - uh / s
    pr = project_cone(wp.vec3(z[0], z[1], 0.0), mu)
    return s * wp.length(P - wp.vec2(pr[0], pr[1]))


@wp.func(inline=True)
def solve_local(W: wp.mat33, q: wp.vec3, mu: float):
    """The local solver of the problem's dimension (Warp overload by argument types)."""
    return solve_local_3d(W, q, mu)


@wp.func(inline=True)
def solve_local(W: wp.mat22, q: wp.vec2, mu: float):  # noqa: F811
    return solve_local_2d(W, q, mu)


@wp.func(inline=True)
def contact_update(W: Any, q: Any, P: Any, mu: float, relaxation: float):
    """The contact update every sweep makes (engine Jacobi, atomic scatter, the
    assembled-problem Jacobi and Gauss-Seidel sweeps): the local problem u = W P' + q of one
    contact, with q its local velocity less its own contribution W P, solved exactly, and
    the answer relaxed, P + omega (P_hat - P). Returns (new P, local-solver code)."""
    P_hat, code = solve_local(W, q, mu)
    return P + relaxation * (P_hat - P), code


@wp.kernel
def solve_local_batch(
    # In:
    W: wp.array(dtype=Any),
    q: wp.array(dtype=Any),
    mu: wp.array(dtype=float),
    # Out:
    P: wp.array(dtype=Any),
    code: wp.array(dtype=int),
):
    i = wp.tid()
    p, c = solve_local(W[i], q[i], mu[i])
    P[i] = p
    code[i] = c


instantiate(solve_local_batch)
