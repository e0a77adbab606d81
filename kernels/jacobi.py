"""Jacobi nonsmooth contact solver of the engine (2D and 3D; docs/method.md).

One iteration k -> k+1:
1. sweep: every contact a, in parallel, takes the body velocities of iterate k, removes
   its own contribution (U_free = H_a u^k - W_a P_a^k), solves its local problem exactly
   for P_hat, and relaxes: P_a^{k+1} = P_a^k + omega (P_hat - P_a^k)
   (`local_solver.contact_update`);
2. gather: every body rebuilds u^{k+1} = u_free + M^-1 sum_a H_a^T P_a^{k+1} over its
   sorted contact list (fixed summation order: deterministic);
3. check: converged when max_a |P_a^{k+1} - P_a^k| <= tol * max_a |P_a^{k+1}| (the maxima
   are float atomic_max, which is order-free and so deterministic), or at max_iter.

The law enters as the normal bias of each contact, fixed for the step by
`contact_frame.prepare_contacts` (q_n = U_free,n + bias; see contact_frame.normal_bias).
The atomic-scatter alternative to steps 1-2 is in `scatter.py`; the per-step statistics
layout is `enums.Stat` / `enums.FStat`.
"""

from typing import Any

import warp as wp

from .contact_frame import relative_velocity
from .dim import along_normal, finite, frame, ill_posed, instantiate, magnitude, moment, sym_unpack, zero
from .enums import Code, EngineMethod, FStat, Stat, Stop
from .local_solver import contact_update, law_residual
from .rolling import (inverse_inertias, relative_spin, rolling_block, rolling_moment, rolling_on, rolling_residual,
                      rolling_solve, spin_coupling)
from .scenes import ITER, scene_base, scene_of, scene_range

REGATHER = 10  # gauss_seidel: sweeps between rebuilds of the velocities from the impulses
PATIENCE = wp.constant(10)  # sweeps without a new best measure before a restart (nesterov) or a back-off (gauss_seidel)
BACKOFF = wp.constant(0.7)  # gauss_seidel: relaxation factor of each back-off
MIN_RELAXATION = wp.constant(0.2)


@wp.kernel
def begin_iterations(
    method: int,
    relaxation: float,
    iter_state: wp.array(dtype=int),
    iter_max: wp.array(dtype=float),
    cond: wp.array(dtype=int),
    accel: wp.array(dtype=float),
):
    """One thread per scene: its sweep count, flags and maxima from 4 s (`scenes.ITER`);
    cond = the number of scenes still iterating (the device loop runs while it is > 0)."""
    o = ITER * wp.tid()
    iter_state[o + 0] = 0  # iterations done
    iter_state[o + 1] = 0  # done flag
    iter_state[o + 2] = 1  # armed: the exact law residual is taken after this iteration (stop="law")
    iter_state[o + 3] = 1  # a whole sweep ends with this iteration (0: colours of it remain, method="gauss_seidel")
    iter_max[o + 0] = 0.0
    iter_max[o + 1] = 0.0
    iter_max[o + 2] = 0.0
    iter_max[o + 3] = 0.0
    if o == 0:
        cond[0] = iter_state.shape[0] // ITER
    # accel: nesterov [theta = 1, beta = 0, best, since]; gauss_seidel [relaxation, -, best, since]
    accel[o + 0] = 1.0
    if method == EngineMethod.GAUSS_SEIDEL:
        accel[o + 0] = relaxation
    accel[o + 1] = 0.0
    accel[o + 2] = 1.0e30
    accel[o + 3] = 0.0


@wp.func
def record_max(iter_max: wp.array(dtype=float), o: int, dp: float, p: float):
    """Running maxima of |P^{k+1} - P^k| and |P^{k+1}| over the sweep. A plain read first:
    the atomic is issued only by the few threads that beat the current maximum, instead
    of by every contact on one address (which serialises a GPU sweep). The read may be
    stale, never too high, so the result is the same maximum. o: the scene's offset
    (`scenes.scene_base`)."""
    if dp > iter_max[o]:
        wp.atomic_max(iter_max, o, dp)
    if p > iter_max[o + 1]:
        wp.atomic_max(iter_max, o + 1, p)


@wp.func
def record_law(iter_max: wp.array(dtype=float), o: int, W: Any, u: Any, P: Any, mu: float):
    """Running maximum of the law residual (`local_solver.law_residual`) of the iterate a
    sweep starts from, into iter_max[2]: computed inside the sweep from what it has read
    anyway, with the sweep's own block for the scale (W_s when mass splitting, whose
    larger W_nn makes the measure, if anything, stricter)."""
    r = law_residual(W, u, P, mu)
    if r > iter_max[o + 2]:
        wp.atomic_max(iter_max, o + 2, r)


