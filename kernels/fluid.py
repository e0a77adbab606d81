"""Kernels of the volume-averaged fluid and its coupling to the grains (3D).

The fluid lives on a regular MAC grid of cells h wide: cell (i, j, k) spans
lo + h [i, i + 1] x [j, j + 1] x [k, k + 1]; the porosity eps, the pressure p and the
exchanged momentum are cell values; velocity component a lives on the faces normal to a,
in one padded array vel (3, nx + 1, ny + 1, nz + 1): vel[a, i, j, k] is the a-component
on the lower a-face of cell (i, j, k) (index a runs 0..n_a, the others 0..n_b - 1).
Formulation, boundaries, fixed-point deposits and the coupling: docs/immersed.md.

Boundary codes, per side (2 a: the low side of axis a, 2 a + 1 the high side):
WALL (no slip), SLIP (free slip), OPEN (p = 0, zero normal gradient), INFLOW (a given
superficial normal velocity, no slip along it).

Walls inside the box (`block_cells`): a cell lying wholly in the solid of an active wall
(behind a plane, inside a box) is blocked: its faces are closed (zero velocity, no slip
for the tangential velocity beside a solid region), its row of the pressure problem is
the identity, and the cloud-in-cell weights of a sphere near it fold back onto the fluid
cells (`cic_fluid`), as they do at the box's sides.
"""

import warp as wp

from .enums import Wall

WALL = wp.constant(0)
SLIP = wp.constant(1)
OPEN = wp.constant(2)
INFLOW = wp.constant(3)
EPS_MIN = wp.constant(0.2)  # the porosity the drag law and the fluid's 1/eps see at least
VOL_UNITS = wp.constant(1099511627776.0)  # 2^40 fixed-point units of a cell's volume
MOM_UNITS = wp.constant(1099511627776.0)  # 2^40 units of rho_f V_cell (m/s): 1e-12 m/s

DRAG_DI_FELICE = wp.constant(0)
DRAG_GIDASPOW = wp.constant(1)  # Ergun below eps 0.8, Wen-Yu above
DRAG_STOKES = wp.constant(2)  # 3 pi mu d U (a test of the Stokes limit)
DRAG_HOLZER = wp.constant(3)  # Holzer-Sommerfeld 2008 per grain (shape and orientation), Di Felice's voidage

# the coupling (`grainwarp.fluid.Fluid.coupling`, docs/immersed.md section 2)
SET_I = wp.constant(0)  # fluid -eps grad p; grains -V grad p and beta (u_f - v)
MIXTURE = wp.constant(1)  # fluid -grad p; grains -rho_f V g and beta / eps^2 (u_mix - v)


@wp.func
def cell_id(i: int, j: int, k: int, n: wp.vec3i):
    return (i * n[1] + j) * n[2] + k


@wp.func
def clampi(i: int, n: int):
    return wp.min(wp.max(i, 0), n - 1)


@wp.func
def cic(x: wp.vec3, lo: wp.vec3, h: float, n: wp.vec3i, corner: int):
    """Cloud-in-cell: the cell (ids folded into the grid) and the weight of one of the 8
    cell centres around x (corner bits: x, y, z upper). The weights of a point sum to 1
    (a point beyond the last centre folds its weight onto the boundary cell), so that a
    deposit keeps its total and the field it makes is continuous in x."""
    s = (x - lo) / h - wp.vec3(0.5, 0.5, 0.5)
    w = float(1.0)
    c = wp.vec3i(0, 0, 0)
    for a in range(3):
        f = wp.floor(s[a])
        t = s[a] - f
        up = (corner >> a) & 1
        i = int(f) + up
        if up == 1:
            w = w * t
        else:
            w = w * (1.0 - t)
        c[a] = clampi(i, n[a])
    return c, w


@wp.func
def cic_fluid(x: wp.vec3, lo: wp.vec3, h: float, n: wp.vec3i, corner: int, blocked: wp.array(dtype=int)):
    """`cic` with a corner inside a wall's solid (a blocked cell) moved, axis by axis, onto
    the index of the cell holding x: the weight folds back onto the fluid side as it does
    at the box's sides (continuous in x along a wall; totals kept)."""
    c, w = cic(x, lo, h, n, corner)
    if blocked[cell_id(c[0], c[1], c[2], n)] != 0:
        s = (x - lo) / h
        for a in range(3):
            if blocked[cell_id(c[0], c[1], c[2], n)] != 0:
                c[a] = clampi(int(wp.floor(s[a])), n[a])
    return c, w


@wp.func
def face_sides_blocked(blocked: wp.array(dtype=int), a: int, I: wp.vec3i, n: wp.vec3i, beyond: bool):
    """Whether each of the a-face I's two cells (low, high) is blocked; a side beyond the
    grid counts as `beyond`."""
    lo_b = beyond
    if I[a] > 0:
        L = I
        L[a] = I[a] - 1
        lo_b = blocked[cell_id(L[0], L[1], L[2], n)] != 0
    hi_b = beyond
    if I[a] < n[a]:
        hi_b = blocked[cell_id(I[0], I[1], I[2], n)] != 0
    return lo_b, hi_b


