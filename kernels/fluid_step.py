"""Kernels of the fluid step (3D): the predictor (advection, viscosity, gravity, the
exchanged momentum), the pressure problem (its right-hand side, the matrix-free operator,
its diagonal and its assembled rows), the projection, and the step's checks and
statistics. Grid layout and codes: `fluid_grid`; formulation: docs/immersed.md.
"""

import warp as wp

from .fluid_grid import (EPS_MIN, INFLOW, MIXTURE, MOM_UNITS, OPEN, WALL, cell_id, cell_velocity,
    face_buried, face_closed, face_denominator, face_eps, face_implicit)


@wp.func
def face_in(a: int, I: wp.vec3i, n: wp.vec3i):
    ok = True
    for b in range(3):
        hi = n[b] - 1
        if b == a:
            hi = n[b]
        if I[b] < 0 or I[b] > hi:
            ok = False
    return ok


@wp.func
def vel_ghost(vel: wp.array4d(dtype=float), bc: wp.array(dtype=int), a: int, I: wp.vec3i, n: wp.vec3i):
    """Component a on face I, which may lie one cell beyond the grid along an axis b != a:
    the ghost value that puts the side's condition on the boundary (no slip and inflow:
    zero tangential velocity, -u; slip and open: zero gradient, +u)."""
    J = I
    sign = float(1.0)
    for b in range(3):
        if b != a:
            side = int(-1)
            if J[b] < 0:
                J[b] = 0
                side = 2 * b
            elif J[b] >= n[b]:
                J[b] = n[b] - 1
                side = 2 * b + 1
            if side >= 0:
                t = bc[side]
                if t == WALL or t == INFLOW:
                    sign = -sign
    return sign * vel[a, J[0], J[1], J[2]]


@wp.kernel
def predict(
    form: int,
    dt: float,
    h: float,
    nu: float,
    n: wp.vec3i,
    gravity: wp.vec3,
    bc: wp.array(dtype=int),
    inflow: wp.array(dtype=float),  # (6,) superficial normal velocity of INFLOW sides (into the domain: +)
    eps: wp.array(dtype=float),
    stiff: wp.array(dtype=wp.int64),
    vel: wp.array4d(dtype=float),
    exchange: wp.array2d(dtype=wp.int64),
    blocked: wp.array(dtype=int),
    # Out:
    vel_star: wp.array4d(dtype=float),
):
    """u* = u + [dt (-(u . grad) u + nu lap u + g) + (exchanged momentum) / (rho eps_f V)] / (1 + s)
    on every interior face (first-order upwind advection; s the drag stiffness, `face_implicit`); boundary faces get their condition:
    walls 0, inflow U / eps, open faces their own value plus dt g (the projection then corrects it);
    faces touching a wall's solid (a blocked cell) 0, the tangential velocity beside a
    solid region mirrored (-u: no slip on the solid's face)."""
    a, i, j, k = wp.tid()
    I = wp.vec3i(i, j, k)
    if not face_in(a, I, n):
        return
    if face_closed(blocked, a, I, n):
        vel_star[a, i, j, k] = 0.0
        return
    na = n[a]
    if I[a] == 0 or I[a] == na:
        side = 2 * a
        inner = I
        inner[a] = 1
        sgn = float(1.0)
        if I[a] == na:
            side = 2 * a + 1
            inner[a] = na - 1
            sgn = -1.0
        t = bc[side]
        out = float(0.0)
        if t == INFLOW:
            out = sgn * inflow[side] / face_eps(eps, a, I, n)
        elif t == OPEN:  # its own value and gravity: the projection sets what crosses it
            ga = gravity[a]
            if form == MIXTURE:
                ga = ga / face_eps(eps, a, I, n)
            out = vel[a, i, j, k] + dt * ga
        vel_star[a, i, j, k] = out
        return
    u0 = vel[a, i, j, k]
    adv = float(0.0)
    lap = float(0.0)
    for b in range(3):
        Im = I
        Im[b] = I[b] - 1
        Ip = I
        Ip[b] = I[b] + 1
        um = vel_ghost(vel, bc, a, Im, n)
        up = vel_ghost(vel, bc, a, Ip, n)
        if b != a:  # a neighbour inside a wall's solid: no slip on the solid's face
            if Im[b] >= 0 and face_buried(blocked, a, Im, n):
                um = -u0
            if Ip[b] < n[b] and face_buried(blocked, a, Ip, n):
                up = -u0
        lap += up + um - 2.0 * u0
        Ub = u0
        if b != a:  # component b at this face: the mean of its 4 faces around it
            J0 = I
            J0[a] = I[a] - 1
            J1 = J0
            J1[b] = J0[b] + 1
            J2 = I
            J3 = I
            J3[b] = I[b] + 1
            Ub = 0.25 * (vel[b, J0[0], J0[1], J0[2]] + vel[b, J1[0], J1[1], J1[2]]
                         + vel[b, J2[0], J2[1], J2[2]] + vel[b, J3[0], J3[1], J3[2]])
        if Ub > 0.0:
            adv += Ub * (u0 - um)
        else:
            adv += Ub * (up - u0)
    # the exchanged momentum of the two cells, each cell's split between its two faces
    # (a cell next to a boundary face gives all of it to its inner face)
    L = I
    L[a] = I[a] - 1
    wl = float(0.5)
    if L[a] == 0 or face_closed(blocked, a, L, n):
        wl = 1.0
    wr = float(0.5)
    R = I
    R[a] = I[a] + 1
    if I[a] == na - 1 or face_closed(blocked, a, R, n):
        wr = 1.0
    m = wl * float(exchange[a, cell_id(L[0], L[1], L[2], n)]) + wr * float(exchange[a, cell_id(i, j, k, n)])
    ef = face_eps(eps, a, I, n)
    ga = gravity[a]
    if form == MIXTURE:  # rho_f g per volume (the fluid's weight and the grains' buoyancy) over rho_f eps
        ga = ga / ef
    inc = dt * (-adv / h + nu * lap / (h * h) + ga) + m / MOM_UNITS / ef
    vel_star[a, i, j, k] = u0 + inc / face_implicit(stiff, eps, a, I, n)