@wp.func
def local_step(
    c: int,
    relaxation: float,
    law: int,
    ba: int,
    bb: int,
    c_normal: wp.array(dtype=Any),
    c_tangent: wp.array(dtype=Any),
    c_ra: wp.array(dtype=Any),
    c_rb: wp.array(dtype=Any),
    c_W: wp.array(dtype=Any),
    c_mu: wp.array(dtype=float),
    c_bias: wp.array(dtype=float),
    body_v: wp.array(dtype=Any),
    body_w: wp.array(dtype=Any),
    P_start: Any,
    iter_max: wp.array(dtype=float),
    o: int,
):
    """Contact c's Jacobi step from the impulse P_start whose velocities the bodies hold:
    local velocity, the contact update (law != 0: also the law residual of P_start,
    `record_law`). Returns the frame, the new impulse and its code."""
    F = frame(c_normal[c], c_tangent[c])
    U = wp.transpose(F) * relative_velocity(ba, bb, c_ra[c], c_rb[c], body_v, body_w)
    W = sym_unpack(c_W[c])
    q = U - W * P_start + along_normal(c_bias[c], P_start)
    if law != 0:
        record_law(iter_max, o, W, U + along_normal(c_bias[c], P_start), P_start, c_mu[c])
    P_new, code = contact_update(W, q, P_start, c_mu[c], relaxation)
    return F, P_new, code


@wp.func
def solve_contact(
    c: int,
    relaxation: float,
    law: int,
    ba: int,
    bb: int,
    c_normal: wp.array(dtype=Any),
    c_tangent: wp.array(dtype=Any),
    c_ra: wp.array(dtype=Any),
    c_rb: wp.array(dtype=Any),
    c_W: wp.array(dtype=Any),
    c_mu: wp.array(dtype=float),
    c_bias: wp.array(dtype=float),
    body_v: wp.array(dtype=Any),
    body_w: wp.array(dtype=Any),
    c_P: wp.array(dtype=Any),
    c_code: wp.array(dtype=int),
    iter_max: wp.array(dtype=float),
    o: int,
):
    """One contact of an engine sweep: the Jacobi step from P (`local_step`), P stored with
    its code and the residual maxima. Returns the frame and the old and new impulses for
    the accumulation that follows (gather entries or atomic scatter)."""
    P_old = c_P[c]
    F, P_new, code = local_step(c, relaxation, law, ba, bb, c_normal, c_tangent, c_ra, c_rb, c_W, c_mu, c_bias,
                                body_v, body_w, P_old, iter_max, o)
    c_P[c] = P_new
    c_code[c] = code
    record_max(iter_max, o, wp.length(P_new - P_old), wp.length(P_new))
    return F, P_old, P_new


@wp.func
def record_rolling_law(iter_max: wp.array(dtype=float), o: int, A: Any, n: Any, t: Any, w: Any, M: Any, g: float,
                       R: float):
    """`record_law` for the rolling block: its law residual (`rolling.rolling_residual`)
    into the running maximum iter_max[2]."""
    r = rolling_residual(A, n, t, w, M, g, R)
    if r > iter_max[o + 2]:
        wp.atomic_max(iter_max, o + 2, r)


@wp.func
def rolling_scale(
    ba: int,
    bb: int,
    mass_split: int,
    body_count: wp.array(dtype=int),
):
    """The mass-splitting factors (sa, sb) of the rolling block: the bodies' contact counts
    (as for W_s), or 1."""
    sa = float(1.0)
    sb = float(1.0)
    if mass_split != 0:
        sa = float(body_count[ba])
        if bb >= 0:
            sb = float(body_count[bb])
    return sa, sb


