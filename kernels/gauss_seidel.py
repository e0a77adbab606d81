"""Coloured Gauss-Seidel sweep of the engine (`SolverSettings(method="gauss_seidel")`).

The contacts are visited colour by colour (`coloring.py`): each contact takes the body
velocities as the contacts before it left them, solves its local problem exactly with the
true block W (no mass splitting: a Gauss-Seidel sweep needs none), relaxes, and adds the
change of its impulse into its bodies' velocities at once. No two contacts of one colour
share a body, so a colour runs in parallel without atomics and in any order.

Two launch modes give the same numbers: on CUDA `sweep_one_color` runs once per colour,
the colour taken from the cursor `color_state[3]` that `advance_color` moves, so a
captured loop body does one colour and the convergence check acts at the end of each
sweep (iter_state[3] = 1); on the CPU, where a launch runs its threads in order,
`sweep_in_color_order` does the whole sweep in one launch, contacts in colour order.
(Two kernels, not one with a branch on the mode: the branch cost the CPU sweep 40 %.)
On the CPU `sweep_symmetric` (SolverSettings(order="symmetric"), built from the same
definition as `sweep_in_color_order`) skips the colouring and sweeps the contacts in
their own order, forward and backward in turn.

The sweep also writes each contact's body-list entries, so that a gather rebuilds the
velocities from the impulses: every `jacobi.REGATHER`-th sweep and after the iterations
(the in-place float32 sums drift).
"""

from typing import Any

import warp as wp

from .dim import instantiate, magnitude, moment, zero
from .jacobi import record_max, record_rolling_law, solve_contact, store_entries
from .rolling import inverse_inertias, relative_spin, rolling_block, rolling_on, rolling_solve


@wp.func
def rolling_in_place(
    c: int,
    relaxation: float,
    law: int,
    ba: int,
    bb: int,
    w_start: Any,
    pn_start: float,
    pn_new: float,
    inv_I_world: wp.array(dtype=Any),
    c_normal: wp.array(dtype=Any),
    c_tangent: wp.array(dtype=Any),
    c_roll: wp.array(dtype=wp.vec2),
    c_M: wp.array(dtype=Any),
    body_w: wp.array(dtype=Any),
    iter_max: wp.array(dtype=float),
):
    """Contact c's rolling update after its force update (whose change the bodies already
    hold): the exact rolling solve at the bodies' current spins and the new P_n, relaxed,
    its change added into the spins at once; the law residual of the state the contact
    started from (w_start, the old M and P_n). Returns the new moment impulse."""
    roll = c_roll[c]
    n = c_normal[c]
    t = c_tangent[c]
    Ia, Ib = inverse_inertias(ba, bb, inv_I_world)
    A = rolling_block(Ia, Ib, 1.0, 1.0, bb)
    M_old = c_M[c]
    if law != 0:
        record_rolling_law(iter_max, 0, A, n, t, w_start, M_old, roll[0] * pn_start, roll[1])
    w0 = relative_spin(ba, bb, body_w) - A * M_old
    M_new = M_old + relaxation * (rolling_solve(A, n, t, w0, roll[0] * pn_new) - M_old)
    dM = M_new - M_old
    c_M[c] = M_new
    body_w[ba] = body_w[ba] - Ia * dM
    if bb >= 0:
        body_w[bb] = body_w[bb] + Ib * dM
    record_max(iter_max, 0, magnitude(dM) / roll[1], magnitude(M_new) / roll[1])
    return M_new


@wp.func
def solve_in_place(
    c: int,
    relaxation: float,
    law: int,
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
    # In/out:
    body_v: wp.array(dtype=Any),
    body_w: wp.array(dtype=Any),
    c_P: wp.array(dtype=Any),
    c_code: wp.array(dtype=int),
    iter_max: wp.array(dtype=float),
    # Body-list entries out:
    c_slot_a: wp.array(dtype=int),
    c_slot_b: wp.array(dtype=int),
    entry_f: wp.array(dtype=Any),
    entry_tau: wp.array(dtype=Any),
    c_roll: wp.array(dtype=wp.vec2),
    c_M: wp.array(dtype=Any),
):
    """Contact c's Gauss-Seidel step: the local solve at the bodies' current velocities
    (`jacobi.solve_contact`), the change of its impulse added into them at once, then its
    rolling update likewise (`rolling_in_place`), its body-list entries written."""
    ba = c_body_a[c]
    bb = c_body_b[c]
    roll = rolling_on(c_roll)
    w_start = zero(body_w)
    if roll:
        w_start = relative_spin(ba, bb, body_w)
    F, P_old, P_new = solve_contact(c, relaxation, law, ba, bb, c_normal, c_tangent, c_ra, c_rb, c_W, c_mu, c_bias,
                                    body_v, body_w, c_P, c_code, iter_max, 0)
    dp = F * (P_new - P_old)
    # plain writes: no other contact of this colour touches these bodies
    body_v[ba] = body_v[ba] - body_inv_mass[ba] * dp
    body_w[ba] = body_w[ba] - inv_I_world[ba] * moment(c_ra[c], dp)
    if bb >= 0:
        body_v[bb] = body_v[bb] + body_inv_mass[bb] * dp
        body_w[bb] = body_w[bb] + inv_I_world[bb] * moment(c_rb[c], dp)
    m = zero(entry_tau)
    if roll:
        m = rolling_in_place(c, relaxation, law, ba, bb, w_start, P_old[0], P_new[0], inv_I_world, c_normal, c_tangent,
                             c_roll, c_M, body_w, iter_max)
    store_entries(c, bb, F * P_new, c_ra[c], c_rb[c], c_slot_a, c_slot_b, entry_f, entry_tau, m)