@wp.func
def flux_difference(eps: wp.array(dtype=float), vel: wp.array4d(dtype=float), I: wp.vec3i, n: wp.vec3i):
    """h div(eps_f u) of cell I: the net outflux of eps_f u over its faces."""
    div = float(0.0)
    for a in range(3):
        U = I
        U[a] = I[a] + 1
        div += face_eps(eps, a, U, n) * vel[a, U[0], U[1], U[2]] - face_eps(eps, a, I, n) * vel[a, I[0], I[1], I[2]]
    return div


@wp.kernel
def divergence_rhs(
    dt: float,
    h: float,
    n: wp.vec3i,
    eps: wp.array(dtype=float),
    eps_prev: wp.array(dtype=float),
    vel_star: wp.array4d(dtype=float),
    blocked: wp.array(dtype=int),
    # Out:
    rhs: wp.array(dtype=float),
):
    """b = -h^2 (div(eps_f u*) + (eps - eps_prev) / dt): the right-hand side of
    A phi = b, A = -h^2 div(eps_f grad) (`poisson_matvec`), phi = dt p / rho."""
    i, j, k = wp.tid()
    c = cell_id(i, j, k, n)
    if blocked[c] != 0:
        rhs[c] = 0.0
        return
    div = flux_difference(eps, vel_star, wp.vec3i(i, j, k), n)
    rhs[c] = -(h * div + h * h * (wp.max(eps[c], EPS_MIN) - wp.max(eps_prev[c], EPS_MIN)) / dt)


@wp.func
def face_coefficient(form: int, stiff: wp.array(dtype=wp.int64), eps: wp.array(dtype=float), a: int, I: wp.vec3i,
                     n: wp.vec3i):
    """a_f of the a-face I in A (`poisson_matvec`): eps_f / (1 + s_f) (MIXTURE: 1 / (1 + s_f))."""
    return face_eps(eps, a, I, n) / face_denominator(form, stiff, eps, a, I, n)