@wp.func
def rolling_step(
    c: int,
    relaxation: float,
    law: int,
    ba: int,
    bb: int,
    n: Any,
    t: Any,
    ra: Any,
    rb: Any,
    dpw: Any,
    pn_start: float,
    pn_new: float,
    mass_split: int,
    body_count: wp.array(dtype=int),
    inv_I_world: wp.array(dtype=Any),
    body_w: wp.array(dtype=Any),
    c_roll: wp.array(dtype=wp.vec2),
    c_M: wp.array(dtype=Any),
    M_prev: Any,
    iter_max: wp.array(dtype=float),
    o: int,
):
    """Contact c's rolling update in a Jacobi sweep, after its force update (the second
    block of a Gauss-Seidel pass inside the contact): the iterate's relative spin, less
    the contact's own rolling impulse, plus what the change dpw of its force impulse does
    to it, gives omega_0; the exact rolling solve at the new P_n (`rolling.rolling_solve`),
    relaxed. Also the law residual of the iterate (law != 0) and the change measure in
    force-impulse units (M / R) against M_prev (the last iterate: c_M[c], or for
    method="nesterov" the iterate X behind the extrapolated c_M). Returns the new moment
    impulse, stored in c_M."""
    roll = c_roll[c]
    Ia, Ib = inverse_inertias(ba, bb, inv_I_world)
    sa, sb = rolling_scale(ba, bb, mass_split, body_count)
    A = rolling_block(Ia, Ib, sa, sb, bb)
    w = relative_spin(ba, bb, body_w)
    M_old = c_M[c]
    if law != 0:
        record_rolling_law(iter_max, o, A, n, t, w, M_old, roll[0] * pn_start, roll[1])
    w0 = w - A * M_old + spin_coupling(Ia, Ib, sa, sb, bb, ra, rb, dpw)
    M_hat = rolling_solve(A, n, t, w0, roll[0] * pn_new)
    M_new = M_old + relaxation * (M_hat - M_old)
    c_M[c] = M_new
    record_max(iter_max, o, magnitude(M_new - M_prev) / roll[1], magnitude(M_new) / roll[1])
    return M_new


@wp.func
def rolling_residual_at(
    c: int,
    ba: int,
    bb: int,
    n: Any,
    t: Any,
    pn: float,
    inv_I_world: wp.array(dtype=Any),
    body_w: wp.array(dtype=Any),
    c_roll: wp.array(dtype=wp.vec2),
    c_M: wp.array(dtype=Any),
):
    """Contact c's rolling-law residual (velocity units) at the current iterate, with the
    true (unsplit) rolling block; 0 without rolling resistance."""
    r = float(0.0)
    if rolling_on(c_roll):
        roll = c_roll[c]
        Ia, Ib = inverse_inertias(ba, bb, inv_I_world)
        A = rolling_block(Ia, Ib, 1.0, 1.0, bb)
        r = rolling_residual(A, n, t, relative_spin(ba, bb, body_w), c_M[c], roll[0] * pn, roll[1])
    return r


@wp.func
def store_entries(
    c: int,
    bb: int,
    pw: Any,
    ra: Any,
    rb: Any,
    c_slot_a: wp.array(dtype=int),
    c_slot_b: wp.array(dtype=int),
    entry_f: wp.array(dtype=Any),
    entry_tau: wp.array(dtype=Any),
    m: Any,
):
    """Write contact c's world impulse pw, with its sign and lever arm, and its rolling
    moment impulse m into the body-list entries of its two sides: side a takes
    (-pw, -ra x pw - m), side b (pw, rb x pw + m)."""
    k = c_slot_a[c]
    entry_f[k] = -pw
    entry_tau[k] = -moment(ra, pw) - m
    if bb >= 0:
        k = c_slot_b[c]
        entry_f[k] = pw
        entry_tau[k] = moment(rb, pw) + m


def _contact_sweep(rolling: bool):
    """The Jacobi sweep kernel, built with (rolling=True) or without the rolling block
    (`wp.static`: a model without rolling resistance runs a sweep without its code)."""

    def contact_sweep(
        relaxation: float,
        law: int,
        iter_state: wp.array(dtype=int),
        count: wp.array(dtype=int),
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
        # Body-list entries out:
        c_slot_a: wp.array(dtype=int),
        c_slot_b: wp.array(dtype=int),
        entry_f: wp.array(dtype=Any),
        entry_tau: wp.array(dtype=Any),
        # Rolling resistance (c_roll, c_M without entries: none):
        mass_split: int,
        body_count: wp.array(dtype=int),
        inv_I_world: wp.array(dtype=Any),
        c_roll: wp.array(dtype=wp.vec2),
        c_M: wp.array(dtype=Any),
        c_scene: wp.array(dtype=int),  # no entries: one scene
    ):
        c = wp.tid()
        if c >= count[0]:
            return
        o = scene_base(c, c_scene)
        if iter_state[o + 1] != 0:  # this contact's scene has converged: it stops changing
            return
        ba = c_body_a[c]
        bb = c_body_b[c]
        F, P_old, P_new = solve_contact(c, relaxation, law, ba, bb, c_normal, c_tangent, c_ra, c_rb, c_W, c_mu, c_bias,
                                        body_v, body_w, c_P, c_code, iter_max, o)
        m = zero(entry_tau)
        if wp.static(rolling):
            m = rolling_step(c, relaxation, law, ba, bb, c_normal[c], c_tangent[c], c_ra[c], c_rb[c], F * (P_new - P_old),
                             P_old[0], P_new[0], mass_split, body_count, inv_I_world, body_w, c_roll, c_M, c_M[c],
                             iter_max, o)
        store_entries(c, bb, F * P_new, c_ra[c], c_rb[c], c_slot_a, c_slot_b, entry_f, entry_tau, m)

    contact_sweep.__qualname__ = "contact_sweep_rolling" if rolling else "contact_sweep"  # the kernel's key
    return wp.kernel(contact_sweep, module="unique")


