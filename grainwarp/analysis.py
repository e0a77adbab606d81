"""Answers from states: runout, deposit height, orientation statistics, contact networks."""

from __future__ import annotations

import numpy as np


def orientation_angles(axes: np.ndarray, plane=None) -> np.ndarray:
    """Angle theta in [0, pi) of each grain axis projected on a plane (default: the
    vertical x-z plane of the flow in 3D, the x-y plane itself for 2D axes (n, 2)),
    measured from the first axis of the plane. Grains whose axis is (nearly) normal to
    the plane carry no angle and are dropped."""
    a = np.asarray(axes, dtype=np.float64)
    if plane is None:
        plane = (0, 1) if a.shape[1] == 2 else (0, 2)
    u, v = a[:, plane[0]], a[:, plane[1]]
    keep = np.hypot(u, v) > 1e-6
    return np.mod(np.arctan2(v[keep], u[keep]), np.pi)


def fit_orientation(theta: np.ndarray) -> dict:
    """Fit P(theta) = (1/2pi)(1 + a cos 2(theta - theta*)) from second moments.

    With C = <cos 2 theta>, S = <sin 2 theta>: a = 2 sqrt(C^2 + S^2) and
    theta* = atan2(S, C) / 2 (moment estimates, exact for the model density). The
    standard error of a for n independent angles is about sqrt(2 / n). The model is a
    density only for a <= 1; the estimate runs up to 2 (all grains at one angle), and
    a > 1 says the distribution is more peaked than the model (common for 2D rods
    deposited flat)."""
    theta = np.asarray(theta, dtype=np.float64)
    if len(theta) == 0:
        return {"a": float("nan"), "theta_star": float("nan"), "n": 0, "a_stderr": float("nan")}
    C = float(np.mean(np.cos(2 * theta)))
    S = float(np.mean(np.sin(2 * theta)))
    return {
        "a": 2.0 * float(np.hypot(C, S)),
        "theta_star": float(np.mod(0.5 * np.arctan2(S, C), np.pi)),
        "n": int(len(theta)),
        "a_stderr": float(np.sqrt(2.0 / len(theta))),
    }


def orientation_in_plane(axes: np.ndarray, plane=None) -> dict:
    """The P(theta) fit of `fit_orientation` from the flow plane's block of the orientation
    tensor <u u> of the unit grain axes u, instead of the projected angles: each grain
    counts with its axis's squared length in the plane (u_x^2 + u_z^2 in 3D), so that a
    rod lying across the channel, whose projected angle is ill-defined, weighs nothing
    instead of voting for a random angle. With M = <u u>: C = M_xx - M_zz, S = 2 M_xz,
    a = 2 sqrt(C^2 + S^2) / (M_xx + M_zz), theta* = atan2(S, C) / 2. Also the axes' share
    out of the plane, out_of_plane = 1 - (M_xx + M_zz) (<u_y^2> in 3D: 1/3 for isotropic
    axes, 1 for rods all across the channel, 0 in 2D). Axes in the plane (2D) give
    fit_orientation's a and theta* exactly. a_stderr is sqrt(2 / n_eff), n_eff =
    (sum w)^2 / sum w^2 the weights' effective count."""
    u = np.asarray(axes, dtype=np.float64)
    if len(u) == 0:
        return {"a": float("nan"), "theta_star": float("nan"), "out_of_plane": float("nan"), "n": 0,
                "a_stderr": float("nan")}
    u = u / np.linalg.norm(u, axis=1, keepdims=True)
    if plane is None:
        plane = (0, 1) if u.shape[1] == 2 else (0, 2)
    x, z = u[:, plane[0]], u[:, plane[1]]
    w = x * x + z * z
    if w.sum() <= 0.0:
        return {"a": float("nan"), "theta_star": float("nan"), "out_of_plane": 1.0, "n": int(len(u)),
                "a_stderr": float("nan")}
    C, S = float(np.sum(x * x - z * z) / w.sum()), float(np.sum(2.0 * x * z) / w.sum())
    return {"a": 2.0 * float(np.hypot(C, S)), "theta_star": float(np.mod(0.5 * np.arctan2(S, C), np.pi)),
            "out_of_plane": float(1.0 - w.mean()), "n": int(len(u)),
            "a_stderr": float(np.sqrt(2.0 * np.sum(w * w)) / w.sum())}