@wp.func
def face_closed(blocked: wp.array(dtype=int), a: int, I: wp.vec3i, n: wp.vec3i):
    """Whether the a-face I (inside the grid) touches a blocked cell."""
    lo_b, hi_b = face_sides_blocked(blocked, a, I, n, False)
    return lo_b or hi_b


@wp.func
def face_buried(blocked: wp.array(dtype=int), a: int, I: wp.vec3i, n: wp.vec3i):
    """Whether the a-face I lies inside solid: both its cells blocked (or beyond the grid)."""
    lo_b, hi_b = face_sides_blocked(blocked, a, I, n, True)
    return lo_b and hi_b


@wp.kernel
def block_cells(
    lo: wp.vec3,
    h: float,
    n: wp.vec3i,
    use_walls: int,
    wall_kind: wp.array(dtype=int),
    wall_normal: wp.array(dtype=wp.vec3),
    wall_offset: wp.array(dtype=float),
    wall_lo: wp.array(dtype=wp.vec3),
    wall_hi: wp.array(dtype=wp.vec3),
    wall_remove_at: wp.array(dtype=float),
    time: wp.array(dtype=float),
    n_walls: int,
    # Out (pin_cell set to the number of cells before):
    blocked: wp.array(dtype=int),  # (cells,) 1: the cell lies wholly in an active wall's solid
    pin_cell: wp.array(dtype=int),  # (1,) the first fluid cell (a closed box's pressure is pinned there)
):
    """Cells wholly behind an active plane (every corner at n . x <= offset, to 1e-3 h) or
    inside an active box (to 1e-3 h) are blocked; a wall on the box's side blocks nothing."""
    i, j, k = wp.tid()
    c = cell_id(i, j, k, n)
    b = int(0)
    if use_walls != 0:
        t = time[0]
        c_lo = lo + h * wp.vec3(float(i), float(j), float(k))
        c_hi = c_lo + wp.vec3(h, h, h)
        tol = 1.0e-3 * h
        for w in range(n_walls):
            if t < wall_remove_at[w]:
                if wall_kind[w] == int(Wall.PLANE):
                    nn = wall_normal[w]
                    far = float(0.0)  # the largest n . x over the cell's corners
                    for a in range(3):
                        far += nn[a] * wp.where(nn[a] > 0.0, c_hi[a], c_lo[a])
                    if far <= wall_offset[w] + tol:
                        b = 1
                else:
                    bl = wall_lo[w]
                    bh = wall_hi[w]
                    inside = True
                    for a in range(3):
                        if c_lo[a] < bl[a] - tol or c_hi[a] > bh[a] + tol:
                            inside = False
                    if inside:
                        b = 1
    blocked[c] = b
    if b == 0:
        wp.atomic_min(pin_cell, 0, c)


@wp.func
def deposit(x: wp.vec3, lo: wp.vec3, h: float, n: wp.vec3i, value: float, out: wp.array(dtype=wp.int64),
            blocked: wp.array(dtype=int)):
    """Add value (in fixed-point units) to the cells around x with its cloud-in-cell weights,
    each share rounded to an integer: the same sums in any order."""
    for corner in range(8):
        c, w = cic_fluid(x, lo, h, n, corner, blocked)
        q = wp.int64(wp.round(w * value))
        if q != wp.int64(0):
            wp.atomic_add(out, cell_id(c[0], c[1], c[2], n), q)


# ---------------------------------------------------------------------- porosity
@wp.kernel
def deposit_volume(
    lo: wp.vec3,
    h: float,
    n: wp.vec3i,
    sphere_x: wp.array(dtype=wp.vec3),
    sphere_volume: wp.array(dtype=float),  # each sphere's share of its grain's union volume
    blocked: wp.array(dtype=int),
    # Out (zero before):
    solid: wp.array(dtype=wp.int64),  # (cells,) solid volume, VOL_UNITS per cell volume
    stats: wp.array(dtype=float),  # [7]: spheres whose centre left the fluid box, [9]: whose centre lies in a
    # blocked cell (`fluid_stats`)
):
    s = wp.tid()
    x = sphere_x[s]
    inside = True
    for a in range(3):
        if x[a] < lo[a] or x[a] > lo[a] + h * float(n[a]):
            inside = False
    if not inside:
        wp.atomic_add(stats, 7, 1.0)
    else:
        g = (x - lo) / h
        if blocked[cell_id(clampi(int(g[0]), n[0]), clampi(int(g[1]), n[1]), clampi(int(g[2]), n[2]), n)] != 0:
            wp.atomic_add(stats, 9, 1.0)
    deposit(sphere_x[s], lo, h, n, sphere_volume[s] / (h * h * h) * VOL_UNITS, solid, blocked)


