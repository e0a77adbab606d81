"""Contact detection: hash-grid sphere pairs and sphere-wall pairs (2D and 3D).

Deterministic list build in three passes of one kernel: each sphere i counts its contacts
(spheres j > i of another grain with gap below the alert distance, then active walls), an
exclusive scan gives each sphere its first slot, and the write pass fills the slots in the
same order.
Entries past the capacity are not written; `needed` records how many were asked for so
the host can regrow and redo the step (no contact is ever dropped silently).

2D: the disks' centres sit in the hash grid at z = grid_z, in a grid one layer deep whose
cells are a little over twice the query radius wide, so a query visits at most 2 x 2 cells
(see `grainwarp.stages.Scratch`); `dim.grid_point` brings them back to the plane.
"""

from typing import Any

import warp as wp

from .dim import default_normal, grid_point, instantiate, wall_gap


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
    mu_r_grain: float,
    # Model:
    sphere_body: wp.array(dtype=int),
    sphere_radius: wp.array(dtype=float),
    wall_kind: wp.array(dtype=int),
    wall_normal: wp.array(dtype=Any),
    wall_offset: wp.array(dtype=float),
    wall_lo: wp.array(dtype=Any),
    wall_hi: wp.array(dtype=Any),
    wall_mu: wp.array(dtype=float),
    wall_mu_r: wp.array(dtype=float),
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
    c_normal: wp.array(dtype=Any),
    c_gap: wp.array(dtype=float),
    c_point: wp.array(dtype=Any),
    c_mu: wp.array(dtype=float),
    c_roll: wp.array(dtype=wp.vec2),  # (mu_r R, R), R = r_i r_j / (r_i + r_j) or r_i at a wall; no entries: no rolling resistance
):
    """Count pass (write = 0): sphere_count[i] = number of contacts sphere i owns.
    Write pass (write = 1): the same contacts, in the same order, from sphere_start[i]."""
    # threads in hash-grid cell order (cell_order = 1): neighbouring threads query
    # neighbouring cells and read neighbouring spheres
    i = wp.tid()
    if cell_order != 0:
        i = wp.hash_grid_point_id(grid, i)
    x3 = sphere_x[i]
    xi = grid_point(x3, c_point)
    ri = sphere_radius[i]
    bi = sphere_body[i]
    slot = int(0)
    if write != 0:
        slot = sphere_start[i]
    query = wp.hash_grid_query(grid, x3, query_radius)
    j = int(0)
    while wp.hash_grid_query_next(query, j):
        if j > i and sphere_body[j] != bi:
            dx = grid_point(sphere_x[j], c_point) - xi
            dist = wp.length(dx)
            d = dist - ri - sphere_radius[j]
            if d < alert:
                if write != 0 and slot < capacity:
                    n = default_normal(dx)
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
                    if c_roll.shape[0] > 0:
                        rj = sphere_radius[j]
                        R = ri * rj / (ri + rj)
                        c_roll[slot] = wp.vec2(mu_r_grain * R, R)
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
                    if c_roll.shape[0] > 0:
                        c_roll[slot] = wp.vec2(wall_mu_r[w] * ri, ri)
                slot += 1
    if write == 0:
        sphere_count[i] = slot


instantiate(sphere_contacts)
