"""Contact detection: hash-grid sphere pairs and sphere-wall pairs.

Deterministic list build in three passes of one kernel: each sphere i counts its contacts
(spheres j > i of another grain with gap below the alert distance, then active walls), an
exclusive scan gives each sphere its first slot, and the write pass fills the slots in the
same order.
Entries past the capacity are not written; `needed` records how many were asked for so
the host can regrow and redo the step (no contact is ever dropped silently).
"""

import warp as wp

WALL_PLANE = wp.constant(0)
WALL_BOX = wp.constant(1)


@wp.func
def wall_gap(kind: int, normal: wp.vec3, offset: float, lo: wp.vec3, hi: wp.vec3, x: wp.vec3, r: float):
    """Gap and unit normal (from the sphere towards the wall) between sphere (x, r) and a wall."""
    if kind == WALL_PLANE:
        return wp.dot(normal, x) - offset - r, -normal
    # solid axis-aligned box
    c = wp.vec3(wp.clamp(x[0], lo[0], hi[0]), wp.clamp(x[1], lo[1], hi[1]), wp.clamp(x[2], lo[2], hi[2]))
    diff = x - c
    dist = wp.length(diff)
    if dist > 0.0:
        return dist - r, -diff / dist
    # centre inside the box: leave through the nearest face
    best = x[0] - lo[0]
    n = wp.vec3(1.0, 0.0, 0.0)
    if hi[0] - x[0] < best:
        best = hi[0] - x[0]
        n = wp.vec3(-1.0, 0.0, 0.0)
    if x[1] - lo[1] < best:
        best = x[1] - lo[1]
        n = wp.vec3(0.0, 1.0, 0.0)
    if hi[1] - x[1] < best:
        best = hi[1] - x[1]
        n = wp.vec3(0.0, -1.0, 0.0)
    if x[2] - lo[2] < best:
        best = x[2] - lo[2]
        n = wp.vec3(0.0, 0.0, 1.0)
    if hi[2] - x[2] < best:
        best = hi[2] - x[2]
        n = wp.vec3(0.0, 0.0, -1.0)
    return -best - r, n


@wp.func
def wall_active(remove_at: float, time: float):
    return time < remove_at


@wp.kernel
def total_contacts(
    sphere_count: wp.array(dtype=int),
    sphere_start: wp.array(dtype=int),
    capacity: int,
    # Out:
    count: wp.array(dtype=int),
    needed: wp.array(dtype=int),
):
    last = sphere_count.shape[0] - 1
    total = sphere_start[last] + sphere_count[last]
    count[0] = wp.min(total, capacity)
    needed[0] = wp.max(needed[0], total)


@wp.kernel
def sphere_contacts(
    grid: wp.uint64,
    cell_order: int,
    query_radius: float,
    alert: float,
    write: int,
    capacity: int,
    n_spheres: int,
    mu_grain: float,
    # Model:
    sphere_body: wp.array(dtype=int),
    sphere_radius: wp.array(dtype=float),
    wall_kind: wp.array(dtype=int),
    wall_normal: wp.array(dtype=wp.vec3),
    wall_offset: wp.array(dtype=float),
    wall_lo: wp.array(dtype=wp.vec3),
    wall_hi: wp.array(dtype=wp.vec3),
    wall_mu: wp.array(dtype=float),
    wall_remove_at: wp.array(dtype=float),
    n_walls: int,
    # Data in:
    sphere_x: wp.array(dtype=wp.vec3),
    sphere_start: wp.array(dtype=int),
    time: wp.array(dtype=float),
    # Out (count pass, write = 0):
    sphere_count: wp.array(dtype=int),
    # Contacts out (write pass, write = 1):
    c_sphere_a: wp.array(dtype=int),
    c_partner: wp.array(dtype=int),
    c_body_a: wp.array(dtype=int),
    c_body_b: wp.array(dtype=int),
    c_normal: wp.array(dtype=wp.vec3),
    c_gap: wp.array(dtype=float),
    c_point: wp.array(dtype=wp.vec3),
    c_mu: wp.array(dtype=float),
):
    """Count pass (write = 0): sphere_count[i] = number of contacts sphere i owns.
    Write pass (write = 1): the same contacts, in the same order, from sphere_start[i]."""
    # threads in hash-grid cell order (cell_order = 1): neighbouring threads query
    # neighbouring cells and read neighbouring spheres
    i = wp.tid()
    if cell_order != 0:
        i = wp.hash_grid_point_id(grid, i)
    xi = sphere_x[i]
    ri = sphere_radius[i]
    bi = sphere_body[i]
    slot = int(0)
    if write != 0:
        slot = sphere_start[i]
    query = wp.hash_grid_query(grid, xi, query_radius)
    j = int(0)
    while wp.hash_grid_query_next(query, j):
        if j > i and sphere_body[j] != bi:
            dx = sphere_x[j] - xi
            dist = wp.length(dx)
            d = dist - ri - sphere_radius[j]
            if d < alert:
                if write != 0 and slot < capacity:
                    n = wp.vec3(0.0, 0.0, 1.0)
                    if dist > 0.0:
                        n = dx / dist
                    c_sphere_a[slot] = i
                    c_partner[slot] = j
                    c_body_a[slot] = bi
                    c_body_b[slot] = sphere_body[j]
                    c_normal[slot] = n
                    c_gap[slot] = d
                    c_point[slot] = xi + (ri + 0.5 * d) * n
                    c_mu[slot] = mu_grain
                slot += 1
    t = time[0]
    for w in range(n_walls):
        if wall_active(wall_remove_at[w], t):
            d, n = wall_gap(wall_kind[w], wall_normal[w], wall_offset[w], wall_lo[w], wall_hi[w], xi, ri)
            if d < alert:
                if write != 0 and slot < capacity:
                    c_sphere_a[slot] = i
                    c_partner[slot] = n_spheres + w
                    c_body_a[slot] = bi
                    c_body_b[slot] = -1
                    c_normal[slot] = n
                    c_gap[slot] = d
                    c_point[slot] = xi + (ri + 0.5 * d) * n
                    c_mu[slot] = wall_mu[w]
                slot += 1
    if write == 0:
        sphere_count[i] = slot