@wp.func
def poisson_row(form: int, n: wp.vec3i, bc: wp.array(dtype=int), pin: float, pin_cell: wp.array(dtype=int),
                blocked: wp.array(dtype=int), eps: wp.array(dtype=float), stiff: wp.array(dtype=wp.int64),
                I: wp.vec3i, x: wp.array(dtype=float), apply: int):
    """Row I of A: (A x)_I when apply, else the diagonal A_II (x unread). A blocked
    cell's row is the identity; a face to one is closed (Neumann)."""
    c = cell_id(I[0], I[1], I[2], n)
    xc = float(1.0)
    if apply != 0:
        xc = x[c]
    if blocked[c] != 0:
        return xc
    s = float(0.0)
    if c == pin_cell[0]:
        s = pin * xc
    for a in range(3):
        for side in range(2):
            J = I
            J[a] = I[a] - 1 + 2 * side
            F = I
            F[a] = I[a] + side
            coef = face_coefficient(form, stiff, eps, a, F, n)
            if J[a] < 0 or J[a] >= n[a]:
                if bc[2 * a + side] == OPEN:
                    s += 2.0 * coef * xc
            elif blocked[cell_id(J[0], J[1], J[2], n)] == 0:
                xn = float(0.0)
                if apply != 0:
                    xn = x[cell_id(J[0], J[1], J[2], n)]
                s += coef * (xc - xn)
    return s


@wp.kernel
def poisson_matvec(
    form: int,
    n: wp.vec3i,
    bc: wp.array(dtype=int),
    pin: float,  # added to the first fluid cell's diagonal when no side is open (fixes the constant)
    pin_cell: wp.array(dtype=int),
    blocked: wp.array(dtype=int),
    eps: wp.array(dtype=float),
    stiff: wp.array(dtype=wp.int64),
    x: wp.array(dtype=float),
    y: wp.array(dtype=float),
    alpha: float,
    beta: float,
    z: wp.array(dtype=float),
):
    """z = alpha A x + beta y, A x = sum over the cell's faces of a_f (x_c - x_nb),
    a_f = eps_f / (1 + s_f) (MIXTURE: 1 / (1 + s_f)): walls and inflow contribute nothing (Neumann), an open face
    2 a_f x_c (p = 0 on it)."""
    i, j, k = wp.tid()
    c = cell_id(i, j, k, n)
    s = poisson_row(form, n, bc, pin, pin_cell, blocked, eps, stiff, wp.vec3i(i, j, k), x, 1)
    z[c] = alpha * s + beta * y[c]


@wp.kernel
def poisson_diagonal(
    form: int,
    n: wp.vec3i,
    bc: wp.array(dtype=int),
    pin: float,
    pin_cell: wp.array(dtype=int),
    blocked: wp.array(dtype=int),
    eps: wp.array(dtype=float),
    stiff: wp.array(dtype=wp.int64),
    # Out:
    inv_diag: wp.array(dtype=float),
):
    i, j, k = wp.tid()
    c = cell_id(i, j, k, n)
    s = poisson_row(form, n, bc, pin, pin_cell, blocked, eps, stiff, wp.vec3i(i, j, k), inv_diag, 0)
    inv_diag[c] = 1.0 / wp.max(s, 1.0e-12)


@wp.kernel
def poisson_triplets(
    form: int,
    n: wp.vec3i,
    bc: wp.array(dtype=int),
    pin: float,
    pin_cell: wp.array(dtype=int),
    blocked: wp.array(dtype=int),
    eps: wp.array(dtype=float),
    stiff: wp.array(dtype=wp.int64),
    # Out: (7 cells,) the assembled A (`poisson_matvec`) as triplets, 7 a row: the diagonal,
    # then the 6 neighbours (absent ones: a zero on the diagonal)
    rows: wp.array(dtype=int),
    cols: wp.array(dtype=int),
    vals: wp.array(dtype=float),
):
    i, j, k = wp.tid()
    I = wp.vec3i(i, j, k)
    c = cell_id(i, j, k, n)
    rows[7 * c] = c
    cols[7 * c] = c
    vals[7 * c] = poisson_row(form, n, bc, pin, pin_cell, blocked, eps, stiff, I, vals, 0)
    for a in range(3):
        for side in range(2):
            t = 7 * c + 1 + 2 * a + side
            J = I
            J[a] = I[a] - 1 + 2 * side
            F = I
            F[a] = I[a] + side
            rows[t] = c
            cols[t] = c
            vals[t] = 0.0
            if blocked[c] == 0 and J[a] >= 0 and J[a] < n[a]:
                cj = cell_id(J[0], J[1], J[2], n)
                if blocked[cj] == 0:
                    cols[t] = cj
                    vals[t] = -face_coefficient(form, stiff, eps, a, F, n)


