"""Kernels of the grains' coupling to the volume-averaged fluid (3D): the drag laws, each
sphere's fluid at its centre, the drag and the pressure-gradient force per sphere, the
implicit drag's stiffness deposited on the cells, each grain's fluid impulse and
mobility, and the momentum the grains give back to the fluid (two-way coupling, balanced
in fixed point). Grid layout and codes: `fluid_grid`; formulation: docs/immersed.md.
"""

import warp as wp

from .fluid_grid import (DRAG_GIDASPOW, DRAG_HOLZER, DRAG_STOKES, EPS_MIN, MIXTURE, MOM_UNITS,
    OPEN, VOL_UNITS, cell_id, cell_velocity, cic_fluid, deposit)


@wp.func
def holzer_sommerfeld(re: float, phi: float, phi_cross: float):
    """Holzer and Sommerfeld (2008): the drag coefficient of a non-spherical particle of
    sphericity phi and crosswise sphericity phi_cross (the volume-equivalent sphere's cross
    section over the particle's projection normal to the flow), Re and the reference area
    of the volume-equivalent sphere."""
    return (8.0 / (re * wp.sqrt(phi_cross)) + 16.0 / (re * wp.sqrt(phi)) + 3.0 / (wp.sqrt(re) * wp.pow(phi, 0.75))
            + 0.42 * wp.pow(10.0, 0.4 * wp.pow(-wp.log10(phi), 0.2)) / phi_cross)


@wp.func
def holzer_coefficient(rho: float, mu: float, d_eq: float, e: float, U: float, phi: float, phi_cross: float):
    """beta with F = beta U on a whole grain (volume-equivalent diameter d_eq) at porosity e,
    slip U: the Holzer-Sommerfeld coefficient in Di Felice's voidage function."""
    re = wp.max(rho * e * U * d_eq / mu, 1.0e-12)
    cd = holzer_sommerfeld(re, phi, phi_cross)
    lg = 1.5 - wp.log10(re)
    chi = 3.7 - 0.65 * wp.exp(-0.5 * lg * lg)
    return 0.5 * cd * rho * 0.25 * wp.pi * d_eq * d_eq * e * e * wp.pow(e, -chi) * U


@wp.func
def drag_coefficient(law: int, rho: float, mu: float, d: float, e: float, U: float):
    """beta with F = beta U on one sphere of diameter d at porosity e, slip speed U
    (interstitial): Di Felice 1994; Gidaspow (Ergun for e < 0.8, Wen and Yu above); Stokes."""
    area = 0.25 * wp.pi * d * d
    if law == DRAG_STOKES:
        return 3.0 * wp.pi * mu * d
    if law == DRAG_GIDASPOW and e < 0.8:
        vol = wp.pi * d * d * d / 6.0
        return vol * (150.0 * (1.0 - e) * mu / (e * d * d) + 1.75 * rho * U / d)
    re = wp.max(rho * e * U * d / mu, 1.0e-12)
    if law == DRAG_GIDASPOW:
        cd = float(0.44)
        if re < 1000.0:
            cd = 24.0 / re * (1.0 + 0.15 * wp.pow(re, 0.687))
        return 0.5 * cd * rho * area * wp.pow(e, -1.65) * U
    cd = 0.63 + 4.8 / wp.sqrt(re)
    cd = cd * cd
    lg = 1.5 - wp.log10(re)
    chi = 3.7 - 0.65 * wp.exp(-0.5 * lg * lg)
    return 0.5 * cd * rho * area * e * e * wp.pow(e, -chi) * U