# ---------------------------------------------------------------------- 2D
# Disks live in the plane; the hash grid holds their centres at z = grid_z in a grid one
# layer deep, with cells a little over twice the query radius wide, so that a query visits
# at most 2 x 2 cells (see Simulation).


@wp.func
def wall_gap_2d(kind: int, normal: wp.vec2, offset: float, lo: wp.vec2, hi: wp.vec2, x: wp.vec2, r: float):
    """Gap and unit normal (from the disk towards the wall) between disk (x, r) and a
    line (kind WALL_PLANE) or a solid axis-aligned rectangle (WALL_BOX)."""
    if kind == WALL_PLANE:
        return wp.dot(normal, x) - offset - r, -normal
    c = wp.vec2(wp.clamp(x[0], lo[0], hi[0]), wp.clamp(x[1], lo[1], hi[1]))
    diff = x - c
    dist = wp.length(diff)
    if dist > 0.0:
        return dist - r, -diff / dist
    best = x[0] - lo[0]
    n = wp.vec2(1.0, 0.0)
    if hi[0] - x[0] < best:
        best = hi[0] - x[0]
        n = wp.vec2(-1.0, 0.0)
    if x[1] - lo[1] < best:
        best = x[1] - lo[1]
        n = wp.vec2(0.0, 1.0)
    if hi[1] - x[1] < best:
        best = hi[1] - x[1]
        n = wp.vec2(0.0, -1.0)
    return -best - r, n


@wp.kernel
def sphere_contacts_2d(
    grid: wp.uint64,
    cell_order: int,
    query_radius: float,
    alert: float,
    write: int,
    capacity: int,
    n_spheres: int,
    mu_grain: float,
    # Model:
    sphere_body: wp.array(dtype=int),
    sphere_radius: wp.array(dtype=float),
    wall_kind: wp.array(dtype=int),
    wall_normal: wp.array(dtype=wp.vec2),
    wall_offset: wp.array(dtype=float),
    wall_lo: wp.array(dtype=wp.vec2),
    wall_hi: wp.array(dtype=wp.vec2),
    wall_mu: wp.array(dtype=float),
    wall_remove_at: wp.array(dtype=float),
    n_walls: int,
    # Data in:
    sphere_x: wp.array(dtype=wp.vec3),
    sphere_start: wp.array(dtype=int),
    time: wp.array(dtype=float),
    # Out (count pass, write = 0):
    sphere_count: wp.array(dtype=int),
    # Contacts out (write pass, write = 1):
    c_sphere_a: wp.array(dtype=int),
    c_partner: wp.array(dtype=int),
    c_body_a: wp.array(dtype=int),
    c_body_b: wp.array(dtype=int),
    c_normal: wp.array(dtype=wp.vec2),
    c_gap: wp.array(dtype=float),
    c_point: wp.array(dtype=wp.vec2),
    c_mu: wp.array(dtype=float),
):
    """The 2D twin of `sphere_contacts`: same passes, same order, disks in the plane."""
    i = wp.tid()
    if cell_order != 0:
        i = wp.hash_grid_point_id(grid, i)  # cell order, as in 3D
    x3 = sphere_x[i]
    xi = wp.vec2(x3[0], x3[1])
    ri = sphere_radius[i]
    bi = sphere_body[i]
    slot = int(0)
    if write != 0:
        slot = sphere_start[i]
    query = wp.hash_grid_query(grid, x3, query_radius)
    j = int(0)
    while wp.hash_grid_query_next(query, j):
        if j > i and sphere_body[j] != bi:
            xj = sphere_x[j]
            dx = wp.vec2(xj[0], xj[1]) - xi
            dist = wp.length(dx)
            d = dist - ri - sphere_radius[j]
            if d < alert:
                if write != 0 and slot < capacity:
                    n = wp.vec2(0.0, 1.0)
                    if dist > 0.0:
                        n = dx / dist
                    c_sphere_a[slot] = i
                    c_partner[slot] = j
                    c_body_a[slot] = bi
                    c_body_b[slot] = sphere_body[j]
                    c_normal[slot] = n
                    c_gap[slot] = d
                    c_point[slot] = xi + (ri + 0.5 * d) * n
                    c_mu[slot] = mu_grain
                slot += 1
    t = time[0]
    for w in range(n_walls):
        if wall_active(wall_remove_at[w], t):
            d, n = wall_gap_2d(wall_kind[w], wall_normal[w], wall_offset[w], wall_lo[w], wall_hi[w], xi, ri)
            if d < alert:
                if write != 0 and slot < capacity:
                    c_sphere_a[slot] = i
                    c_partner[slot] = n_spheres + w
                    c_body_a[slot] = bi
                    c_body_b[slot] = -1
                    c_normal[slot] = n
                    c_gap[slot] = d
                    c_point[slot] = xi + (ri + 0.5 * d) * n
                    c_mu[slot] = wall_mu[w]
                slot += 1
    if write == 0:
        sphere_count[i] = slot
