"""Reference solids that a clump of spheres (2D: disks) is measured against.

A target knows its exact mass properties per unit density, draws points uniformly by area
(2D: by length) on its surface, and gives the unsigned distance from points to that
surface. Analytic targets (capsule, ellipsoid, stadium) have exact distances; a mesh target
(a closed trimesh.Trimesh) uses trimesh's closest-point query; a polygon target is exact.
`grainwarp.fitting.shape_error` compares a clump with any of them.

Mass properties are (volume, centroid (3,), inertia tensor about the centroid (3, 3)) in
3D and (area, centroid (2,), J = int (p - c)(p - c)^T dA (2, 2)) in 2D, as in `Shape` and
`Shape2D`.
"""

from __future__ import annotations

import numpy as np


def _segment_distance(p, a, b):
    """Distance from points p (n, d) to the segment [a, b]."""
    ab = b - a
    t = np.clip(((p - a) @ ab) / max(ab @ ab, 1e-300), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


class Capsule:
    """Segment of length `span` along x, centred at the origin, swept by a ball of
    radius r: the solid that `shapes.rod` approximates (length span + 2 r tip to tip)."""

    dim = 3

    def __init__(self, span: float, radius: float):
        if not span >= 0 or not radius > 0:
            raise ValueError(f"capsule needs span >= 0 and radius > 0, got {span}, {radius}")
        self.s, self.r = float(span), float(radius)

    def mass_properties(self):
        s, r = self.s, self.r
        vc, vs = np.pi * r**2 * s, 4.0 / 3.0 * np.pi * r**3
        i_ax = vc * r**2 / 2 + 0.4 * vs * r**2
        # hemispheres: own 2/5 m r^2 about the flat face's centre, moved out to s/2 along x
        i_perp = vc * (r**2 / 4 + s**2 / 12) + 0.4 * vs * r**2 + vs * (s**2 / 4 + 3 * r * s / 8)
        return vc + vs, np.zeros(3), np.diag([i_ax, i_perp, i_perp])

    def sample_surface(self, n: int, rng: np.random.Generator):
        s, r = self.s, self.r
        a_cyl, a_sph = 2 * np.pi * r * s, 4 * np.pi * r**2
        n_cyl = int(round(n * a_cyl / (a_cyl + a_sph)))
        x = rng.uniform(-s / 2, s / 2, n_cyl)
        ph = rng.uniform(0, 2 * np.pi, n_cyl)
        cyl = np.stack([x, r * np.cos(ph), r * np.sin(ph)], 1)
        u = _unit_vectors(n - n_cyl, rng)
        caps = r * u + np.where(u[:, :1] >= 0, 0.5 * s, -0.5 * s) * np.array([1.0, 0, 0])
        return np.concatenate([cyl, caps])

    def distance(self, p):
        a, b = np.array([-self.s / 2, 0, 0]), np.array([self.s / 2, 0, 0])
        return np.abs(_segment_distance(np.asarray(p, float), a, b) - self.r)


class Ellipsoid:
    """Solid ellipsoid with semi-axes (a, b, c) along x, y, z, centred at the origin."""

    dim = 3

    def __init__(self, a: float, b: float, c: float):
        self.e = np.array([a, b, c], dtype=np.float64)
        if not np.all(self.e > 0):
            raise ValueError(f"ellipsoid semi-axes must be > 0, got {self.e}")

    def mass_properties(self):
        a, b, c = self.e
        v = 4.0 / 3.0 * np.pi * a * b * c
        return v, np.zeros(3), v / 5.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])

    def sample_surface(self, n: int, rng: np.random.Generator):
        """Uniform by area: map the unit sphere by diag(e) and accept each point with
        probability proportional to the map's area factor |diag(e)^-1 u| (its maximum
        is 1 / min(e))."""
        out = []
        while sum(len(o) for o in out) < n:
            u = _unit_vectors(2 * n, rng)
            g = np.linalg.norm(u / self.e, axis=1) * self.e.min()
            out.append((u * self.e)[rng.uniform(0, 1, len(u)) < g])
        return np.concatenate(out)[:n]

    def distance(self, p):
        """Exact distance to the surface: the closest point is x_i = e_i^2 y_i / (t + e_i^2)
        with t the largest root of sum (e_i y_i / (t + e_i^2))^2 = 1, found by bisection
        (float64, 200 halvings). Points on a symmetry plane are moved off it by 1e-12 of
        the size, where the root is still the limit of the nearby ones."""
        y = np.abs(np.asarray(p, dtype=np.float64))
        e = self.e
        y = np.maximum(y, 1e-12 * e.max())
        e2 = e**2
        lo = np.full(len(y), -e2.min())
        hi = e.max() * np.linalg.norm(y, axis=1) + e2.max()
        for _ in range(200):
            t = 0.5 * (lo + hi)
            f = np.sum((e * y / (t[:, None] + e2)) ** 2, 1) - 1.0
            lo = np.where(f > 0, t, lo)
            hi = np.where(f > 0, hi, t)
        t = 0.5 * (lo + hi)
        x = e2 * y / (t[:, None] + e2)
        return np.linalg.norm(y - x, axis=1)