STRIP_DIAMETERS = 20.0  # a wide channel's deposit is measured in strips this many mean diameters wide


def _front_1d(lo: np.ndarray, hi: np.ndarray, max_gap: float) -> float:
    """The end of the connected run of the intervals [lo, hi] merged from the smallest lo
    on, a gap wider than max_gap ending it."""
    order = np.argsort(lo, kind="stable")
    reach = np.maximum.accumulate(hi[order])
    cut = np.nonzero(lo[order][1:] - reach[:-1] > max_gap)[0]
    return float(reach[cut[0]]) if len(cut) else float(reach[-1])


def deposit_extent(sphere_x: np.ndarray, sphere_r: np.ndarray, max_gap: float | None = None,
                   strip: float | None = None) -> dict:
    """Extent of the deposit along the flow (x) and its height (the last coordinate: z in
    3D, y in 2D).

    front: end of the connected deposit. The x-intervals [x - r, x + r] of the spheres are
    merged from the smallest x on; a gap wider than max_gap (default: the mean sphere
    diameter) ends the deposit, so grains that rolled away alone do not count. A wide 3D
    channel is cut across (along y) into strips of width `strip` (default STRIP_DIAMETERS
    mean diameters; one strip where the spheres span less than two), each strip's front
    found so, and front is their median: over a channel hundreds of grains wide, the few
    grains that rolled away would fill every gap of the x-intervals of all the spheres.
    front_strips: each strip's front (one entry: a narrow channel's, or 2D); front_iqr: their
    interquartile range. beyond: (spheres,) bool, the spheres past their strip's front.
    front_max: the largest x + r of any sphere. height: the largest z + r. detached: the
    number of spheres beyond.
    """
    x = np.asarray(sphere_x, dtype=np.float64)
    r = np.asarray(sphere_r, dtype=np.float64)
    d = 2.0 * float(r.mean())
    if max_gap is None:
        max_gap = d
    lo, hi = x[:, 0] - r, x[:, 0] + r
    k = np.zeros(len(x), dtype=np.int64)
    n = 1
    if x.shape[1] == 3:
        width = STRIP_DIAMETERS * d if strip is None else float(strip)
        y0, y1 = float((x[:, 1] - r).min()), float((x[:, 1] + r).max())
        n = max(int((y1 - y0) / width), 1)
        if n > 1:
            k = np.clip(((x[:, 1] - y0) / ((y1 - y0) / n)).astype(np.int64), 0, n - 1)
    order = np.argsort(k, kind="stable")  # the strips' spheres in turn, each strip's in input order
    bounds = np.searchsorted(k[order], np.arange(n + 1))
    fronts = np.array([_front_1d(lo[order[i:j]], hi[order[i:j]], max_gap) if j > i else np.nan
                       for i, j in zip(bounds[:-1], bounds[1:])])
    beyond = lo > fronts[k]
    q1, q3 = np.nanpercentile(fronts, [25.0, 75.0])
    return {"front": float(np.nanmedian(fronts)), "front_max": float(hi.max()),
            "height": float((x[:, -1] + r).max()), "detached": int(beyond.sum()), "beyond": beyond,
            "front_strips": fronts, "front_iqr": float(q3 - q1)}