contact_sweep = _contact_sweep(False)
contact_sweep_rolling = _contact_sweep(True)


def _contact_sweep_accelerated(rolling: bool):
    """The Nesterov-accelerated sweep kernel, with (rolling=True) or without the rolling
    block."""

    def contact_sweep_accelerated(
        relaxation: float,
        law: int,
        iter_state: wp.array(dtype=int),
        count: wp.array(dtype=int),
        accel: wp.array(dtype=float),  # [theta, beta, best measure, sweeps since] (`check_convergence`)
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
        # In/out: c_P the extrapolated point Y^k (the body velocities are Y's), c_X the iterate X^k
        c_P: wp.array(dtype=Any),
        c_X: wp.array(dtype=Any),
        c_code: wp.array(dtype=int),
        iter_max: wp.array(dtype=float),
        # Body-list entries out (of Y^{k+1}):
        c_slot_a: wp.array(dtype=int),
        c_slot_b: wp.array(dtype=int),
        entry_f: wp.array(dtype=Any),
        entry_tau: wp.array(dtype=Any),
        # Rolling resistance (c_roll, c_M, c_MX without entries: none): c_M the moments of
        # Y, c_MX those of X
        mass_split: int,
        body_count: wp.array(dtype=int),
        inv_I_world: wp.array(dtype=Any),
        c_roll: wp.array(dtype=wp.vec2),
        c_M: wp.array(dtype=Any),
        c_MX: wp.array(dtype=Any),
        c_scene: wp.array(dtype=int),  # no entries: one scene
    ):
        """Nesterov-accelerated Jacobi: X^{k+1} = the Jacobi step (exact local solves) from
        Y^k, then Y^{k+1} = X^{k+1} + beta (X^{k+1} - X^k), for the force impulses and (with
        rolling resistance) the moment impulses alike. The residual maxima are those of the
        iterates X (change X^{k+1} - X^k); the velocities follow Y."""
        c = wp.tid()
        if c >= count[0]:
            return
        o = scene_base(c, c_scene)
        if iter_state[o + 1] != 0:
            return
        ba = c_body_a[c]
        bb = c_body_b[c]
        Y = c_P[c]
        F, X_new, code = local_step(c, relaxation, law, ba, bb, c_normal, c_tangent, c_ra, c_rb, c_W, c_mu,
                                    c_bias, body_v, body_w, Y, iter_max, o)
        X_old = c_X[c]
        beta = accel[o + 1]
        Y_new = X_new + beta * (X_new - X_old)
        c_X[c] = X_new
        c_P[c] = Y_new
        c_code[c] = code
        record_max(iter_max, o, wp.length(X_new - X_old), wp.length(X_new))
        m = zero(entry_tau)
        if wp.static(rolling):
            MX_old = c_MX[c]
            MX_new = rolling_step(c, relaxation, law, ba, bb, c_normal[c], c_tangent[c], c_ra[c], c_rb[c],
                                  F * (X_new - Y), Y[0], X_new[0], mass_split, body_count, inv_I_world, body_w, c_roll,
                                  c_M, MX_old, iter_max, o)
            m = MX_new + beta * (MX_new - MX_old)
            c_MX[c] = MX_new
            c_M[c] = m
        store_entries(c, bb, F * Y_new, c_ra[c], c_rb[c], c_slot_a, c_slot_b, entry_f, entry_tau, m)

    contact_sweep_accelerated.__qualname__ = ("contact_sweep_accelerated_rolling" if rolling
                                              else "contact_sweep_accelerated")
    return wp.kernel(contact_sweep_accelerated, module="unique")


contact_sweep_accelerated = _contact_sweep_accelerated(False)
contact_sweep_accelerated_rolling = _contact_sweep_accelerated(True)