class MeshTarget:
    """A closed triangle mesh (trimesh.Trimesh, watertight, outward faces)."""

    dim = 3

    def __init__(self, mesh):
        self.mesh = check_mesh(mesh)

    def mass_properties(self):
        m = self.mesh
        return float(m.volume), np.array(m.center_mass, dtype=np.float64), np.array(m.moment_inertia, dtype=np.float64)

    def sample_surface(self, n: int, rng: np.random.Generator):
        import trimesh

        pts, _ = trimesh.sample.sample_surface(self.mesh, n, seed=rng)
        return np.asarray(pts, dtype=np.float64)

    def distance(self, p):
        import trimesh

        return np.asarray(trimesh.proximity.closest_point(self.mesh, np.asarray(p, np.float64))[1], dtype=np.float64)


class Stadium:
    """Planar segment of length `span` along x swept by a disk of radius r: the shape
    that `shapes2d.rod_2d` approximates."""

    dim = 2

    def __init__(self, span: float, radius: float):
        if not span >= 0 or not radius > 0:
            raise ValueError(f"stadium needs span >= 0 and radius > 0, got {span}, {radius}")
        self.s, self.r = float(span), float(radius)

    def mass_properties(self):
        s, r = self.s, self.r
        jxx = 2 * r * s**3 / 12 + np.pi * r**2 * s**2 / 4 + 4 * s * r**3 / 3 + np.pi * r**4 / 4
        jyy = s * (2 * r) ** 3 / 12 + np.pi * r**4 / 4
        return 2 * r * s + np.pi * r**2, np.zeros(2), np.diag([jxx, jyy])

    def sample_surface(self, n: int, rng: np.random.Generator):
        s, r = self.s, self.r
        n_lin = int(round(n * 2 * s / (2 * s + 2 * np.pi * r)))
        x = rng.uniform(-s / 2, s / 2, n_lin)
        lines = np.stack([x, np.where(rng.uniform(0, 1, n_lin) < 0.5, -r, r)], 1)
        ph = rng.uniform(0, 2 * np.pi, n - n_lin)
        arcs = np.stack([r * np.cos(ph) + np.where(np.cos(ph) >= 0, s / 2, -s / 2), r * np.sin(ph)], 1)
        return np.concatenate([lines, arcs])

    def distance(self, p):
        return np.abs(_segment_distance(np.asarray(p, float), np.array([-self.s / 2, 0]), np.array([self.s / 2, 0])) - self.r)


class PolygonTarget:
    """A simple polygon (vertices (k, 2) in order, either orientation)."""

    dim = 2

    def __init__(self, vertices):
        self.v = check_polygon(vertices)

    def mass_properties(self):
        return polygon_mass_properties(self.v)

    def sample_surface(self, n: int, rng: np.random.Generator):
        a, b = self.v, np.roll(self.v, -1, axis=0)
        length = np.linalg.norm(b - a, axis=1)
        s = rng.uniform(0, length.sum(), n)
        k = np.searchsorted(np.cumsum(length), s, side="right").clip(0, len(a) - 1)
        t = (s - (np.cumsum(length) - length)[k]) / length[k]
        return a[k] + t[:, None] * (b - a)[k]

    def distance(self, p):
        return polygon_distance(self.v, p)


