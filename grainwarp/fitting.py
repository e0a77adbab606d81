"""Clumps fitted to solids, and how far a clump is from the solid it stands for.

Fitting (`from_mesh` for a closed trimesh.Trimesh, `from_polygon` in 2D) is a greedy cover
by maximal inscribed balls:

1. The solid's interior is sampled on a regular grid (about `n_samples` points; 3D: an
   exact parity test along z rays through the mesh; 2D: point in polygon), and the exact
   distance D(p) from each point to the surface is computed (trimesh's closest point on
   triangles; exact segment distances in 2D). The ball of radius D(p) about p is
   inscribed and touches the surface.
2. Candidates are the balls centred on the discrete medial axis: grid points where D
   cannot be climbed at a rate near 1 towards any neighbour (max over neighbours of
   (D(q) - D(p)) / |q - p| < RIDGE_SLOPE). Any inscribed ball lies inside a maximal one
   centred on the medial axis, so nothing is lost by this choice.
3. Greedy maximum coverage: take the candidate ball holding the most interior points not
   yet covered (lazy evaluation: gains only fall, so a stale gain is an upper bound),
   until `n_spheres` balls or a covered fraction `coverage` of the interior points. The
   overlap between balls is whatever covers the most new volume; `min_radius` (a
   fraction of the largest inscribed radius) keeps small balls out.

4. Each chosen centre is then polished off the grid: a pattern search over the 3^dim - 1
   neighbour directions with steps h/2 ... h/32 moves it by delta only where the exact
   inscribed radius grows by at least REFINE_SLOPE |delta|, which is true when moving onto
   the medial axis (slope near 1) and false along it (slope well below 1, so balls do not
   drift together). Radii stay exact distances: every ball stays inscribed.

The k-ball fit is the first k balls of any longer fit, so one greedy run gives the whole
curve of fit quality against sphere count (`fit_curve`).

`shape_error(centers, radii, target)` reports, against a target solid
(`grainwarp.targets`): the relative volume error of the union of the spheres, the
relative error of its inertia tensor (Frobenius norm, in the target's frame), the
centroid offset, and the surface distance between the clump's exposed surface and the
target's surface both ways (area-weighted mean and max), lengths divided by the target's
volume-equivalent diameter d_eq.
"""

from __future__ import annotations

import heapq
import time
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .shapes import Shape, _as_spheres, cluster_mass_properties, max_overlap, revolution_mass_properties
from .shapes2d import Shape2D, cluster_mass_properties_2d, max_overlap_2d, union_mass_properties_2d
from .targets import MeshTarget, PolygonTarget, check_mesh, check_polygon, polygon_distance, polygon_mass_properties
from .union import union_mass_properties

RIDGE_SLOPE = 0.8
REFINE_SLOPE = 0.7


# --------------------------------------------------------------------------- interior grids
def _grid(lo, hi, n_cells_target):
    """Cell-centred grid axes over the box [lo, hi] with about n_cells_target cells."""
    ext = hi - lo
    h = (np.prod(ext) / n_cells_target) ** (1.0 / len(ext))
    n = np.maximum(1, np.ceil(ext / h).astype(int))
    # an irrational shift keeps grid lines off mesh edges and vertices
    origin = lo + 0.5 * (ext - n * h) + h * (0.5 + 0.0123456789 * np.sqrt(np.arange(1, len(ext) + 1)))
    return [origin[k] + np.arange(n[k]) * h for k in range(len(ext))], h