@wp.kernel
def begin_accelerated(
    count: wp.array(dtype=int),
    c_P: wp.array(dtype=Any),
    c_M: wp.array(dtype=Any),  # no entries: no rolling resistance
    # Out:
    c_X: wp.array(dtype=Any),
    c_MX: wp.array(dtype=Any),
    accel: wp.array(dtype=float),
):
    """X^0 = Y^0 = the warm-start impulses and moments (theta = 1, beta = 0:
    `begin_iterations`)."""
    c = wp.tid()
    if c < count[0]:
        c_X[c] = c_P[c]
        if c_M.shape[0] > 0:
            c_MX[c] = c_M[c]


@wp.kernel
def accept_accelerated(
    count: wp.array(dtype=int),
    c_body_b: wp.array(dtype=int),
    c_normal: wp.array(dtype=Any),
    c_tangent: wp.array(dtype=Any),
    c_ra: wp.array(dtype=Any),
    c_rb: wp.array(dtype=Any),
    c_X: wp.array(dtype=Any),
    c_MX: wp.array(dtype=Any),  # no entries: no rolling resistance
    c_slot_a: wp.array(dtype=int),
    c_slot_b: wp.array(dtype=int),
    # Out:
    c_P: wp.array(dtype=Any),
    c_M: wp.array(dtype=Any),
    entry_f: wp.array(dtype=Any),
    entry_tau: wp.array(dtype=Any),
):
    """After the last sweep: the step's impulses (and moments) are the iterate X (inside
    the cones), not the extrapolated Y; its entries, for the gather that follows."""
    c = wp.tid()
    if c >= count[0]:
        return
    X = c_X[c]
    c_P[c] = X
    m = zero(entry_tau)
    if c_MX.shape[0] > 0:
        m = c_MX[c]
        c_M[c] = m
    store_entries(c, c_body_b[c], frame(c_normal[c], c_tangent[c]) * X, c_ra[c], c_rb[c], c_slot_a, c_slot_b,
                  entry_f, entry_tau, m)


@wp.kernel
def contact_entries(
    count: wp.array(dtype=int),
    c_body_b: wp.array(dtype=int),
    c_normal: wp.array(dtype=Any),
    c_tangent: wp.array(dtype=Any),
    c_ra: wp.array(dtype=Any),
    c_rb: wp.array(dtype=Any),
    c_P: wp.array(dtype=Any),
    c_slot_a: wp.array(dtype=int),
    c_slot_b: wp.array(dtype=int),
    # Out:
    entry_f: wp.array(dtype=Any),
    entry_tau: wp.array(dtype=Any),
    c_M: wp.array(dtype=Any),
):
    """The entries of the warm-start impulses and rolling moments (before the first gather
    of a step)."""
    c = wp.tid()
    if c >= count[0]:
        return
    pw = frame(c_normal[c], c_tangent[c]) * c_P[c]
    store_entries(c, c_body_b[c], pw, c_ra[c], c_rb[c], c_slot_a, c_slot_b, entry_f, entry_tau,
                  rolling_moment(c, c_M, entry_tau))


@wp.kernel
def body_gather(
    every: int,
    iter_state: wp.array(dtype=int),
    # Model:
    solve_bodies: wp.array(dtype=int),  # the mobile bodies; no entries: every body (thread b)
    body_inv_mass: wp.array(dtype=float),
    inv_I_world: wp.array(dtype=Any),
    # Body-contact list:
    body_start: wp.array(dtype=int),
    body_count: wp.array(dtype=int),
    entry_f: wp.array(dtype=Any),
    entry_tau: wp.array(dtype=Any),
    # Free velocities in:
    v_free: wp.array(dtype=Any),
    w_free: wp.array(dtype=Any),
    # Iterate out:
    body_v: wp.array(dtype=Any),
    body_w: wp.array(dtype=Any),
    body_scene: wp.array(dtype=int),  # no entries: one scene
):
    """v = v_free + M^-1 H^T P, summed over the body's own contiguous entries in their
    fixed (sorted) order: deterministic, and each body reads one run of memory instead
    of gathering normal, tangent, lever arm and impulse from scattered contacts. A fixed
    grain is left out (`Model.solve_bodies`): its velocity stays its free one."""
    b = wp.tid()
    if solve_bodies.shape[0] > 0:
        b = solve_bodies[b]
    o = scene_base(b, body_scene)
    if iter_state[o + 1] != 0:
        return
    # every > 0 (Gauss-Seidel): only at the start of every every-th sweep, to clear the
    # drift of the sweep's in-place float32 sums
    if every > 0 and (iter_state[o + 3] == 0 or iter_state[o] == 0 or iter_state[o] % every != 0):
        return  # (sweep 0 starts from the solve's own first gather)
    f = zero(entry_f)
    tau = zero(entry_tau)
    s = body_start[b]
    for k in range(s, s + body_count[b]):
        f = f + entry_f[k]
        tau = tau + entry_tau[k]
    body_v[b] = v_free[b] + body_inv_mass[b] * f
    body_w[b] = w_free[b] + inv_I_world[b] * tau


