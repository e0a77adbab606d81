"""The fluid's grid (3D): its layout, boundary and law codes, the walls' blocked cells,
the fixed-point deposits and the porosity, and the face helpers the coupling
(`fluid_coupling`) and the fluid step (`fluid_step`) share.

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


@wp.func
def cell_velocity(vel: wp.array4d(dtype=float), c: wp.vec3i):
    return wp.vec3(
        0.5 * (vel[0, c[0], c[1], c[2]] + vel[0, c[0] + 1, c[1], c[2]]),
        0.5 * (vel[1, c[0], c[1], c[2]] + vel[1, c[0], c[1] + 1, c[2]]),
        0.5 * (vel[2, c[0], c[1], c[2]] + vel[2, c[0], c[1], c[2] + 1]),
    )



@wp.func
def face_denominator(form: int, stiff: wp.array(dtype=wp.int64), eps: wp.array(dtype=float), a: int, I: wp.vec3i,
                     n: wp.vec3i):
    """What the pressure's velocity change grad phi is divided by on the a-face I: 1 + s
    (SET_I: the fluid's momentum carries -eps grad p), eps_f (1 + s) (MIXTURE: -grad p)."""
    d = face_implicit(stiff, eps, a, I, n)
    if form == MIXTURE:
        d = d * face_eps(eps, a, I, n)
    return d
