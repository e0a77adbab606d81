"""Contact detection: hash-grid sphere pairs and sphere-wall pairs (2D and 3D).

Deterministic list build in three passes of one kernel: each sphere i of a mobile grain
counts its contacts (spheres of another grain and of its scene with gap below the alert
distance: those of mobile grains if j > i, those of fixed grains whatever their index;
then the active walls of its scene), an exclusive scan gives each sphere its first slot,
and the write pass fills the slots in the same order; `order_sphere_contacts` then sorts
each sphere's pair contacts by partner, so the list is the same whatever order the grid's
cells are visited in. A fixed grain's sphere owns no contact and skips its query, so a
dense glued floor or gate plate costs one test per sphere, not a query among its
neighbours.
Entries past the capacity are not written; `needed` records how many were asked for so
the host can regrow and redo the step (no contact is ever dropped silently).

2D: the disks' centres sit in the hash grid at z = grid_z, in a grid one layer deep whose
cells are a little over twice the query radius wide, so a query visits at most 2 x 2 cells
(see `grainwarp.stages.Scratch`); `dim.grid_point` brings them back to the plane.
"""

from typing import Any

import warp as wp

from .cells import cell_box, next_cell, wrap
from .dim import default_normal, grid_point, instantiate, wall_gap
from .scenes import scene_of, scene_range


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


@wp.func
def pair_candidate(
    i: int,
    j: int,
    xi: Any,
    ri: float,
    bi: int,
    si: int,
    write: int,
    slot: int,
    capacity: int,
    alert: float,
    mu_grain: float,
    mu_r_grain: float,
    sphere_body: wp.array(dtype=int),
    sphere_radius: wp.array(dtype=float),
    body_inv_mass: wp.array(dtype=float),
    sphere_scene: wp.array(dtype=int),
    sphere_x: wp.array(dtype=wp.vec3),
    c_sphere_a: wp.array(dtype=int),
    c_partner: wp.array(dtype=int),
    c_body_a: wp.array(dtype=int),
    c_body_b: wp.array(dtype=int),
    c_normal: wp.array(dtype=Any),
    c_gap: wp.array(dtype=float),
    c_point: wp.array(dtype=Any),
    c_mu: wp.array(dtype=float),
    c_roll: wp.array(dtype=wp.vec2),
    c_scene: wp.array(dtype=int),
):
    """Sphere i's test of the neighbour candidate j: a contact (written at slot in the
    write pass) if j is of another grain of i's scene, mobile with j > i or fixed, and its
    gap is below alert; returns the next slot."""
    if sphere_body[j] != bi and scene_of(j, sphere_scene) == si and (j > i or body_inv_mass[sphere_body[j]] == 0.0):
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
                if c_scene.shape[0] > 0:
                    c_scene[slot] = si
            return slot + 1
    return slot