@wp.func
def contact_law_residual_at(
    c: int,
    c_body_a: wp.array(dtype=int),
    c_body_b: wp.array(dtype=int),
    c_normal: wp.array(dtype=Any),
    c_tangent: wp.array(dtype=Any),
    c_ra: wp.array(dtype=Any),
    c_rb: wp.array(dtype=Any),
    c_W: wp.array(dtype=Any),
    c_mu: wp.array(dtype=float),
    c_bias: wp.array(dtype=float),
    c_P: wp.array(dtype=Any),
    body_v: wp.array(dtype=Any),
    body_w: wp.array(dtype=Any),
    inv_I_world: wp.array(dtype=Any),
    c_roll: wp.array(dtype=wp.vec2),
    c_M: wp.array(dtype=Any),
):
    """Contact c's law residual (velocity units) at the current iterate: P and the body
    velocities rebuilt from it, the true block W for the scale (`local_solver.law_residual`);
    with rolling resistance the larger of it and the rolling law's (`rolling_residual_at`)."""
    n = c_normal[c]
    t = c_tangent[c]
    F = frame(n, t)
    P = c_P[c]
    ba = c_body_a[c]
    bb = c_body_b[c]
    u = wp.transpose(F) * relative_velocity(ba, bb, c_ra[c], c_rb[c], body_v, body_w)
    r = law_residual(sym_unpack(c_W[c]), u + along_normal(c_bias[c], P), P, c_mu[c])
    return wp.max(r, rolling_residual_at(c, ba, bb, n, t, P[0], inv_I_world, body_w, c_roll, c_M))


@wp.kernel
def contact_law_residual(
    iter_state: wp.array(dtype=int),
    count: wp.array(dtype=int),
    c_body_a: wp.array(dtype=int),
    c_body_b: wp.array(dtype=int),
    c_normal: wp.array(dtype=Any),
    c_tangent: wp.array(dtype=Any),
    c_ra: wp.array(dtype=Any),
    c_rb: wp.array(dtype=Any),
    c_W: wp.array(dtype=Any),
    c_mu: wp.array(dtype=float),
    c_bias: wp.array(dtype=float),
    c_P: wp.array(dtype=Any),
    body_v: wp.array(dtype=Any),
    body_w: wp.array(dtype=Any),
    inv_I_world: wp.array(dtype=Any),
    c_roll: wp.array(dtype=wp.vec2),
    c_M: wp.array(dtype=Any),
    c_scene: wp.array(dtype=int),  # no entries: one scene
    # Out: iter_max[4 s + 3] = max over scene s's contacts of the law residual (velocity units)
    iter_max: wp.array(dtype=float),
):
    """stop="law": the exact law residual of the current iterate (its impulses and the
    velocities gathered from them, the true W for the scale), only when the check armed
    it (iter_state[2]): after the first sweep, and after a sweep whose own (one sweep
    behind) measure met tol. Every other sweep returns at once."""
    c = wp.tid()
    if c >= count[0]:
        return
    o = scene_base(c, c_scene)
    if iter_state[o + 1] != 0 or iter_state[o + 2] == 0 or iter_state[o + 3] == 0:
        return
    r = contact_law_residual_at(c, c_body_a, c_body_b, c_normal, c_tangent, c_ra, c_rb, c_W, c_mu, c_bias, c_P,
                                body_v, body_w, inv_I_world, c_roll, c_M)
    if r > iter_max[o + 3]:
        wp.atomic_max(iter_max, o + 3, r)