@wp.kernel
def cell_fields(
    form: int,
    n: wp.vec3i,
    h: float,
    rho: float,
    gravity: wp.vec3,
    bc: wp.array(dtype=int),  # (6,)
    vel: wp.array4d(dtype=float),
    p: wp.array(dtype=float),
    eps: wp.array(dtype=float),
    solid_flux: wp.array2d(dtype=wp.int64),  # (3, cells) the grains' volume flux, VOL_UNITS m/s (MIXTURE)
    blocked: wp.array(dtype=int),
    # Out:
    cell_u: wp.array(dtype=wp.vec3),  # cell-centred fluid velocity (MIXTURE: eps u_f + the grains' flux)
    cell_grad_p: wp.array(dtype=wp.vec3),  # cell-centred pressure gradient (SET_I only)
):
    """The velocity (mean of the two faces; MIXTURE: the mixture's volume flux eps u_f +
    (1 - eps) u_s) and the pressure gradient (mean of the two face gradients) at each cell
    centre. A wall-type face's gradient is the momentum equation's there (rho g: the fluid
    at the wall does not accelerate normal to it); an open face's is (0 - p) / (h / 2)."""
    i, j, k = wp.tid()
    I = wp.vec3i(i, j, k)
    c = cell_id(i, j, k, n)
    u = cell_velocity(vel, I)
    if form == MIXTURE:  # its grains feel no pressure gradient: none is computed
        q = wp.vec3(float(solid_flux[0, c]), float(solid_flux[1, c]), float(solid_flux[2, c])) / VOL_UNITS
        cell_u[c] = wp.max(eps[c], EPS_MIN) * u + q
        return
    cell_u[c] = u
    g = wp.vec3(0.0, 0.0, 0.0)
    for a in range(3):
        s = float(0.0)
        for side in range(2):
            J = I
            J[a] = I[a] - 1 + 2 * side
            if J[a] >= 0 and J[a] < n[a] and blocked[cell_id(J[0], J[1], J[2], n)] != 0:
                s += rho * gravity[a]  # a wall's solid: as at a wall side
            elif J[a] < 0 or J[a] >= n[a]:
                if bc[2 * a + side] == OPEN:
                    if side == 1:
                        s += -2.0 * p[c] / h
                    else:
                        s += 2.0 * p[c] / h
                else:
                    s += rho * gravity[a]
            else:
                dp = (p[cell_id(J[0], J[1], J[2], n)] - p[c]) / h
                if side == 0:
                    dp = -dp
                s += dp
        g[a] = 0.5 * s
    cell_grad_p[c] = g




@wp.kernel
def sphere_drag(
    form: int,
    law: int,
    gravity: wp.vec3,
    rho: float,
    mu: float,
    lo: wp.vec3,
    h: float,
    n: wp.vec3i,
    sphere_body: wp.array(dtype=int),
    sphere_volume: wp.array(dtype=float),
    sphere_x: wp.array(dtype=wp.vec3),
    body_x: wp.array(dtype=wp.vec3),
    body_v: wp.array(dtype=wp.vec3),
    body_w: wp.array(dtype=wp.vec3),
    eps: wp.array(dtype=float),
    cell_u: wp.array(dtype=wp.vec3),
    cell_grad_p: wp.array(dtype=wp.vec3),
    blocked: wp.array(dtype=int),
    # Out:
    sphere_beta: wp.array(dtype=float),  # the coefficient of the sphere's drag (F = beta (target - v))
    sphere_target: wp.array(dtype=wp.vec3),  # the body velocity at which its drag vanishes
    sphere_pressure: wp.array(dtype=wp.vec3),  # SET_I: -V grad p; MIXTURE: -rho_f V g
    sphere_eps: wp.array(dtype=float),  # the porosity at its centre
    # DRAG_HOLZER only (else unread): the body's orientation, its equivalent ellipsoid's
    # semi-axes (principal frame), sphericity and volume-equivalent diameter
    body_q: wp.array(dtype=wp.quat),
    grain_axes: wp.array(dtype=wp.vec3),
    grain_sphericity: wp.array(dtype=float),
    grain_d: wp.array(dtype=float),
):
    """Each sphere's fluid: cloud-in-cell porosity, velocity and pressure gradient at its
    centre; the drag law's coefficient beta at the slip of the start of the step, for the
    volume-equivalent diameter of its share of the grain. SET_I: F = beta (u_f - w x r - v)
    and -V grad p. MIXTURE: F = beta / eps^2 (u_mix - w x r - v), u_mix the mixture's
    volume flux eps u_f + (1 - eps) u_s (the slip (u_mix - u_s) / eps), and the buoyancy
    -rho_f V g: the drag of the set II formulation, beta / eps (u_f - v), at the fluid
    velocity that the grain's own motion leaves once the fluid has made way for it (the
    mixture's flux kept), implicit in the grain's velocity."""
    s = wp.tid()
    x = sphere_x[s]
    e = float(0.0)
    u = wp.vec3(0.0, 0.0, 0.0)
    gp = wp.vec3(0.0, 0.0, 0.0)
    for corner in range(8):
        c, w = cic_fluid(x, lo, h, n, corner, blocked)
        cc = cell_id(c[0], c[1], c[2], n)
        e += w * wp.max(eps[cc], EPS_MIN)
        u += w * cell_u[cc]
        gp += w * cell_grad_p[cc]
    b = sphere_body[s]
    r = x - body_x[b]
    target = u - wp.cross(body_w[b], r)
    V = sphere_volume[s]
    d = wp.pow(6.0 * V / wp.pi, 1.0 / 3.0)
    e = wp.min(e, 1.0)
    slip = wp.length(target - body_v[b])
    if form == MIXTURE:
        slip = slip / e
    beta = float(0.0)
    if law == DRAG_HOLZER:
        # the grain's coefficient at this sphere's slip, shared by volume: the projection of
        # the grain's equivalent ellipsoid normal to the slip sets the crosswise sphericity
        D = grain_d[b]
        nb = wp.quat_rotate_inv(body_q[b], target - body_v[b])
        ax = grain_axes[b]
        ln = wp.length(nb)
        cross = float(1.0)
        if ln > 0.0:
            nb = nb / ln
            proj = wp.pi * wp.sqrt((ax[1] * ax[2] * nb[0]) ** 2.0 + (ax[0] * ax[2] * nb[1]) ** 2.0
                                   + (ax[0] * ax[1] * nb[2]) ** 2.0)
            cross = 0.25 * wp.pi * D * D / proj
        share = V / (wp.pi * D * D * D / 6.0)
        beta = share * holzer_coefficient(rho, mu, D, e, slip, grain_sphericity[b], cross)
    else:
        beta = drag_coefficient(law, rho, mu, d, e, slip)
    if form == MIXTURE:
        beta = beta / (e * e)
        sphere_pressure[s] = -rho * V * gravity
    else:
        sphere_pressure[s] = -V * gp
    sphere_beta[s] = beta
    sphere_target[s] = target
    sphere_eps[s] = e