def _inside_mesh(mesh, axes):
    """Boolean (nx, ny, nz): grid points inside the closed mesh, by the parity of the
    crossings of the z ray through each (x, y) column (exact off edges and vertices)."""
    xs, ys, zs = axes
    tri = np.asarray(mesh.triangles, dtype=np.float64)
    h = xs[1] - xs[0] if len(xs) > 1 else 1.0
    hy = ys[1] - ys[0] if len(ys) > 1 else 1.0
    i0 = np.ceil((tri[:, :, 0].min(1) - xs[0]) / h).astype(int).clip(0, len(xs))
    i1 = np.floor((tri[:, :, 0].max(1) - xs[0]) / h).astype(int).clip(-1, len(xs) - 1)
    j0 = np.ceil((tri[:, :, 1].min(1) - ys[0]) / hy).astype(int).clip(0, len(ys))
    j1 = np.floor((tri[:, :, 1].max(1) - ys[0]) / hy).astype(int).clip(-1, len(ys) - 1)
    ni, nj = np.maximum(i1 - i0 + 1, 0), np.maximum(j1 - j0 + 1, 0)
    cnt = ni * nj
    t = np.repeat(np.arange(len(tri)), cnt)
    loc = np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    ii = i0[t] + loc // np.maximum(nj[t], 1)
    jj = j0[t] + loc % np.maximum(nj[t], 1)
    px, py = xs[ii], ys[jj]
    a, b, c = tri[t, 0], tri[t, 1], tri[t, 2]
    det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
    ok = det != 0
    det = np.where(ok, det, 1.0)
    l1 = ((px - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (py - a[:, 1])) / det
    l2 = ((b[:, 0] - a[:, 0]) * (py - a[:, 1]) - (px - a[:, 0]) * (b[:, 1] - a[:, 1])) / det
    hit = ok & (l1 >= 0) & (l2 >= 0) & (l1 + l2 <= 1)
    z = (1 - l1 - l2) * a[:, 2] + l1 * b[:, 2] + l2 * c[:, 2]
    col = (ii * len(ys) + jj)[hit]
    z = z[hit]
    zlo, zspan = zs[0] - 1.0, (zs[-1] - zs[0]) + 2.0
    key = np.sort(col + 0.999 * (np.clip(z, zlo, zlo + zspan) - zlo) / zspan)
    gi, gj, gk = np.meshgrid(np.arange(len(xs)), np.arange(len(ys)), np.arange(len(zs)), indexing="ij")
    gcol = gi * len(ys) + gj
    below = np.searchsorted(key, gcol + 0.999 * (zs[gk] - zlo) / zspan) - np.searchsorted(key, gcol.astype(np.float64))
    return (below % 2) == 1


def _ridge(Dgrid, inside, h):
    """Grid points on the discrete medial axis (see the module docstring)."""
    dim = Dgrid.ndim
    pad = np.pad(np.where(inside, Dgrid, 0.0), 1)
    slope = np.full(Dgrid.shape, -np.inf)
    for off in np.ndindex(*(3,) * dim):
        e = np.array(off) - 1
        if not e.any():
            continue
        sl = tuple(slice(1 + e[k], 1 + e[k] + Dgrid.shape[k]) for k in range(dim))
        slope = np.maximum(slope, (pad[sl] - Dgrid) / (h * np.linalg.norm(e)))
    return inside & (slope < RIDGE_SLOPE)


@dataclass
class _Interior:
    points: np.ndarray  # (N, dim) interior grid points
    dist: np.ndarray  # (N,) exact distance to the surface (at least at the candidates)
    candidates: np.ndarray  # (C,) indices into points: medial-axis balls
    h: float  # grid pitch


def _mesh_interior(mesh, n_samples):
    """Interior grid points of the mesh; the medial axis found on the Euclidean distance
    transform of the grid (distance to the nearest outside grid point, within a pitch of
    the distance to the surface), then the exact distance to the mesh computed for the
    candidate centres only (the coverage needs points, not distances)."""
    import trimesh
    from scipy.ndimage import distance_transform_edt

    lo, hi = mesh.bounds
    axes, h = _grid(np.asarray(lo, float), np.asarray(hi, float), n_samples / max(mesh.volume / np.prod(hi - lo), 1e-3))
    inside = _inside_mesh(mesh, axes)
    if inside.sum() < 8:
        raise ValueError("mesh interior holds fewer than 8 grid points; raise n_samples")
    G = np.stack(np.meshgrid(*axes, indexing="ij"), -1)
    pts = G[inside]
    edt = distance_transform_edt(np.pad(inside, 1), sampling=h)[(slice(1, -1),) * 3]
    cand = np.flatnonzero(_ridge(edt, inside, h)[inside])
    D = np.full(len(pts), np.nan)
    D[cand] = trimesh.proximity.closest_point(mesh, pts[cand])[1]
    return _Interior(pts, D, cand, h)


def _mesh_distance(mesh):
    import trimesh

    return lambda p: np.asarray(trimesh.proximity.closest_point(mesh, p)[1], dtype=np.float64)


def _polygon_interior(v, n_samples):
    from matplotlib.path import Path

    lo, hi = v.min(0), v.max(0)
    axes, h = _grid(lo, hi, n_samples / max(polygon_mass_properties(v)[0] / np.prod(hi - lo), 1e-3))
    G = np.stack(np.meshgrid(*axes, indexing="ij"), -1)
    inside = Path(v).contains_points(G.reshape(-1, 2)).reshape(G.shape[:2])
    if inside.sum() < 4:
        raise ValueError("polygon interior holds fewer than 4 grid points; raise n_samples")
    pts = G[inside]
    D = np.zeros(inside.shape)
    D[inside] = polygon_distance(v, pts)
    ridge = _ridge(D, inside, h)
    return _Interior(pts, D[inside], np.flatnonzero(ridge[inside]), h)


def _greedy_cover(interior: _Interior, n_max, coverage, min_radius):
    """Indices (into interior.points) of the chosen ball centres, in order, and the
    covered fraction after each."""
    P, D, cand = interior.points, interior.dist, interior.candidates
    cand = cand[D[cand] >= min_radius * D[cand].max()]
    tree = cKDTree(P)
    gains = tree.query_ball_point(P[cand], D[cand], return_length=True)
    heap = [(-int(g), int(c)) for g, c in zip(gains, cand)]
    heapq.heapify(heap)
    covered = np.zeros(len(P), dtype=bool)
    chosen, frac = [], []
    while heap and len(chosen) < n_max and (not frac or frac[-1] < coverage):
        while True:
            _, c = heapq.heappop(heap)
            idx = np.asarray(tree.query_ball_point(P[c], D[c]), dtype=np.int64)
            g = int((~covered[idx]).sum())
            if not heap or g >= -heap[0][0]:
                break
            heapq.heappush(heap, (-g, c))
        if g == 0:
            break
        covered[idx] = True
        chosen.append(c)
        frac.append(covered.mean())
    return np.array(chosen, dtype=np.int64), np.array(frac)


def _refine(centers, radii, dist_fn, h, levels: int = 5):
    """Polish ball centres off the grid (step 4 of the module docstring)."""
    c, r = centers.copy(), radii.copy()
    dim = c.shape[1]
    dirs = np.array([np.array(o) - 1 for o in np.ndindex(*(3,) * dim) if any(v != 1 for v in o)], dtype=np.float64)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    for lev in range(1, levels + 1):
        step = h / 2**lev
        for _ in range(2):
            trial = (c[:, None, :] + step * dirs[None]).reshape(-1, dim)
            d = dist_fn(trial).reshape(len(c), len(dirs))
            k = np.argmax(d, axis=1)
            best = d[np.arange(len(c)), k]
            ok = (best >= r + REFINE_SLOPE * step) & (step < r)
            if not ok.any():
                break
            c[ok] += step * dirs[k[ok]]
            r[ok] = best[ok]
    return c, r


# ------------------------------------------------------------------------------ reports
@dataclass
class FitReport:
    """How well a clump stands for its solid. Errors are relative (volume, inertia) or in
    units of the solid's volume- (2D: area-) equivalent diameter d_eq (distances)."""

    n_spheres: int
    volume_error: float  # (V_clump - V) / V, union counted once (2D: area)
    inertia_error: float  # |J_clump - J|_F / |J|_F about each centroid, target frame (2D: second moment)
    centroid_error: float  # |c_clump - c| / d_eq
    surface_mean: float  # area-weighted mean distance between the two surfaces, both ways, / d_eq
    surface_max: float  # largest distance either way (a sampled Hausdorff distance), / d_eq
    d_eq: float
    coverage: float | None = None  # interior grid fraction the clump covers (fits only)
    seconds: float | None = None  # fitting time (fits only)

    def row(self):
        return {k: v for k, v in self.__dict__.items()}


def clump_mass_properties(centers, radii):
    """Mass properties (unit density) of a union of spheres: cluster sums when none
    overlap, the solid of revolution when all centres lie on the x axis, otherwise the
    ray-integrated union (`grainwarp.union`)."""
    c, r = _as_spheres(centers, radii)
    if max_overlap(c, r) <= 1e-9 * r.min():
        return cluster_mass_properties(c, r)
    if np.allclose(c[:, 1:], 0.0, atol=1e-12 * np.abs(c).max() + 1e-300):
        return revolution_mass_properties(c[:, 0], r)
    return union_mass_properties(c, r)[:3]


def clump_mass_properties_2d(centers, radii):
    if max_overlap_2d(centers, radii) <= 0:
        return cluster_mass_properties_2d(centers, radii)
    return union_mass_properties_2d(centers, radii)


def _fibonacci(n):
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    ph = np.pi * (1 + 5**0.5) * k
    s = np.sqrt(1 - z**2)
    return np.stack([s * np.cos(ph), s * np.sin(ph), z], 1)


def clump_surface(centers, radii, n: int):
    """Points on the exposed surface of a union of spheres (3D) or disks (2D), about n in
    all at a uniform area (length) density, with their weights."""
    c, r = np.asarray(centers, float), np.asarray(radii, float)
    dim = c.shape[1]
    share = r ** (dim - 1) / np.sum(r ** (dim - 1))
    pts, w = [], []
    for ci, ri, si in zip(c, r, share):
        m = max(8, int(round(n * si)))
        if dim == 3:
            u = _fibonacci(m)
        else:
            ph = (np.arange(m) + 0.5) * 2 * np.pi / m
            u = np.stack([np.cos(ph), np.sin(ph)], 1)
        pts.append(ci + ri * u)
        w.append(np.full(m, (4 * np.pi * ri**2 if dim == 3 else 2 * np.pi * ri) / m))
    p, w = np.concatenate(pts), np.concatenate(w)
    exposed = np.ones(len(p), dtype=bool)
    for ci, ri in zip(c, r):
        exposed &= np.linalg.norm(p - ci, axis=1) >= ri * (1 - 1e-9)
    return p[exposed], w[exposed]


def _distance_to_union(p, c, r, surf):
    """Distance from points to the surface of the union of balls: exact outside the union
    (min_i |p - c_i| - r_i), the nearest exposed surface sample inside it."""
    s = np.min(np.linalg.norm(p[:, None, :] - c[None], axis=2) - r[None], axis=1)
    out = np.abs(s)
    inner = s < -1e-9 * r.max()  # on a sphere (a rod's tip) counts as on the surface
    if inner.any():
        out[inner] = cKDTree(surf).query(p[inner])[0]
    return out


def shape_error(centers, radii, target, n_surface: int = 20000, seed: int = 0, mass=None) -> FitReport:
    """A FitReport of the union of spheres (disks) against `target` (see the module
    docstring). `mass` may pass the clump's (volume, centroid, inertia) if known."""
    dim = target.dim
    c, r = _as_spheres(centers, radii, dim=dim)
    rng = np.random.default_rng(seed)
    vt, ct, jt = target.mass_properties()
    if mass is None:
        mass = clump_mass_properties(c, r) if dim == 3 else clump_mass_properties_2d(c, r)
    vc, cc, jc = mass
    d_eq = (6 * vt / np.pi) ** (1 / 3) if dim == 3 else np.sqrt(4 * vt / np.pi)
    surf, w = clump_surface(c, r, n_surface)
    d_ct = target.distance(surf)  # clump surface -> target
    tp = target.sample_surface(n_surface, rng)
    d_tc = np.concatenate([_distance_to_union(tp[s:s + 2048], c, r, surf) for s in range(0, len(tp), 2048)])
    mean = 0.5 * (np.sum(w * d_ct) / np.sum(w) + d_tc.mean())
    return FitReport(
        n_spheres=len(r),
        volume_error=float((vc - vt) / vt),
        inertia_error=float(np.linalg.norm(jc - jt) / np.linalg.norm(jt)),
        centroid_error=float(np.linalg.norm(np.asarray(cc) - ct) / d_eq),
        surface_mean=float(mean / d_eq),
        surface_max=float(max(d_ct.max(), d_tc.max()) / d_eq),
        d_eq=float(d_eq),
    )


# ------------------------------------------------------------------------------ fitting
def _check_fit_args(n_spheres, coverage, min_radius, n_samples, mass, choices):
    if n_spheres is not None and (int(n_spheres) != n_spheres or n_spheres < 1):
        raise ValueError(f"n_spheres must be an integer >= 1, got {n_spheres}")
    if coverage is not None and not 0 < coverage <= 1:
        raise ValueError(f"coverage must be in (0, 1], got {coverage}")
    if not 0 <= min_radius < 1:
        raise ValueError(f"min_radius must be in [0, 1) (a fraction of the largest inscribed radius), got {min_radius}")
    if int(n_samples) != n_samples or n_samples < 100:
        raise ValueError(f"n_samples must be an integer >= 100, got {n_samples}")
    if mass not in choices:
        raise ValueError(f"mass must be one of {choices}, got {mass!r}")
    if n_spheres is None and coverage is None:
        coverage = 0.95
    return (10**9 if n_spheres is None else int(n_spheres)), (1.0 if coverage is None else float(coverage))


def _long_axis(J):
    w, R = np.linalg.eigh(0.5 * (J + J.T))
    return R[:, int(np.argmin(w))] if len(w) == 3 else R[:, int(np.argmax(w))]


def _fit(interior, dist_fn, target, n_max, cov, min_radius, mass, report, t0, build, n_surface=20000):
    """Greedy cover, polish, mass properties and report: the common part of from_mesh
    and from_polygon. build(centers, radii, (volume, centroid, inertia), axis) -> shape."""
    chosen, frac = _greedy_cover(interior, n_max, cov, min_radius)
    centers, radii = _refine(interior.points[chosen], interior.dist[chosen], dist_fn, interior.h)
    seconds = time.perf_counter() - t0
    props = clump_mass_properties(centers, radii) if target.dim == 3 else clump_mass_properties_2d(centers, radii)
    given = props if mass == "clump" else target.mass_properties()
    shape = build(centers, radii, given, _long_axis(given[2]))
    shape.mass_method = f"{mass} (fitted clump)"
    shape.fit_report = None
    if report:
        rep = shape_error(centers, radii, target, n_surface=n_surface, mass=props)
        rep.coverage, rep.seconds = float(frac[-1]), seconds
        shape.fit_report = rep
    return shape


def from_mesh(mesh, n_spheres: int | None = None, coverage: float | None = None, min_radius: float = 0.0,
              n_samples: int = 30000, mass: str = "mesh", report: bool = True, name: str = "mesh-clump",
              n_surface: int = 20000) -> Shape:
    """A clump of overlapping spheres inscribed in a closed trimesh.Trimesh by greedy
    maximal-ball cover (module docstring). Stops at n_spheres balls or once a fraction
    `coverage` of the interior is covered (0.95 when neither is given).

    mass="mesh" (default) gives the grain the mesh's own volume, centroid and inertia
    (the clump is the contact geometry only); mass="clump" uses the union of the spheres.
    The Shape carries `fit_report` (a FitReport against the mesh, from n_surface points on
    each surface) unless report=False."""
    n_max, cov = _check_fit_args(n_spheres, coverage, min_radius, n_samples, mass, ("mesh", "clump"))
    check_mesh(mesh)
    t0 = time.perf_counter()
    return _fit(_mesh_interior(mesh, n_samples), _mesh_distance(mesh), MeshTarget(mesh), n_max, cov, min_radius,
                mass, report, t0, lambda c, r, g, ax: Shape(c, r, volume=g[0], centroid=g[1], inertia=g[2], name=name,
                                                            axis=ax), n_surface)


def from_polygon(vertices, n_disks: int | None = None, coverage: float | None = None, min_radius: float = 0.0,
                 n_samples: int = 20000, mass: str = "polygon", report: bool = True, name: str = "polygon-clump",
                 n_surface: int = 20000) -> Shape2D:
    """The 2D twin of `from_mesh`: a cluster of overlapping disks inscribed in a simple
    polygon (vertices (k, 2)). mass="polygon" (default) uses the polygon's exact area,
    centroid and second moment; mass="clump" the union of the disks."""
    n_max, cov = _check_fit_args(n_disks, coverage, min_radius, n_samples, mass, ("polygon", "clump"))
    v = check_polygon(vertices)
    t0 = time.perf_counter()
    return _fit(_polygon_interior(v, n_samples), lambda p: polygon_distance(v, p), PolygonTarget(v), n_max, cov,
                min_radius, mass, report, t0,
                lambda c, r, g, ax: Shape2D(c, r, area=g[0], centroid=g[1], second_moment=g[2], name=name, axis=ax),
                n_surface)


def fit_curve(solid, counts, n_samples: int = 30000, min_radius: float = 0.0, n_surface: int = 20000):
    """FitReports of the greedy fit to `solid` (a trimesh.Trimesh, or polygon vertices
    (k, 2)) at each sphere count in `counts`, from one greedy run (the k-ball fit is a
    prefix of the longer ones). Stops early where the cover is complete."""
    counts = sorted(int(k) for k in counts)
    if not counts or counts[0] < 1:
        raise ValueError("counts must be sphere counts >= 1")
    if isinstance(solid, (np.ndarray, list, tuple)):
        v = check_polygon(solid)
        interior, target = _polygon_interior(v, n_samples), PolygonTarget(v)
        dist_fn = lambda p: polygon_distance(v, p)  # noqa: E731
    else:
        check_mesh(solid)
        interior, target = _mesh_interior(solid, n_samples), MeshTarget(solid)
        dist_fn = _mesh_distance(solid)
    chosen, frac = _greedy_cover(interior, counts[-1], 1.0, min_radius)
    centers, radii = _refine(interior.points[chosen], interior.dist[chosen], dist_fn, interior.h)
    out = []
    for k in counts:
        if k > len(chosen):
            break
        rep = shape_error(centers[:k], radii[:k], target, n_surface=n_surface)
        rep.coverage = float(frac[k - 1])
        out.append(rep)
    return out
