"""Grain shapes: templates of spheres at body-frame offsets, with their mass properties.

A `Shape` is geometry only: sphere centres and radii in the shape's own frame, plus the
mass properties of the solid per unit density (volume, centroid, inertia tensor about the
centroid). `ModelBuilder.add_shape(shape, density)` turns it into a template stored in its
principal frame.

Mass properties:
- separate or touching spheres (a *cluster*): sums over spheres with the parallel-axis
  term (exact when no two spheres overlap);
- overlapping spheres in general: the union, by exact-along-rays integration with an
  angular quadrature (`grainwarp.union`, with an error estimate);
- collinear overlapping spheres (`rod`): the union is a solid of revolution whose radius
  profile rho(x) = max_i sqrt(r_i^2 - (x - x_i)^2) is integrated with Gauss-Legendre
  quadrature on each piece between breakpoints: volume = int pi rho^2, I_axis =
  int pi rho^4 / 2, I_perp = int (pi rho^4 / 4 + pi rho^2 x^2). The union is counted once;
- any shape may carry properties computed elsewhere (`Shape(..., volume=, centroid=,
  inertia=)`), which the builder then uses as given.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .checks import InputError, real


def _as_spheres(centers, radii, dim: int = 3, part: str = "sphere"):
    """Validated float64 copies of sphere (2D: disk) centres (k, dim) and radii (k,):
    complex, strings, NaN and inf refused by name."""
    from . import checks

    c = checks.points("centers", centers)
    r = checks.points("radii", radii)
    if c.ndim == 1:
        c = c.reshape(1, -1)
    if r.ndim == 0:
        r = np.full(len(c), float(r))
    if c.ndim != 2 or c.shape[1] != dim:
        raise ValueError(f"centers must have shape (k, {dim}) for a {dim}D shape, got {c.shape}")
    if len(c) == 0:
        raise ValueError(f"a shape needs at least one {part} (centers is empty)")
    if r.shape != (len(c),):
        raise ValueError(f"radii must have shape ({len(c)},) to match centers, got {r.shape}")
    if np.any(r <= 0):
        raise ValueError(f"radii must be > 0, got min {r.min()}")
    return c, r


def cluster_mass_properties(centers, radii):
    """Volume, centroid and inertia tensor (unit density) of separate spheres: sums with
    the parallel-axis term. Exact only when no two spheres overlap."""
    c, r = _as_spheres(centers, radii)
    v = 4.0 / 3.0 * np.pi * r**3
    vol = v.sum()
    com = (v[:, None] * c).sum(0) / vol
    J = np.zeros((3, 3))
    for vi, ri, ci in zip(v, r, c):
        d = ci - com
        J += 0.4 * vi * ri**2 * np.eye(3) + vi * (d @ d * np.eye(3) - np.outer(d, d))
    return vol, com, J


MAX_SPHERES = 100_000  # spheres in one shape: refused above
WARN_SPHERES = 2_000  # warned above: a grain of N spheres costs about what N one-sphere grains cost
MAX_UNION_SPHERES = 5_000  # overlapping spheres whose union's mass properties are computed here


def check_sphere_count(n: int, part: str = "spheres"):
    """Refuse a shape of more than MAX_SPHERES spheres, warn above WARN_SPHERES."""
    if n > MAX_SPHERES:
        raise InputError(f"a shape of {n} {part}: at most {MAX_SPHERES} per shape (each {part[:-1]} is a contact "
                         "body: a grain of N of them costs what N grains cost)")
    if n > WARN_SPHERES:
        import warnings

        warnings.warn(f"a shape of {n} {part}: a grain of N {part} costs about what N one-{part[:-1]} grains cost "
                      "in detection and in the solve", RuntimeWarning, stacklevel=4)


def max_overlap(centers, radii) -> float:
    """Largest overlap depth r_i + r_j - |c_i - c_j| over sphere pairs (<= 0: none; -inf
    when no two spheres touch). A k-d tree finds the touching pairs: O(N log N)."""
    from scipy.spatial import cKDTree

    c, r = _as_spheres(centers, radii)
    if len(c) < 2:
        return -np.inf
    pairs = cKDTree(c).query_pairs(2.0 * float(r.max()), output_type="ndarray")
    if not len(pairs):
        return -np.inf
    i, j = pairs[:, 0], pairs[:, 1]
    return float(np.max(r[i] + r[j] - np.linalg.norm(c[i] - c[j], axis=1)))


def _profile_envelope(x: np.ndarray, r: np.ndarray):
    """The pieces of the union's profile rho(s)^2 = max_i r_i^2 - (s - x_i)^2 along x, as
    (a, b, k): on [a_j, b_j] the profile is sphere k_j's. All the parabolas share the
    -s^2 term, so their upper envelope is that of the lines 2 x_i s + r_i^2 - x_i^2: a
    convex-hull pass over the spheres sorted by x, O(N log N) (all pairs' crossings: O(N^2))."""
    order = np.lexsort((-r, x))  # by x; of equal centres the largest radius first
    xs, rs = x[order], r[order]
    keep = np.concatenate([[True], np.diff(xs) > 0])
    xs, rs, idx = xs[keep], rs[keep], order[keep]
    m, c = 2.0 * xs, rs**2 - xs**2
    hull: list[int] = []

    def cross(a, b):  # s where lines a and b meet (slopes increasing)
        return (c[a] - c[b]) / (m[b] - m[a])

    for k in range(len(xs)):
        while len(hull) >= 2 and cross(hull[-2], k) <= cross(hull[-2], hull[-1]):
            hull.pop()
        hull.append(k)
    h = np.asarray(hull)
    meet = np.array([cross(a, b) for a, b in zip(h[:-1], h[1:])])
    lo = np.concatenate([[-np.inf], meet])
    hi = np.concatenate([meet, [np.inf]])
    a = np.maximum(lo, xs[h] - rs[h])  # where the piece's sphere has material
    b = np.minimum(hi, xs[h] + rs[h])
    ok = b > a
    return a[ok], b[ok], idx[h[ok]]


def revolution_mass_properties(x, radii, n_gauss: int = 16):
    """Exact-to-quadrature mass properties of the union of spheres centred on the x axis.

    The profile is one sphere cap between consecutive breakpoints (`_profile_envelope`:
    O(N log N) in the number of spheres), so Gauss-Legendre with `n_gauss` points per
    piece integrates rho^2 and rho^4 (polynomials in x of degree 2 and 4) exactly. Returns
    (volume, centroid, inertia tensor) for unit density.
    """
    x = np.asarray(x, dtype=np.float64)
    r = np.asarray(radii, dtype=np.float64)
    a, b, k = _profile_envelope(x, r)
    gx, gw = np.polynomial.legendre.leggauss(n_gauss)
    s = 0.5 * (b - a)[:, None] * gx[None] + 0.5 * (a + b)[:, None]  # (pieces, n_gauss)
    w = 0.5 * (b - a)[:, None] * gw[None]
    rho2 = np.clip(r[k, None] ** 2 - (s - x[k, None]) ** 2, 0, None)
    vol = np.sum(w * np.pi * rho2)
    m1 = np.sum(w * np.pi * rho2 * s)
    i_ax = np.sum(w * np.pi * rho2**2 / 2)
    i_perp = np.sum(w * (np.pi * rho2**2 / 4 + np.pi * rho2 * s**2))
    xc = m1 / vol
    i_perp -= vol * xc**2
    return vol, np.array([xc, 0.0, 0.0]), np.diag([i_ax, i_perp, i_perp])


@dataclass
class Shape:
    """A grain shape: spheres (centres (k, 3) in the shape frame, radii (k,), length units)
    and mass properties per unit density. Leave volume/centroid/inertia as None to get the
    cluster sums (separate spheres) or the union's properties (overlapping spheres); give
    all three to use properties computed elsewhere."""

    centers: np.ndarray
    radii: np.ndarray
    volume: float | None = None
    centroid: np.ndarray | None = None
    inertia: np.ndarray | None = None
    name: str = "shape"
    axis: np.ndarray | None = field(default=None)  # shape-frame long axis, for orientation statistics

    def __post_init__(self):
        self.centers, self.radii = _as_spheres(self.centers, self.radii)
        check_sphere_count(len(self.radii))
        given = [self.volume is not None, self.centroid is not None, self.inertia is not None]
        if any(given) and not all(given):
            raise ValueError("give all of volume, centroid and inertia, or none of them")
        if not any(given):
            if max_overlap(self.centers, self.radii) > 1e-9 * self.radii.min():
                if len(self.radii) > MAX_UNION_SPHERES:
                    raise InputError(f"{len(self.radii)} overlapping spheres: the union's mass properties cost "
                                     f"O(N^2) above {MAX_UNION_SPHERES} spheres; give volume, centroid and inertia "
                                     "computed elsewhere (or use fewer spheres)")
                # overlapping spheres: the union, overlap counted once
                from .union import union_mass_properties

                self.volume, self.centroid, self.inertia, err = union_mass_properties(self.centers, self.radii)
                self.mass_method = f"union-rays (rel. error estimate {err:.1e})"
            else:
                self.volume, self.centroid, self.inertia = cluster_mass_properties(self.centers, self.radii)
                self.mass_method = "cluster-sum"
        else:
            self.mass_method = "given"
        self.volume = float(self.volume)
        self.centroid = np.asarray(self.centroid, dtype=np.float64).reshape(3)
        self.inertia = np.asarray(self.inertia, dtype=np.float64).reshape(3, 3)
        if not self.volume > 0:
            raise ValueError(f"volume must be > 0, got {self.volume}")
        ev = np.linalg.eigvalsh(0.5 * (self.inertia + self.inertia.T))
        if ev.min() <= 0:
            raise ValueError("inertia must be symmetric positive definite")

    @property
    def bounding_radius(self) -> float:
        return float(np.max(np.linalg.norm(self.centers - self.centroid, axis=1) + self.radii))

    def scaled(self, factor: float) -> "Shape":
        """The same shape made factor times larger (mass properties scaled exactly: volume
        f^3, centroid f, inertia per unit density f^5); the name gets "x{factor}"."""
        f = real("factor", factor, lo=0.0, lo_open=True)
        out = Shape(self.centers * f, self.radii * f, volume=self.volume * f ** 3, centroid=self.centroid * f,
                     inertia=self.inertia * f ** 5, name=f"{self.name}x{f:g}", axis=self.axis)
        out.mass_method = self.mass_method  # computed as the original was
        return out

    def principal_frame(self):
        """(moments (3,), R (3, 3)): inertia = R diag(moments) R^T, det R = +1. R maps
        principal-frame vectors to the shape frame; R = I when inertia is already diagonal."""
        J = 0.5 * (self.inertia + self.inertia.T)
        off = J - np.diag(np.diag(J))
        if np.abs(off).max() <= 1e-12 * np.abs(J).max():
            return np.diag(J).copy(), np.eye(3)
        w, R = np.linalg.eigh(J)
        if np.linalg.det(R) < 0:
            R[:, 2] *= -1
        return w, R


def sphere(radius: float) -> Shape:
    """A single sphere of the given radius."""
    if not np.isfinite(radius) or radius <= 0:
        raise ValueError(f"radius must be > 0, got {radius}")
    return Shape(np.zeros((1, 3)), np.array([float(radius)]), name="sphere", axis=np.array([1.0, 0, 0]))


def rod_positions(aspect_ratio: float, diameter: float, n: int | None = None, overlap: float | None = None,
                  part: str = "spheres") -> np.ndarray:
    """Centres along x of the equal spheres (disks) of a rod, tip to tip length
    aspect_ratio * diameter: n of them, or as many as an overlap in [0, 1) of a diameter
    between neighbours asks for (0.5 when neither is given). Shared by `rod` and
    `shapes2d.rod_2d`."""
    if not np.isfinite(diameter) or diameter <= 0:
        raise ValueError(f"diameter must be > 0, got {diameter}")
    if not np.isfinite(aspect_ratio) or aspect_ratio < 1:
        raise ValueError(f"aspect_ratio must be >= 1, got {aspect_ratio}")
    span = (aspect_ratio - 1.0) * diameter
    if n is not None and overlap is not None:
        raise ValueError(f"give n_{part} or overlap, not both")
    if n is None:
        ov = 0.5 if overlap is None else float(overlap)
        if not 0 <= ov < 1:
            raise ValueError(f"overlap must be in [0, 1), got {overlap}")
        n = int(np.ceil(span / (diameter * (1 - ov)) - 1e-9)) + 1
    if int(n) != n or n < 1:
        raise ValueError(f"n_{part} must be an integer >= 1, got {n}")
    n = int(n)
    if n == 1 and span > 0:
        raise ValueError(f"n_{part} must be >= 2 for aspect_ratio > 1")
    return np.linspace(-span / 2, span / 2, n) if n > 1 else np.zeros(1)


def rod(aspect_ratio: float, diameter: float, n_spheres: int | None = None, overlap: float | None = None) -> Shape:
    """A straight rod of equal spheres along the shape-frame x axis, tip to tip length
    aspect_ratio * diameter. Give either n_spheres (>= 2) or overlap in [0, 1) (the fraction
    of a diameter by which neighbours overlap; 0.5 when neither is given). Mass properties
    are those of the union of the spheres (solid of revolution, overlap counted once)."""
    xs = rod_positions(aspect_ratio, diameter, n_spheres, overlap)
    n_spheres = len(xs)
    r = np.full(n_spheres, diameter / 2)
    centers = np.stack([xs, np.zeros_like(xs), np.zeros_like(xs)], 1)
    vol, com, J = revolution_mass_properties(xs, r)
    return Shape(centers, r, volume=vol, centroid=com, inertia=J, name=f"rod{aspect_ratio:g}x{n_spheres}",
                 axis=np.array([1.0, 0, 0]))


def spheroid_positions(aspect_ratio: float, diameter: float, n: int):
    """Centres along x and radii of n balls inscribed in the prolate spheroid of semi-axes
    a = aspect_ratio * diameter / 2 (x) and b = diameter / 2, each touching it: centres
    evenly spaced on [-x_m, x_m], a ball at x0 with the inscribed radius
    b sqrt(1 - x0^2 / (a^2 - b^2)) (valid for |x0| <= (a^2 - b^2) / a, where the end ball
    has the tip's radius of curvature b^2 / a and touches the tip). x_m is the one that
    gives the union the largest volume (scan of 64 values, then 40 golden-section steps),
    so the clump is the best inscribed one of its kind. Shared by `spheroid` and
    `shapes2d.ellipse_2d` (which uses the same balls as disks)."""
    if not np.isfinite(diameter) or diameter <= 0:
        raise ValueError(f"diameter must be > 0, got {diameter}")
    if not np.isfinite(aspect_ratio) or aspect_ratio < 1:
        raise ValueError(f"aspect_ratio must be >= 1, got {aspect_ratio}")
    if int(n) != n or n < 1:
        raise ValueError(f"n_spheres must be an integer >= 1, got {n}")
    a, b = aspect_ratio * diameter / 2, diameter / 2
    if n == 1 or a == b:
        return np.zeros(1), np.array([b])
    c2 = a * a - b * b

    def balls(xm):
        x0 = np.linspace(-xm, xm, int(n))
        return x0, b * np.sqrt(np.clip(1 - x0**2 / c2, 0, None))

    def volume(xm):
        return revolution_mass_properties(*balls(xm), n_gauss=4)[0]

    grid = np.linspace(0, c2 / a, 65)[1:]
    k = int(np.argmax([volume(xm) for xm in grid]))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    g = (np.sqrt(5) - 1) / 2
    for _ in range(40):
        m1, m2 = hi - g * (hi - lo), lo + g * (hi - lo)
        if volume(m1) >= volume(m2):
            hi = m2
        else:
            lo = m1
    return balls(0.5 * (lo + hi))


def spheroid(aspect_ratio: float, diameter: float, n_spheres: int) -> Shape:
    """An ellipsoid-like clump: n_spheres balls along x inscribed in the prolate spheroid
    of length aspect_ratio * diameter and width diameter (`spheroid_positions`), with the
    union's mass properties (solid of revolution). The ends are rounder than the rod's, the
    middle thicker; shape error against the spheroid falls as spheres are added (see
    docs/shapes.md)."""
    xs, r = spheroid_positions(aspect_ratio, diameter, n_spheres)
    centers = np.stack([xs, np.zeros_like(xs), np.zeros_like(xs)], 1)
    vol, com, J = revolution_mass_properties(xs, r)
    return Shape(centers, r, volume=vol, centroid=com, inertia=J, name=f"spheroid{aspect_ratio:g}x{len(xs)}",
                 axis=np.array([1.0, 0, 0]))