def surface_angle(sphere_x: np.ndarray, sphere_r: np.ndarray, lo: float = 0.2, hi: float = 0.8,
                  front: float | None = None) -> dict:
    """The slope of a deposit's free surface, for the angle of repose: its top (the
    highest sphere top in bins one mean diameter wide along x, from the smallest x to the
    front) fitted by a straight line between the fractions lo and hi of that length.
    Returns the angle (degrees, positive where the surface falls towards +x), the fitted
    slope, its standard error in degrees and the bins used. front: default the deposit's
    (`deposit_extent`)."""
    x = np.asarray(sphere_x, dtype=np.float64)
    r = np.asarray(sphere_r, dtype=np.float64)
    d = 2.0 * float(r.mean())
    x0 = float((x[:, 0] - r).min())
    x1 = deposit_extent(x, r)["front"] if front is None else float(front)
    n = max(int((x1 - x0) / d), 1)
    b = np.clip(((x[:, 0] - x0) / d).astype(np.int64), 0, n - 1)
    top = np.full(n, -np.inf)
    np.maximum.at(top, b, x[:, -1] + r)
    centre = x0 + (np.arange(n) + 0.5) * d
    sel = (centre >= x0 + lo * (x1 - x0)) & (centre <= x0 + hi * (x1 - x0)) & np.isfinite(top)
    if sel.sum() < 3:
        return {"angle": float("nan"), "slope": float("nan"), "angle_stderr": float("nan"), "bins": int(sel.sum())}
    (slope, c), cov = np.polyfit(centre[sel], top[sel], 1, cov=True)
    se = float(np.sqrt(cov[0, 0]))
    return {"angle": float(np.degrees(np.arctan(-slope))), "slope": float(slope),
            "angle_stderr": float(np.degrees(se / (1.0 + slope * slope))), "bins": int(sel.sum())}


def solid_fraction_field(model, state, lo, hi, cells, sub: int = 4) -> np.ndarray:
    """Solid fraction of the packing in each cell of a regular grid over [lo, hi] with
    `cells` cells per axis (dim entries each), overlaps between a grain's spheres (and
    between grains) counted once: `grainwarp.union.solid_fraction` on the world spheres
    of `state` (a State or the dict of State.numpy()). In 2D it is the area fraction of
    the disks. Porosity, for fluid coupling, is 1 minus it."""
    from .union import solid_fraction

    st = state if isinstance(state, dict) else state.numpy()
    sx = model.sphere_world(st["x"], st["q"])
    return solid_fraction(sx, model.sphere_radius.numpy().copy(), lo, hi, cells, sub)


# ---------------------------------------------------------------------- contact network
def _force_bearing(c: dict, tol: float) -> np.ndarray:
    pn = np.asarray(c["P"])[:, 0].astype(np.float64)
    return pn > tol * max(float(pn.max(initial=0.0)), 1e-300)


def _neighbours(c: dict, keep: np.ndarray, n_bodies: int):
    """Distinct grain-grain neighbour pairs (a, b), a < b, and each grain's count of
    distinct wall contacts (a wall is one neighbour however many spheres touch it)."""
    a, b = np.asarray(c["body_a"])[keep], np.asarray(c["body_b"])[keep]
    grain = b >= 0
    pairs = np.unique(np.stack([np.minimum(a[grain], b[grain]), np.maximum(a[grain], b[grain])], 1), axis=0)
    wall_id = np.asarray(c["partner"])[keep][~grain]
    walls = np.unique(np.stack([a[~grain], wall_id], 1), axis=0) if (~grain).any() else np.zeros((0, 2), int)
    wall_count = np.bincount(walls[:, 0], minlength=n_bodies) if len(walls) else np.zeros(n_bodies, int)
    return pairs.reshape(-1, 2), wall_count


