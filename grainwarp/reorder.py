"""Re-sorting grains by cell: bodies numbered in the order of the cells their centres sit in.

A packed column built layer by layer numbers its grains in space order: the spheres a
contact joins, and the bodies a sweep reads, sit close together in memory. A long mixed
flow scrambles that order, and every stage that reads per-sphere or per-body data through
a contact then reads scattered memory (issue 16: random numbering cost the whole step 6 to
19 % at 10^5 rods on an H100). `Simulation.reorder()` renumbers the bodies by cell (cells
of the hash grid's width, the slowest axis last: z, then y, then x in 3D; y then x in 2D)
within each scene of an ensemble, the spheres following their bodies, and carries the
warm start over to the new numbers, so the step after a re-sort starts from the impulses
it would have started from.

The physics does not depend on the numbering: the same contacts are found (as a set of
grain pairs) and each sweep solves the same local problems; only the order in which a
body's contact impulses are summed changes, so a re-sorted run agrees with an unsorted
one to float32 round-off, not bit for bit (`tests/test_reorder.py`). `Simulation.body_id`
maps the current numbering back to the bodies of the model the run was built with.

Functions:
    cell_order(model, x, cell_width) -> order (new body -> old body), scene by scene
    remap_warm_start(contacts, sphere_new_of_old, fixed) -> entries moved (int)
"""

from __future__ import annotations

import numpy as np

__all__ = ["cell_order", "inverse", "permute_state", "relabel_contacts", "remap_warm_start"]


def cell_order(model, x: np.ndarray, cell_width: float) -> np.ndarray:
    """(n_bodies,) int64 new -> old: the bodies of each scene sorted by the cell of their
    centre x ((n_bodies, dim), host) in cells of `cell_width`, the last axis slowest; ties
    (one cell) keep their current order, so the result is deterministic. Each scene's cells
    start at its own lowest corner, so a scene of an ensemble is sorted as it is alone."""
    x = np.asarray(x, dtype=np.float64)
    if not np.isfinite(x).all():
        raise FloatingPointError("reorder: body positions are not finite")
    scene = np.repeat(np.arange(model.n_scenes), np.diff(model.scene_body_start))
    lo = np.zeros_like(x)  # each scene's cells from its own corner: an ensemble's scene is
    for s in range(model.n_scenes):  # sorted as it would be alone
        sl = model.scene_bodies(s)
        if sl.stop > sl.start:
            lo[sl] = x[sl].min(axis=0)
    cells = np.floor((x - lo) / float(cell_width)).astype(np.int64)
    keys = [cells[:, a] for a in range(x.shape[1])] + [scene]  # np.lexsort: the last key is the primary one
    return np.lexsort(keys).astype(np.int64)


def remap_warm_start(contacts, sphere_new_of_old: np.ndarray, fixed: np.ndarray) -> int:
    """Renumber the warm start (the previous step's contacts, per owning sphere: partner
    and world impulse, and the rolling moment) in place for new sphere numbers.

    A pair of mobile spheres is owned by the lower number (`kernels/detection.py`), so
    where the renumbering swaps the two, the entry moves to the other sphere with its
    impulse negated (it acts on the partner). Pairs with a fixed sphere or a wall stay with
    their mobile sphere. fixed: (n_spheres,) bool in the new numbering. Returns the entries
    kept."""
    c = contacts
    S = sphere_new_of_old.shape[0]
    start = c.prev_sphere_start.numpy().astype(np.int64)
    count = c.prev_sphere_count.numpy().astype(np.int64)
    partner_all = c.prev_partner.numpy()
    P_all = c.prev_P_world.numpy()
    rolling = c.prev_M_world.shape[0] > 0
    M_all = c.prev_M_world.numpy() if rolling else None
    total = int(count.sum())
    new_of_old = sphere_new_of_old.astype(np.int32)
    scan = np.concatenate(([0], np.cumsum(count)[:-1]))
    # the entries of each sphere's run, in sphere order (contiguous from 0 unless truncated)
    take = slice(0, total) if np.array_equal(start, scan) else np.repeat(start - scan, count) + np.arange(total)
    owner = np.repeat(new_of_old, count)
    p = partner_all[take]
    sphere = (p >= 0) & (p < S)
    partner = p.copy()
    partner[sphere] = new_of_old[p[sphere]]
    swap = sphere.copy()
    swap[sphere] = (partner[sphere] < owner[sphere]) & ~fixed[partner[sphere]]
    lower = partner[swap]
    partner[swap] = owner[swap]
    owner[swap] = lower
    P = P_all[take].copy()
    P[swap] *= -1.0
    M = None
    if M_all is not None:
        M = M_all[take].copy()
        M[swap] *= -1.0
    keep = np.argsort(owner, kind="stable")
    new_count = np.bincount(owner, minlength=S).astype(np.int32)
    new_start = np.concatenate(([0], np.cumsum(new_count)[:-1])).astype(np.int32)
    out_partner = np.full_like(partner_all, -1)
    out_partner[:total] = partner[keep]
    out_P = np.zeros_like(P_all)
    out_P[:total] = P[keep]
    c.prev_partner.assign(out_partner)
    c.prev_P_world.assign(out_P)
    if rolling:
        out_M = np.zeros_like(M_all)
        out_M[:total] = M[keep]
        c.prev_M_world.assign(out_M)
    c.prev_sphere_count.assign(new_count)
    c.prev_sphere_start.assign(new_start)
    return total


def relabel_contacts(contacts, body_new_of_old: np.ndarray, sphere_new_of_old: np.ndarray, n_spheres: int):
    """The last step's contacts (what `Simulation.contact_arrays` returns) with new body
    and sphere numbers, each contact's sides and frame as they were (the per-sphere runs
    and body lists are rebuilt by the next step)."""
    c = contacts
    n = min(int(c.count.numpy()[0]), c.capacity)
    if n == 0:
        return
    for name, table in (("sphere_a", sphere_new_of_old), ("body_a", body_new_of_old)):
        a = getattr(c, name).numpy()
        a[:n] = table[a[:n]]
        getattr(c, name).assign(a)
    b = c.body_b.numpy()
    b[:n] = np.where(b[:n] >= 0, body_new_of_old[np.maximum(b[:n], 0)], b[:n])
    c.body_b.assign(b)
    p = c.partner.numpy()
    q = p[:n]
    p[:n] = np.where(q < n_spheres, sphere_new_of_old[np.clip(q, 0, n_spheres - 1)], q)
    c.partner.assign(p)


def inverse(order: np.ndarray) -> np.ndarray:
    """new_of_old from order (new -> old)."""
    inv = np.empty_like(order)
    inv[order] = np.arange(order.shape[0], dtype=order.dtype)
    return inv


def permute_state(state, order: np.ndarray):
    """Renumber the State's per-body arrays in place (same arrays: a graph keeps its pointers)."""
    for name in ("body_x", "body_q", "body_v", "body_w", "body_L"):
        a = getattr(state, name)
        a.assign(a.numpy()[order].copy())