@wp.kernel
def sweep_one_color(
    law: int,
    iter_state: wp.array(dtype=int),
    accel: wp.array(dtype=float),  # [relaxation now, -, best measure, sweeps since] (`check_convergence`)
    # Colouring:
    color_state: wp.array(dtype=int),
    color_start: wp.array(dtype=int),
    color_count: wp.array(dtype=int),
    color_order: wp.array(dtype=int),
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
    # In/out:
    body_v: wp.array(dtype=Any),
    body_w: wp.array(dtype=Any),
    c_P: wp.array(dtype=Any),
    c_code: wp.array(dtype=int),
    iter_max: wp.array(dtype=float),
    # Body-list entries out:
    c_slot_a: wp.array(dtype=int),
    c_slot_b: wp.array(dtype=int),
    entry_f: wp.array(dtype=Any),
    entry_tau: wp.array(dtype=Any),
    # Rolling resistance (without entries: none):
    c_roll: wp.array(dtype=wp.vec2),
    c_M: wp.array(dtype=Any),
):
    """The contacts of colour color_state[3] (the cursor), in parallel."""
    i = wp.tid()
    k = color_state[3]
    if iter_state[1] != 0 or k >= color_state[0] or i >= color_count[k]:
        return
    solve_in_place(color_order[color_start[k] + i], accel[0], law, body_inv_mass, inv_I_world, c_body_a, c_body_b, c_normal, c_tangent, c_ra, c_rb, c_W, c_mu,
                   c_bias, body_v, body_w, c_P, c_code, iter_max, c_slot_a, c_slot_b, entry_f, entry_tau, c_roll, c_M)


def _sequential_sweep(symmetric: bool):
    """The whole Gauss-Seidel sweep in one launch, for the CPU (a launch's threads run in
    order), built (`wp.static`) in one of two orders:
    - symmetric=False (`sweep_in_color_order`): the contacts in colour order, the bits of
      the per-colour launches (CUDA's mode);
    - symmetric=True (`sweep_symmetric`, SolverSettings(order="symmetric")): no colouring,
      the contacts in their own order on even sweeps and reversed on odd ones (symmetric
      Gauss-Seidel): each sees every change before it; color_order is not read."""

    def sweep(
        law: int,
        iter_state: wp.array(dtype=int),
        count: wp.array(dtype=int),
        accel: wp.array(dtype=float),
        color_order: wp.array(dtype=int),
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
        # In/out:
        body_v: wp.array(dtype=Any),
        body_w: wp.array(dtype=Any),
        c_P: wp.array(dtype=Any),
        c_code: wp.array(dtype=int),
        iter_max: wp.array(dtype=float),
        # Body-list entries out:
        c_slot_a: wp.array(dtype=int),
        c_slot_b: wp.array(dtype=int),
        entry_f: wp.array(dtype=Any),
        entry_tau: wp.array(dtype=Any),
        # Rolling resistance (without entries: none):
        c_roll: wp.array(dtype=wp.vec2),
        c_M: wp.array(dtype=Any),
    ):
        i = wp.tid()
        n = count[0]
        if iter_state[1] != 0 or i >= n:
            return
        c = i
        if wp.static(symmetric):
            if iter_state[0] % 2 == 1:
                c = n - 1 - i
        else:
            c = color_order[i]
        solve_in_place(c, accel[0], law, body_inv_mass, inv_I_world, c_body_a, c_body_b, c_normal, c_tangent, c_ra, c_rb,
                       c_W, c_mu, c_bias, body_v, body_w, c_P, c_code, iter_max, c_slot_a, c_slot_b, entry_f, entry_tau,
                       c_roll, c_M)

    sweep.__qualname__ = "sweep_symmetric" if symmetric else "sweep_in_color_order"  # the kernel's key
    return wp.kernel(sweep, module="unique")


sweep_in_color_order = _sequential_sweep(False)
sweep_symmetric = _sequential_sweep(True)


@wp.kernel
def advance_color(
    per_color: int,
    # In/out:
    iter_state: wp.array(dtype=int),
    color_state: wp.array(dtype=int),
):
    """Move the colour cursor; iter_state[3] = 1 when a whole sweep has been done."""
    if iter_state[1] != 0:
        return
    if per_color == 0:
        iter_state[3] = 1
        return
    k = color_state[3] + 1
    if k >= color_state[0]:
        color_state[3] = 0
        iter_state[3] = 1
    else:
        color_state[3] = k
        iter_state[3] = 0


for _k in (sweep_one_color, sweep_in_color_order, sweep_symmetric):
    instantiate(_k)