@wp.kernel
def deposit_stiffness(
    dt: float,
    rho: float,
    lo: wp.vec3,
    h: float,
    n: wp.vec3i,
    sphere_x: wp.array(dtype=wp.vec3),
    sphere_beta: wp.array(dtype=float),
    sphere_eps: wp.array(dtype=float),
    form: int,
    blocked: wp.array(dtype=int),
    # Out (zero before):
    stiff: wp.array(dtype=wp.int64),  # (cells,) dt_f K / (rho V_cell), MOM_UNITS
):
    """The cells' drag coefficients on the fluid's velocity, K = sum beta (SET_I) or sum
    beta eps (MIXTURE: the drag beta / eps^2 (u_mix - v) changes by beta / eps per unit
    of u_f), as the stiffness s = dt_f K / (rho eps V_cell) of the fluid's drag
    (`face_implicit`) once divided by eps."""
    s = wp.tid()
    k = sphere_beta[s]
    if form == MIXTURE:
        k = k * sphere_eps[s]
    deposit(sphere_x[s], lo, h, n, dt * k / (rho * h * h * h) * MOM_UNITS, stiff, blocked)


@wp.kernel
def body_fluid_impulse(
    dt: float,
    body_inv_mass: wp.array(dtype=float),  # the grains' own 1 / m (0: fixed)
    body_sphere_start: wp.array(dtype=int),
    body_sphere_count: wp.array(dtype=int),
    sphere_x: wp.array(dtype=wp.vec3),
    sphere_beta: wp.array(dtype=float),
    sphere_target: wp.array(dtype=wp.vec3),
    sphere_pressure: wp.array(dtype=wp.vec3),
    body_x: wp.array(dtype=wp.vec3),
    body_v: wp.array(dtype=wp.vec3),
    inv_I_world: wp.array(dtype=wp.mat33),
    # In/out: the free velocities (gravity in), the angular momentum
    v_free: wp.array(dtype=wp.vec3),
    w_free: wp.array(dtype=wp.vec3),
    body_L: wp.array(dtype=wp.vec3),
    # Out: the mobility the contact solve uses this step; stats[8]: the largest dt B / m
    # (the step over the grain's drag response time, `grainwarp.fluid.COUPLING_LIMIT`)
    inv_mass_eff: wp.array(dtype=float),
    stats: wp.array(dtype=float),
):
    """Drag implicit in the step's end velocity, contacts included: with B = sum beta_s and
    S = sum beta_s (u_s - w x r_s), m (v' - v) = dt (m g + S - B v' - V grad p) + P gives
    v_free = (m (v + dt g) + dt S - dt V grad p) / (m + dt B) and the mobility
    1 / (m + dt B) in place of 1 / m (so at rest on a floor the drag vanishes, and a
    settling grain reaches the drag law's terminal velocity at any dt). The drag and
    pressure torque is explicit, damped by 1 / (1 + dt sum beta_s |r_s|^2 |I^-1|) (no
    overshoot of the spin), and enters L and w_free alike."""
    b = wp.tid()
    im = body_inv_mass[b]
    if im <= 0.0:
        inv_mass_eff[b] = 0.0
        return
    s0 = body_sphere_start[b]
    B = float(0.0)
    Br = float(0.0)
    S = wp.vec3(0.0, 0.0, 0.0)
    Fp = wp.vec3(0.0, 0.0, 0.0)
    T = wp.vec3(0.0, 0.0, 0.0)
    v = body_v[b]
    for s in range(s0, s0 + body_sphere_count[b]):
        beta = sphere_beta[s]
        r = sphere_x[s] - body_x[b]
        B += beta
        Br += beta * wp.dot(r, r)
        S += beta * sphere_target[s]
        Fp += sphere_pressure[s]
        T += wp.cross(r, beta * (sphere_target[s] - v) + sphere_pressure[s])
    m = 1.0 / im
    v_free[b] = (m * v_free[b] + dt * (S + Fp)) / (m + dt * B)
    inv_mass_eff[b] = 1.0 / (m + dt * B)
    wp.atomic_max(stats, 8, dt * B * im)
    Ai = inv_I_world[b]
    lam = wp.max(wp.max(wp.length(Ai[0]), wp.length(Ai[1])), wp.length(Ai[2]))
    dL = dt * T / (1.0 + dt * Br * lam)
    body_L[b] = body_L[b] + dL
    w_free[b] = w_free[b] + Ai * dL