def _sphere_contacts(hash_grid: bool):
    """The contact kernel, built (`wp.static`) with one of two neighbour searches:
    - hash_grid=True (`sphere_contacts`, CUDA): Warp's wp.HashGrid query;
    - hash_grid=False (`sphere_contacts_cells`, CPU): the cell list of `kernels/cells.py`,
      whose build has no fixed cost (Warp's CPU build sorts with two 65,536-bucket radix
      passes whatever the count: about 85 us a step, most of a small scene's step).
    Both visit the cells a query's box overlaps, each once; the candidates' order differs
    but not the contacts (`order_sphere_contacts`), so the two give the same bits."""

    def sphere_contacts(
        grid: wp.uint64,  # the wp.HashGrid (hash_grid=True; else unread)
        # The cell list (hash_grid=False; `kernels/cells.py`; else no entries):
        cell_start: wp.array(dtype=int),
        cell_points: wp.array(dtype=int),
        cell_dims: wp.vec3i,
        inv_width: float,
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
        body_inv_mass: wp.array(dtype=float),  # 0: a fixed grain (no contact with walls or other fixed grains)
        wall_kind: wp.array(dtype=int),
        wall_normal: wp.array(dtype=Any),
        wall_offset: wp.array(dtype=float),
        wall_lo: wp.array(dtype=Any),
        wall_hi: wp.array(dtype=Any),
        wall_mu: wp.array(dtype=float),
        wall_mu_r: wp.array(dtype=float),
        wall_remove_at: wp.array(dtype=float),
        n_walls: int,
        # Scenes (no entries: one scene):
        sphere_scene: wp.array(dtype=int),
        scene_wall_start: wp.array(dtype=int),
        # Data in:
        grid_x: wp.array(dtype=wp.vec3),  # the hash grid's points (sphere_x, or shifted per scene)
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
        c_scene: wp.array(dtype=int),  # no entries: one scene
    ):
        """Count pass (write = 0): sphere_count[i] = number of contacts sphere i owns.
        Write pass (write = 1): the same contacts, in the same order, from sphere_start[i]."""
        # threads in cell order (cell_order = 1): neighbouring threads query
        # neighbouring cells and read neighbouring spheres
        i = wp.tid()
        if cell_order != 0:
            if wp.static(hash_grid):
                i = wp.hash_grid_point_id(grid, i)
            else:
                i = cell_points[i]
        xi = grid_point(sphere_x[i], c_point)
        ri = sphere_radius[i]
        bi = sphere_body[i]
        si = scene_of(i, sphere_scene)
        if body_inv_mass[bi] == 0.0:  # a fixed grain's sphere owns no contact (nor queries)
            if write == 0:
                sphere_count[i] = 0
            return
        slot = int(0)
        if write != 0:
            slot = sphere_start[i]
        if wp.static(hash_grid):
            query = wp.hash_grid_query(grid, grid_x[i], query_radius)
            j = int(0)
            while wp.hash_grid_query_next(query, j):
                slot = pair_candidate(i, j, xi, ri, bi, si, write, slot, capacity, alert, mu_grain, mu_r_grain,
                                      sphere_body, sphere_radius, body_inv_mass, sphere_scene, sphere_x, c_sphere_a,
                                      c_partner, c_body_a, c_body_b, c_normal, c_gap, c_point, c_mu, c_roll, c_scene)
        else:
            lo, hi = cell_box(grid_x[i], query_radius, inv_width, cell_dims)
            # the wrapped coordinates step along each span (no division in the loops)
            z = wrap(lo[2], cell_dims[2])
            for _cz in range(lo[2], hi[2] + 1):
                y = wrap(lo[1], cell_dims[1])
                for _cy in range(lo[1], hi[1] + 1):
                    row = (z * cell_dims[1] + y) * cell_dims[0]
                    x = wrap(lo[0], cell_dims[0])
                    for _cx in range(lo[0], hi[0] + 1):
                        c = row + x
                        for k in range(cell_start[c], cell_start[c + 1]):
                            slot = pair_candidate(i, cell_points[k], xi, ri, bi, si, write, slot, capacity, alert,
                                                  mu_grain, mu_r_grain, sphere_body, sphere_radius, body_inv_mass,
                                                  sphere_scene, sphere_x, c_sphere_a, c_partner, c_body_a, c_body_b,
                                                  c_normal, c_gap, c_point, c_mu, c_roll, c_scene)
                        x = next_cell(x, cell_dims[0])
                    y = next_cell(y, cell_dims[1])
                z = next_cell(z, cell_dims[2])
        t = time[0]
        w_lo, w_hi = scene_range(si, scene_wall_start, n_walls)
        for w in range(w_lo, w_hi):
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
                        if c_scene.shape[0] > 0:
                            c_scene[slot] = si
                    slot += 1
        if write == 0:
            sphere_count[i] = slot

    return wp.kernel(sphere_contacts, module="unique")


sphere_contacts = _sphere_contacts(True)
sphere_contacts_cells = _sphere_contacts(False)


@wp.kernel
def order_sphere_contacts(
    capacity: int,
    n_spheres: int,
    sphere_start: wp.array(dtype=int),
    sphere_count: wp.array(dtype=int),
    # In/out: the fields that differ between one sphere's pair contacts
    c_partner: wp.array(dtype=int),
    c_body_b: wp.array(dtype=int),
    c_normal: wp.array(dtype=Any),
    c_gap: wp.array(dtype=float),
    c_point: wp.array(dtype=Any),
    c_roll: wp.array(dtype=wp.vec2),
):
    """Each sphere's pair contacts sorted by partner (insertion sort of a few entries; its
    wall contacts follow, already in wall order): the list no longer depends on the order
    in which the hash grid visits cells, so a scene's contacts come in the same order
    whatever else shares the grid (a scene of an ensemble, or alone) and whatever the
    grid's size."""
    i = wp.tid()
    lo = sphere_start[i]
    hi = wp.min(lo + sphere_count[i], capacity)
    rolling = c_roll.shape[0] > 0
    for a in range(lo + 1, hi):
        p = c_partner[a]
        if p >= n_spheres:
            break
        if c_partner[a - 1] > p:
            bb = c_body_b[a]
            n = c_normal[a]
            g = c_gap[a]
            x = c_point[a]
            r = wp.vec2(0.0, 0.0)
            if rolling:
                r = c_roll[a]
            k = a
            while k > lo and c_partner[k - 1] > p:
                c_partner[k] = c_partner[k - 1]
                c_body_b[k] = c_body_b[k - 1]
                c_normal[k] = c_normal[k - 1]
                c_gap[k] = c_gap[k - 1]
                c_point[k] = c_point[k - 1]
                if rolling:
                    c_roll[k] = c_roll[k - 1]
                k -= 1
            c_partner[k] = p
            c_body_b[k] = bb
            c_normal[k] = n
            c_gap[k] = g
            c_point[k] = x
            if rolling:
                c_roll[k] = r


instantiate(sphere_contacts)
instantiate(sphere_contacts_cells)
instantiate(order_sphere_contacts)