@wp.kernel
def check_convergence(
    stop: int,
    method: int,
    relaxation: float,
    tol: float,
    scene_v_ref: wp.array(dtype=float),  # per scene (`reference.scene_reference`)
    max_iter: int,
    step_counter: wp.array(dtype=int),
    hist_len: int,
    # In/out:
    iter_state: wp.array(dtype=int),
    iter_max: wp.array(dtype=float),
    cond: wp.array(dtype=int),
    accel: wp.array(dtype=float),
    stats_int: wp.array3d(dtype=int),
    stats_float: wp.array3d(dtype=float),
):
    """One thread per scene s (its state from o = 4 s, its statistics in column s): the
    sweep count, the stopping test, the momentum (nesterov) or relaxation (gauss_seidel)
    of the next sweep; a scene that is done leaves cond, the count of scenes still
    iterating, one lower."""
    sc = wp.tid()
    o = ITER * sc
    v_ref = scene_v_ref[sc]
    if iter_state[o + 1] != 0 or iter_state[o + 3] == 0:  # done, or colours of the sweep remain
        return
    it = iter_state[o] + 1
    iter_state[o] = it
    dp = iter_max[o]
    pm = iter_max[o + 1]
    res = float(0.0)
    if pm > 0.0:
        res = dp / pm
    slot = step_counter[0] % hist_len
    stats_int[slot, sc, Stat.ITERATIONS] = it
    stats_float[slot, sc, FStat.RESIDUAL] = res
    met = False
    measure = res
    arm = False
    if stop == Stop.LAW:
        # met only on the exact residual of this iterate (when armed); the sweep's own
        # measure, of the iterate before, arms that check for the next iteration
        measure = iter_max[o + 2] / v_ref
        if iter_state[o + 2] != 0:
            met = tol > 0.0 and iter_max[o + 3] <= tol * v_ref
        arm = tol > 0.0 and iter_max[o + 2] <= tol * v_ref
        iter_state[o + 2] = 0
        if arm and not met:
            iter_state[o + 2] = 1
        iter_max[o + 2] = 0.0
        iter_max[o + 3] = 0.0
    else:
        met = tol > 0.0 and dp <= tol * pm  # tol = 0: always max_iter sweeps
    if method == EngineMethod.NESTEROV:
        # the momentum of the next extrapolation; a restart (no momentum) once the measure
        # has not improved on its best since the last restart for PATIENCE sweeps
        theta = accel[o]
        if measure < accel[o + 2]:
            accel[o + 2] = measure
            accel[o + 3] = 0.0
        else:
            accel[o + 3] = accel[o + 3] + 1.0
        if accel[o + 3] >= float(PATIENCE) or arm:  # armed: no momentum, so that the checked Y is X
            accel[o] = 1.0
            accel[o + 1] = 0.0
            accel[o + 2] = 1.0e30
            accel[o + 3] = 0.0
        else:
            theta_next = 0.5 * (1.0 + wp.sqrt(1.0 + 4.0 * theta * theta))
            accel[o] = theta_next
            accel[o + 1] = (theta - 1.0) / theta_next
    if method == EngineMethod.GAUSS_SEIDEL:
        # the safeguard against cycling: a smaller relaxation once the measure has not
        # improved on its best for PATIENCE sweeps
        if measure < accel[o + 2]:
            accel[o + 2] = measure
            accel[o + 3] = 0.0
        else:
            accel[o + 3] = accel[o + 3] + 1.0
        if accel[o + 3] >= float(PATIENCE):
            accel[o] = wp.max(BACKOFF * accel[o], MIN_RELAXATION)
            accel[o + 2] = 1.0e30
            accel[o + 3] = 0.0
        stats_float[slot, sc, FStat.RELAXATION] = accel[o]
    else:
        stats_float[slot, sc, FStat.RELAXATION] = relaxation
    done = met or it >= max_iter
    if done and not met and tol > 0.0:
        stats_int[slot, sc, Stat.UNCONVERGED] = 1
    if done:
        iter_state[o + 1] = 1
        wp.atomic_sub(cond, 0, 1)
    iter_max[o] = 0.0
    iter_max[o + 1] = 0.0


@wp.kernel
def clear_step_stats(
    step_counter: wp.array(dtype=int),
    hist_len: int,
    stats_int: wp.array3d(dtype=int),
    stats_float: wp.array3d(dtype=float),
):
    """The step's slot of every scene's statistics to zero (one thread per scene and column)."""
    t = wp.tid()
    width = wp.max(stats_int.shape[2], stats_float.shape[2])
    sc = t / width
    k = t - sc * width
    slot = step_counter[0] % hist_len
    if k < stats_int.shape[2]:
        stats_int[slot, sc, k] = 0
    if k < stats_float.shape[2]:
        stats_float[slot, sc, k] = 0.0