@wp.kernel
def deposit_momentum(
    dt: float,
    rho: float,
    lo: wp.vec3,
    h: float,
    n: wp.vec3i,
    sphere_body: wp.array(dtype=int),
    sphere_x: wp.array(dtype=wp.vec3),
    sphere_beta: wp.array(dtype=float),
    sphere_target: wp.array(dtype=wp.vec3),
    body_v: wp.array(dtype=wp.vec3),  # the step's end velocities
    blocked: wp.array(dtype=int),
    # Out (zero before):
    exchange: wp.array2d(dtype=wp.int64),  # (3, cells): the drag impulse on the fluid, MOM_UNITS
    exchange_sum: wp.array(dtype=wp.vec3d),  # (1,): the sum of the unrounded impulses (for the balance check)
):
    """The equal and opposite drag impulse -J_s, J_s = dt beta_s (u_s - w x r_s - v'), of
    each sphere (the grain's own drag of the step), spread over the cells with its
    cloud-in-cell weights in integer units (any summation order gives the same sums)."""
    s = wp.tid()
    J = dt * sphere_beta[s] * (sphere_target[s] - body_v[sphere_body[s]])
    q = 1.0 / (rho * h * h * h) * MOM_UNITS
    for corner in range(8):
        c, w = cic_fluid(sphere_x[s], lo, h, n, corner, blocked)
        cc = cell_id(c[0], c[1], c[2], n)
        for a in range(3):
            m = wp.int64(wp.round(-w * J[a] * q))
            if m != wp.int64(0):
                wp.atomic_add(exchange, a, cc, m)
    wp.atomic_add(exchange_sum, 0, wp.vec3d(wp.float64(-J[0]), wp.float64(-J[1]), wp.float64(-J[2])))