def coordination(c: dict, n_bodies: int, dim: int, tol: float = 1e-6, min_neighbours: int = 2) -> dict:
    """Coordination numbers of the force-bearing network of one step's contacts
    (`Simulation.contact_arrays()`): neighbours are distinct grains (a pair of clumps
    touching at two points is one neighbour) and walls; contacts with P_n <= tol max P_n
    carry no force and do not count.

    z: 2 N_gg / N_grains (grain-grain neighbour pairs per grain, walls excluded);
    z_with_walls: (2 N_gg + N_gw) / N_grains. Rattlers are grains with fewer than
    min_neighbours neighbours (walls included), removed repeatedly (removing one lowers its
    neighbours' counts) until none is left: z_no_rattlers is 2 N_gg / N over the rest, and
    rattler_fraction the share of grains removed. The default, 2, is the frictional
    convention (a grain with one force-bearing neighbour is on no load path);
    min_neighbours = dim + 1 is the frictionless one (a settled frictional rod pile loses
    every grain to it: its mean coordination is below dim + 1)."""
    keep = _force_bearing(c, tol)
    pairs, wall_count = _neighbours(c, keep, n_bodies)
    deg = np.bincount(pairs.ravel(), minlength=n_bodies) + wall_count
    alive = np.ones(n_bodies, bool)
    live_pairs = pairs
    while True:
        low = alive & (deg < min_neighbours)
        if not low.any():
            break
        alive &= ~low
        gone = ~(alive[live_pairs[:, 0]] & alive[live_pairs[:, 1]]) if len(live_pairs) else np.zeros(0, bool)
        for side in (0, 1):  # the survivors of a removed pair lose that neighbour
            np.subtract.at(deg, live_pairs[gone, side], 1)
        live_pairs = live_pairs[~gone]
    n_alive = int(alive.sum())
    return {
        "z": 2.0 * len(pairs) / n_bodies,
        "z_with_walls": (2.0 * len(pairs) + float(wall_count.sum())) / n_bodies,
        "z_no_rattlers": 2.0 * len(live_pairs) / n_alive if n_alive else 0.0,
        "rattler_fraction": 1.0 - n_alive / n_bodies,
        "force_bearing_contacts": int(keep.sum()),
    }


def fabric(normals: np.ndarray) -> dict:
    """Fabric tensor F = <n n> of contact normals (dim x dim), its eigenvalues (largest
    first) and the anisotropy a of the second-order fit of the normals' density along the
    principal directions: E(n) = (1 + a cos 2 (theta - theta_c)) / 2pi in 2D gives
    a = 2 (l1 - l2); E(n) = (1 + a_ij n_i n_j) / 4pi in 3D gives a_ij = 15/2 (F - I/3),
    a = 15/2 (l1 - l3). Zero for isotropic normals; all normals along one axis: 2 (2D),
    7.5 (3D)."""
    n = np.asarray(normals, dtype=np.float64)
    d = n.shape[1]
    if len(n) == 0:
        return {"F": np.full((d, d), np.nan), "eigenvalues": np.full(d, np.nan), "anisotropy": float("nan")}
    return _fabric_of(n.T @ n / len(n))


def _fabric_of(F: np.ndarray) -> dict:
    d = F.shape[0]
    lam = np.sort(np.linalg.eigvalsh(F))[::-1]
    a = 2.0 * (lam[0] - lam[1]) if d == 2 else 7.5 * (lam[0] - lam[2])
    return {"F": F, "eigenvalues": lam, "anisotropy": float(a)}


def force_distribution(c: dict, dt: float, bins: int = 40, f_max: float = 5.0, tol: float = 1e-6) -> dict:
    """Normal forces f = P_n / dt of the force-bearing contacts: their mean, the histogram
    of P(f / <f>) on [0, f_max] (a density: it integrates to the share of forces below
    f_max <f>), and the share of contacts above the mean (the strong network)."""
    keep = _force_bearing(c, tol)
    f = np.asarray(c["P"])[keep, 0].astype(np.float64) / dt
    if len(f) == 0:
        return {"mean": 0.0, "edges": np.linspace(0, f_max, bins + 1), "density": np.zeros(bins), "strong": 0.0}
    x = f / f.mean()
    hist, edges = np.histogram(x, bins=bins, range=(0.0, f_max))
    return {"mean": float(f.mean()), "edges": edges, "density": hist / (len(x) * np.diff(edges)),
            "strong": float(np.mean(x > 1.0))}


def sliding_fraction(c: dict, rel: float = 1e-3, tol: float = 1e-6) -> float:
    """Share of the force-bearing contacts at the Coulomb limit: |P_T| >= (1 - rel) mu P_n."""
    keep = _force_bearing(c, tol)
    P = np.asarray(c["P"])[keep].astype(np.float64)
    if len(P) == 0:
        return 0.0
    mu = np.asarray(c["mu"])[keep].astype(np.float64)
    pt = np.linalg.norm(P[:, 1:], axis=1)
    return float(np.mean(pt >= (1.0 - rel) * mu * P[:, 0]))