@wp.kernel
def porosity(
    solid: wp.array(dtype=wp.int64),
    # Out:
    eps: wp.array(dtype=float),
):
    c = wp.tid()
    eps[c] = 1.0 - float(solid[c]) / VOL_UNITS


@wp.kernel
def deposit_solid_flux(
    lo: wp.vec3,
    h: float,
    n: wp.vec3i,
    sphere_x: wp.array(dtype=wp.vec3),
    sphere_volume: wp.array(dtype=float),
    sphere_body: wp.array(dtype=int),
    body_x: wp.array(dtype=wp.vec3),
    body_v: wp.array(dtype=wp.vec3),
    body_w: wp.array(dtype=wp.vec3),
    blocked: wp.array(dtype=int),
    # Out (zero before):
    solid_flux: wp.array2d(dtype=wp.int64),  # (3, cells) sum of V_s u_s / V_cell, VOL_UNITS m/s
):
    """The grains' volume flux (1 - eps) u_s of each cell, with the porosity's weights."""
    s = wp.tid()
    b = sphere_body[s]
    x = sphere_x[s]
    u = body_v[b] + wp.cross(body_w[b], x - body_x[b])
    q = sphere_volume[s] / (h * h * h) * VOL_UNITS
    for corner in range(8):
        c, w = cic_fluid(x, lo, h, n, corner, blocked)
        cc = cell_id(c[0], c[1], c[2], n)
        for a in range(3):
            m = wp.int64(wp.round(w * q * u[a]))
            if m != wp.int64(0):
                wp.atomic_add(solid_flux, a, cc, m)


@wp.func
def eps_at(eps: wp.array(dtype=float), i: int, j: int, k: int, n: wp.vec3i):
    return wp.max(eps[cell_id(clampi(i, n[0]), clampi(j, n[1]), clampi(k, n[2]), n)], EPS_MIN)


@wp.func
def face_eps(eps: wp.array(dtype=float), a: int, I: wp.vec3i, n: wp.vec3i):
    """eps on the a-face I: the mean of its two cells (a boundary face: its one cell)."""
    L = I
    L[a] = I[a] - 1
    R = I
    R[a] = wp.min(I[a], n[a] - 1)
    L[a] = wp.max(L[a], 0)
    return 0.5 * (eps_at(eps, L[0], L[1], L[2], n) + eps_at(eps, R[0], R[1], R[2], n))


@wp.func
def cell_stiffness(stiff: wp.array(dtype=wp.int64), eps: wp.array(dtype=float), i: int, j: int, k: int,
                   n: wp.vec3i):
    c = cell_id(clampi(i, n[0]), clampi(j, n[1]), clampi(k, n[2]), n)
    return float(stiff[c]) / MOM_UNITS / wp.max(eps[c], EPS_MIN)


@wp.func
def face_implicit(stiff: wp.array(dtype=wp.int64), eps: wp.array(dtype=float), a: int, I: wp.vec3i, n: wp.vec3i):
    """1 + s on the a-face I (s the mean of its cells' drag stiffness): the fluid's drag is
    implicit in its end velocity, so its increment and its pressure gradient are divided by
    it (stable however light the fluid is against the grains' drag)."""
    L = I
    L[a] = wp.max(I[a] - 1, 0)
    R = I
    R[a] = wp.min(I[a], n[a] - 1)
    return 1.0 + 0.5 * (cell_stiffness(stiff, eps, L[0], L[1], L[2], n) + cell_stiffness(stiff, eps, R[0], R[1], R[2], n))


# ---------------------------------------------------------------------- coupling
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


@wp.func
def cell_velocity(vel: wp.array4d(dtype=float), c: wp.vec3i):
    return wp.vec3(
        0.5 * (vel[0, c[0], c[1], c[2]] + vel[0, c[0] + 1, c[1], c[2]]),
        0.5 * (vel[1, c[0], c[1], c[2]] + vel[1, c[0], c[1] + 1, c[2]]),
        0.5 * (vel[2, c[0], c[1], c[2]] + vel[2, c[0], c[1], c[2] + 1]),
    )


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


@wp.func
def face_denominator(form: int, stiff: wp.array(dtype=wp.int64), eps: wp.array(dtype=float), a: int, I: wp.vec3i,
                     n: wp.vec3i):
    """What the pressure's velocity change grad phi is divided by on the a-face I: 1 + s
    (SET_I: the fluid's momentum carries -eps grad p), eps_f (1 + s) (MIXTURE: -grad p)."""
    d = face_implicit(stiff, eps, a, I, n)
    if form == MIXTURE:
        d = d * face_eps(eps, a, I, n)
    return d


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


# ---------------------------------------------------------------------- fluid step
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