@wp.kernel
def jacobi_precondition(inv_diag: wp.array(dtype=float), x: wp.array(dtype=float), y: wp.array(dtype=float),
                        alpha: float, beta: float, z: wp.array(dtype=float)):
    c = wp.tid()
    z[c] = alpha * inv_diag[c] * x[c] + beta * y[c]


@wp.kernel
def project(
    form: int,
    h: float,
    n: wp.vec3i,
    bc: wp.array(dtype=int),
    eps: wp.array(dtype=float),
    stiff: wp.array(dtype=wp.int64),
    phi: wp.array(dtype=float),
    vel_star: wp.array4d(dtype=float),
    blocked: wp.array(dtype=int),
    # Out:
    vel: wp.array4d(dtype=float),
):
    """u = u* - grad phi / (1 + s_f) (MIXTURE: / (eps_f (1 + s_f))) on interior and open
    faces (walls, inflow and faces touching a wall's solid keep u*)."""
    a, i, j, k = wp.tid()
    I = wp.vec3i(i, j, k)
    if not face_in(a, I, n):
        return
    u = vel_star[a, i, j, k]
    if face_closed(blocked, a, I, n):
        vel[a, i, j, k] = u
        return
    na = n[a]
    L = I
    L[a] = I[a] - 1
    f = face_denominator(form, stiff, eps, a, I, n) * h
    if I[a] == 0:
        if bc[2 * a] == OPEN:
            u = u - 2.0 * phi[cell_id(i, j, k, n)] / f
    elif I[a] == na:
        if bc[2 * a + 1] == OPEN:
            u = u + 2.0 * phi[cell_id(L[0], L[1], L[2], n)] / f
    else:
        u = u - (phi[cell_id(i, j, k, n)] - phi[cell_id(L[0], L[1], L[2], n)]) / f
    vel[a, i, j, k] = u


@wp.kernel
def solve_check(
    cg_iter: wp.array(dtype=int),
    r_norm_sq: wp.array(dtype=float),
    atol_sq: wp.array(dtype=float),
    max_iter: int,
    # Out: [4] the fluid steps whose pressure solve stopped at max_iter unconverged, [5] the most iterations
    out: wp.array(dtype=float),
):
    if r_norm_sq[0] > atol_sq[0] and cg_iter[0] >= max_iter:
        out[4] = out[4] + 1.0
    out[5] = wp.max(out[5], float(cg_iter[0]))


@wp.kernel
def pressure_from_phi(dt: float, rho: float, phi: wp.array(dtype=float), p: wp.array(dtype=float)):
    c = wp.tid()
    p[c] = rho * phi[c] / dt


@wp.kernel
def fluid_stats(
    dt: float,
    h: float,
    n: wp.vec3i,
    eps: wp.array(dtype=float),
    eps_prev: wp.array(dtype=float),
    vel: wp.array4d(dtype=float),
    stiff: wp.array(dtype=wp.int64),
    # Out (zero at the start of a batch): [max |u| dt / h, max (1 - eps), max |continuity
    # residual| dt (a fraction of the cell's volume per step), non-finite cells, unconverged
    # pressure solves, most CG iterations (`solve_check`), the coupling's stiffness s =
    # dt sum(beta) / (rho eps V_cell) at most, spheres outside the box (`deposit_volume`),
    # the grains' dt B / m at most (`body_fluid_impulse`)]
    out: wp.array(dtype=float),
):
    i, j, k = wp.tid()
    I = wp.vec3i(i, j, k)
    c = cell_id(i, j, k, n)
    u = cell_velocity(vel, I)
    div = flux_difference(eps, vel, I, n)
    res = div * dt / h + wp.max(eps[c], EPS_MIN) - wp.max(eps_prev[c], EPS_MIN)
    cfl = wp.max(wp.max(wp.abs(u[0]), wp.abs(u[1])), wp.abs(u[2])) * dt / h
    if cfl == cfl and div == div:
        wp.atomic_max(out, 0, cfl)
        wp.atomic_max(out, 2, wp.abs(res))
    else:
        wp.atomic_add(out, 3, 1.0)
    wp.atomic_max(out, 1, 1.0 - eps[c])
    wp.atomic_max(out, 6, float(stiff[c]) / MOM_UNITS / wp.max(eps[c], EPS_MIN))