def polygon_mass_properties(v):
    """Exact area, centroid and J of a simple polygon (counter-clockwise or not)."""
    v = np.asarray(v, dtype=np.float64)
    o = v.mean(0)
    x, y = (v - o).T
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    cr = x * y1 - x1 * y
    area = cr.sum() / 2
    cx = ((x + x1) * cr).sum() / (6 * area)
    cy = ((y + y1) * cr).sum() / (6 * area)
    jxx = ((x * x + x * x1 + x1 * x1) * cr).sum() / 12
    jyy = ((y * y + y * y1 + y1 * y1) * cr).sum() / 12
    jxy = ((x * y1 + 2 * x * y + 2 * x1 * y1 + x1 * y) * cr).sum() / 24
    sign = np.sign(area)
    area, jxx, jyy, jxy = abs(area), sign * jxx, sign * jyy, sign * jxy
    com = np.array([cx, cy])
    J = np.array([[jxx, jxy], [jxy, jyy]]) - area * np.outer(com, com)
    return float(area), com + o, J


def polygon_distance(v, p, chunk: int = 4096):
    """Distance from points p (n, 2) to the boundary of the polygon v (k, 2), exact."""
    p = np.asarray(p, dtype=np.float64)
    a, b = v, np.roll(v, -1, axis=0)
    ab = b - a
    ab2 = np.maximum((ab**2).sum(1), 1e-300)
    out = np.empty(len(p))
    for s in range(0, len(p), chunk):
        q = p[s:s + chunk, None, :]
        t = np.clip(((q - a) * ab).sum(2) / ab2, 0, 1)
        d2 = ((q - a - t[..., None] * ab) ** 2).sum(2)
        out[s:s + chunk] = np.sqrt(d2.min(1))
    return out


def _unit_vectors(n: int, rng: np.random.Generator):
    u = rng.normal(size=(n, 3))
    return u / np.linalg.norm(u, axis=1, keepdims=True)


# ---------------------------------------------------------------------------- input checks
def check_mesh(mesh):
    """The mesh if it can be filled with spheres: a non-empty, watertight trimesh.Trimesh
    with consistent winding and positive volume; a ValueError/TypeError otherwise."""
    try:
        import trimesh
    except ImportError as e:  # pragma: no cover
        raise ImportError("from_mesh needs trimesh (pip install trimesh)") from e
    if not isinstance(mesh, trimesh.Trimesh):
        raise TypeError(f"mesh must be a trimesh.Trimesh, got {type(mesh).__name__}")
    if len(mesh.faces) == 0:
        raise ValueError("mesh is empty (no faces)")
    if not np.all(np.isfinite(mesh.vertices)):
        raise ValueError("mesh vertices must be finite")
    if not mesh.is_watertight:
        raise ValueError("mesh must be watertight (closed, every edge shared by two faces) to be filled with spheres; "
                         "repair it first, e.g. trimesh.repair.fill_holes(mesh)")
    if not mesh.is_winding_consistent:
        raise ValueError("mesh faces must be wound consistently (trimesh.repair.fix_winding(mesh))")
    if not mesh.volume > 0:
        raise ValueError(f"mesh volume must be > 0 (faces wound outward), got {mesh.volume:.3g}; try mesh.invert()")
    return mesh


def check_polygon(vertices):
    """Vertices (k, 2), k >= 3, finite, of a simple polygon with non-zero area."""
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 2:
        raise ValueError(f"polygon vertices must have shape (k, 2), got {v.shape}")
    if np.allclose(v[0], v[-1]) and len(v) > 3:
        v = v[:-1]  # closed ring given: drop the repeated vertex
    if len(v) < 3:
        raise ValueError(f"a polygon needs at least 3 vertices, got {len(v)}")
    if not np.all(np.isfinite(v)):
        raise ValueError("polygon vertices must be finite")
    # simple: no two non-adjacent edges cross (O(k^2), fine for grain outlines)
    a, b = v, np.roll(v, -1, axis=0)
    k = len(v)

    def orient(p, q, r):
        return np.sign((q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0]))

    for i in range(k):
        j = np.arange(i + 2, k)
        if i == 0:
            j = j[j != k - 1]
        if len(j) == 0:
            continue
        o1 = orient(a[i], b[i], a[j]) * orient(a[i], b[i], b[j])
        o2 = orient(a[j], b[j], a[i][None]) * orient(a[j], b[j], b[i][None])
        if np.any((o1 < 0) & (o2 < 0)):
            raise ValueError(f"polygon must be simple: edge {i} crosses edge {int(j[(o1 < 0) & (o2 < 0)][0])}")
    x, y = v.T
    area = 0.5 * abs(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
    if not area > 1e-12 * np.ptp(v, axis=0).max() ** 2:
        raise ValueError(f"polygon area must be > 0, got {area:.3g}")
    return v