def nematic(axes: np.ndarray) -> dict:
    """Nematic order tensor of grain axes u (unit, head and tail alike): Q = (d <u u> - I)
    / (d - 1), traceless, its eigenvalues (largest first) and the order parameter S, the
    largest: 1 when all axes are parallel, about 0 for random axes, 1/4 in 3D for axes
    random within one plane."""
    u = np.asarray(axes, dtype=np.float64)
    u = u / np.linalg.norm(u, axis=1, keepdims=True)
    d = u.shape[1]
    Q = (d * (u.T @ u) / len(u) - np.eye(d)) / (d - 1)
    lam = np.sort(np.linalg.eigvalsh(Q))[::-1]
    return {"Q": Q, "eigenvalues": lam, "S": float(lam[0])}


def free_view(contacts: dict, fixed: np.ndarray) -> dict:
    """One step's contacts as the free grains see them: a fixed grain (`fixed`, per body
    of the contacts' numbering) becomes a wall (one per fixed grain), and the free grains
    are numbered 0 .. n_free - 1 in their order."""
    fixed = np.asarray(fixed, bool)
    if not fixed.any():
        return contacts
    a, b = np.asarray(contacts["body_a"]), np.asarray(contacts["body_b"])
    fa, fb = fixed[a], (b >= 0) & fixed[np.maximum(b, 0)]
    new_id = np.cumsum(~fixed) - 1
    out = dict(contacts)
    na = np.where(fa, b, a)
    nb = np.where(fa | fb, -1, b)
    out["body_a"] = new_id[na]
    out["body_b"] = np.where(nb >= 0, new_id[np.maximum(nb, 0)], -1)
    big = np.int64(np.max(np.asarray(contacts["partner"]), initial=0)) + 1  # past every sphere and wall id
    out["partner"] = np.where(fa, big + a, np.where(fb, big + b, np.asarray(contacts["partner"])))
    return out


def network_measures(model, state: dict, contacts: dict, dt: float, scene: int | None = None) -> dict:
    """The per-frame contact-network and orientation measures of one state and the
    contacts of its last step: coordination (`coordination`), fabric of the grain-grain
    force-bearing normals, sliding fraction, mean normal force, nematic order of the
    grain axes and the P(theta) fit in the flow plane. scene: of an ensemble, with state
    = `sim.scene_state(scene)` and contacts = `sim.contact_arrays(scene=scene)` (body ids
    counted within the scene)."""
    dim = model.dim
    bodies = slice(None) if scene is None else model.scene_bodies(scene)
    fixed = model.body_fixed[bodies]  # glued grains count as walls (`free_view`)
    contacts = free_view(contacts, fixed)
    n = int((~fixed).sum())
    out = coordination(contacts, n, dim)
    keep = _force_bearing(contacts, 1e-6) & (np.asarray(contacts["body_b"]) >= 0)
    fab = fabric(np.asarray(contacts["normal"])[keep])
    ids = np.arange(model.n_bodies)[bodies][~fixed]
    axes = model.body_axes(np.asarray(state["q"])[~fixed], ids)
    nem = nematic(axes)
    fit = fit_orientation(orientation_angles(axes))
    out.update(fabric=fab["F"], fabric_anisotropy=fab["anisotropy"], sliding_fraction=sliding_fraction(contacts),
               mean_force=force_distribution(contacts, dt)["mean"], nematic_Q=nem["Q"], nematic_S=nem["S"],
               orientation_a=fit["a"], orientation_theta_star=fit["theta_star"])
    return out