@wp.kernel
def contact_stats(
    count: wp.array(dtype=int),
    needed: wp.array(dtype=int),
    step_counter: wp.array(dtype=int),
    hist_len: int,
    scene_v_ref: wp.array(dtype=float),  # per scene (`reference.scene_reference`)
    c_gap: wp.array(dtype=float),
    c_code: wp.array(dtype=int),
    c_body_a: wp.array(dtype=int),
    c_body_b: wp.array(dtype=int),
    c_normal: wp.array(dtype=Any),
    c_tangent: wp.array(dtype=Any),
    c_ra: wp.array(dtype=Any),
    c_rb: wp.array(dtype=Any),
    c_W: wp.array(dtype=Any),
    c_mu: wp.array(dtype=float),
    c_bias: wp.array(dtype=float),
    c_P: wp.array(dtype=Any),
    body_v: wp.array(dtype=Any),
    body_w: wp.array(dtype=Any),
    inv_I_world: wp.array(dtype=Any),
    c_roll: wp.array(dtype=wp.vec2),
    c_M: wp.array(dtype=Any),
    # Scenes (no entries: one scene):
    c_scene: wp.array(dtype=int),
    scene_sphere_start: wp.array(dtype=int),
    sphere_start: wp.array(dtype=int),
    sphere_count: wp.array(dtype=int),
    # Out:
    stats_int: wp.array3d(dtype=int),
    stats_float: wp.array3d(dtype=float),
):
    """Per-step contact statistics of the step's result: paths, ill-posed blocks,
    non-finite impulses, the deepest pushing overlap and the law residual (in its scene's v_ref), each
    in its scene's column; a scene's contact count from its spheres' contact lists."""
    c = wp.tid()
    slot = step_counter[0] % hist_len
    if c < stats_int.shape[1]:  # thread s < n_scenes: scene s's contacts
        n = count[0]
        if scene_sphere_start.shape[0] > 0:
            lo, hi = scene_range(c, scene_sphere_start, 0)
            n = 0
            if hi > lo:
                n = sphere_start[hi - 1] + sphere_count[hi - 1] - sphere_start[lo]
        stats_int[slot, c, Stat.CONTACTS] = n
        stats_int[slot, c, Stat.NEEDED] = needed[0]
    if c >= count[0]:
        return
    sc = scene_of(c, c_scene)
    wp.atomic_add(stats_int, slot, sc, Stat.PATH0 + (c_code[c] & Code.PATH_MASK), 1)
    # well-posedness of the true block (the sweep may solve with a mass-split one)
    if ill_posed(sym_unpack(c_W[c]), c_mu[c]):
        wp.atomic_add(stats_int, slot, sc, Stat.ILL_POSED, 1)
    p = c_P[c]
    if not finite(p):
        wp.atomic_add(stats_int, slot, sc, Stat.NONFINITE, 1)
    if p[0] > 0.0:
        wp.atomic_max(stats_float, slot, sc, FStat.MAX_OVERLAP, -c_gap[c])
    r = contact_law_residual_at(c, c_body_a, c_body_b, c_normal, c_tangent, c_ra, c_rb, c_W, c_mu, c_bias, c_P,
                                body_v, body_w, inv_I_world, c_roll, c_M)
    rv = r / scene_v_ref[sc]
    if rv > stats_float[slot, sc, FStat.LAW_RESIDUAL]:  # read first: few threads issue the atomic (record_max)
        wp.atomic_max(stats_float, slot, sc, FStat.LAW_RESIDUAL, rv)


@wp.kernel
def body_stats(
    step_counter: wp.array(dtype=int),
    hist_len: int,
    t0: float,
    dt: float,
    body_v: wp.array(dtype=Any),
    body_w: wp.array(dtype=Any),
    body_scene: wp.array(dtype=int),  # no entries: one scene
    # Out:
    stats_int: wp.array3d(dtype=int),
    stats_float: wp.array3d(dtype=float),
):
    b = wp.tid()
    slot = step_counter[0] % hist_len
    if b < stats_float.shape[1]:  # thread s < n_scenes: scene s's clock
        stats_float[slot, b, FStat.TIME] = t0 + float(step_counter[0] + 1) * dt  # time at the end of the step
    sc = scene_of(b, body_scene)
    if not (finite(body_v[b]) and finite(body_w[b])):
        wp.atomic_add(stats_int, slot, sc, Stat.NONFINITE, 1)
    else:  # the fastest body: what the time-step guard compares with the alert gap; read
        # first, as contact_stats does: few threads issue the atomic on the one shared slot
        sv = magnitude(body_v[b])
        if sv > stats_float[slot, sc, FStat.MAX_SPEED]:
            wp.atomic_max(stats_float, slot, sc, FStat.MAX_SPEED, sv)
        sw = magnitude(body_w[b])
        if sw > stats_float[slot, sc, FStat.MAX_SPIN]:
            wp.atomic_max(stats_float, slot, sc, FStat.MAX_SPIN, sw)


for _k in (contact_sweep, contact_sweep_rolling, contact_sweep_accelerated, contact_sweep_accelerated_rolling,
           begin_accelerated, accept_accelerated, contact_entries, body_gather,
           contact_law_residual, contact_stats, body_stats):
    instantiate(_k)