def device_network_measures(sim, tol: float = 1e-6, rel: float = 1e-3, min_neighbours: int = 2, bins: int = 40,
                            f_max: float = 5.0) -> list:
    """`network_measures` of each scene of the last step, with the contacts reduced on the
    device (`kernels/network.py`): only a few numbers per body reach the host, so it
    serves large runs, whose contacts one would not copy every frame. One dict per scene
    (one for a single scene) with the keys of `network_measures`, plus force_density and
    force_edges (P(f / <f>), as `force_distribution`) and strong. The orientation measures
    come from the bodies' orientations on the host (O(bodies))."""
    import warp as wp

    from .kernels import network as kn

    m, c = sim.model, sim.contacts
    k, N, dev = m.n_scenes, m.n_bodies, m.device
    with wp.ScopedDevice(dev):
        pmax = wp.zeros(k, dtype=float)
        wp.launch(kn.scene_max_pn, c.capacity, [c.count, c.P, c.scene, pmax])
        ints = [wp.zeros(N, dtype=int) for _ in range(6)]
        sum_pn, fab = wp.zeros(N, dtype=wp.float64), wp.zeros(N, dtype=wp.mat33d)
        lists = [m.body_scene, c.body_start, c.body_count, c.body_list, c.body_a, c.body_b, c.partner]
        wp.launch(kn.body_network, N, [float(tol), float(rel), pmax, m.body_inv_mass, *lists, c.normal, c.P, c.mu,
                                       *ints, sum_pn, fab])
        n_grain, n_higher, n_wall, n_bearing, n_sliding, n_gg = ints
        alive = wp.array((~m.body_fixed).astype(np.int32), dtype=int)  # fixed grains: never in the network
        nxt = wp.zeros(N, dtype=int)
        alive_higher, changed = wp.zeros(N, dtype=int), wp.zeros(1, dtype=int)
        while True:  # each round removes every grain below min_neighbours at once
            changed.zero_()
            wp.launch(kn.rattler_round, N, [int(min_neighbours), float(tol), pmax, *lists, c.P, n_wall, alive, nxt,
                                            alive_higher, changed])
            if not changed.numpy()[0]:
                break
            alive, nxt = nxt, alive
        starts = m.scene_body_start[:-1]

        def per_scene(a):
            return np.add.reduceat(np.asarray(a), starts, axis=0)

        nb = per_scene(n_bearing.numpy())
        mean_pn = np.where(nb > 0, per_scene(sum_pn.numpy()) / np.maximum(nb, 1), 1.0)
        hist, strong = wp.zeros((k, int(bins)), dtype=int), wp.zeros(k, dtype=int)
        wp.launch(kn.force_histogram, c.capacity, [c.count, float(tol), float(f_max), pmax,
                  wp.array(mean_pn, dtype=wp.float64), c.P, c.scene, hist, strong])
        pairs, walls = per_scene(n_higher.numpy()), per_scene(n_wall.numpy())
        live = alive.numpy()
        live_pairs, n_alive = per_scene(alive_higher.numpy()), per_scene(live)
        sliding, gg, F = per_scene(n_sliding.numpy()), per_scene(n_gg.numpy()), per_scene(fab.numpy())
        hist, strong = hist.numpy(), strong.numpy()
    d = m.dim
    st = sim.state.numpy()
    edges = np.linspace(0.0, f_max, int(bins) + 1)
    out = []
    for s in range(k):
        ids = np.arange(m.n_bodies)[m.scene_bodies(s)]
        ids = ids[~m.body_fixed[ids]]  # the free grains
        n = max(len(ids), 1)
        fb = _fabric_of(F[s][:d, :d] / gg[s]) if gg[s] else fabric(np.zeros((0, d)))
        axes = m.body_axes(st["q"][ids], ids)
        nem, fit = nematic(axes), fit_orientation(orientation_angles(axes))
        out.append({
            "z": 2.0 * int(pairs[s]) / n, "z_with_walls": (2.0 * int(pairs[s]) + float(walls[s])) / n,
            "z_no_rattlers": 2.0 * int(live_pairs[s]) / int(n_alive[s]) if n_alive[s] else 0.0,
            "rattler_fraction": 1.0 - int(n_alive[s]) / n, "force_bearing_contacts": int(nb[s]),
            "fabric": fb["F"], "fabric_anisotropy": fb["anisotropy"],
            "sliding_fraction": float(sliding[s] / nb[s]) if nb[s] else 0.0,
            "mean_force": float(mean_pn[s] / sim.dt) if nb[s] else 0.0,
            "force_edges": edges, "force_density": hist[s] / (max(int(nb[s]), 1) * np.diff(edges)),
            "strong": float(strong[s] / nb[s]) if nb[s] else 0.0,
            "nematic_Q": nem["Q"], "nematic_S": nem["S"], "orientation_a": fit["a"],
            "orientation_theta_star": fit["theta_star"],
        })
    return out
