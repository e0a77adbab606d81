"""Planar grain shapes: disks and clusters of disks, with exact area-based mass properties.

A `Shape2D` is disk centres (k, 2) and radii (k,) in the shape's own frame, plus the mass
properties of the union of the disks per unit density (and unit depth): area, centroid
and the second-moment tensor J = int (p - c)(p - c)^T dA about the centroid, whose trace
is the polar moment. `ModelBuilder(dim=2).add_shape(shape, density)` stores the template
in its principal frame (the long axis, J's major eigenvector, along x).

The union's properties are exact (to float64 round-off) whether the disks touch, stand
apart or overlap: the boundary of a union of disks is made of the arcs of each circle that
no other disk covers, traversed counter-clockwise about their own centre (holes included:
the region is then on the arc's left too), and Green's theorem turns every area integral
into integrals along those arcs:

    A = 1/2 oint (x dy - y dx),   int x dA = 1/2 oint x^2 dy,   int y dA = -1/2 oint y^2 dx,
    int x^2 dA = 1/3 oint x^3 dy, int y^2 dA = -1/3 oint y^3 dx, int x y dA = 1/2 oint x^2 y dy.

Along an arc the integrands are trigonometric polynomials of degree <= 4, integrated by
Gauss-Legendre with GAUSS_NODES nodes per arc (error below 1e-30 relative for arcs up to
2 pi). Overlap is counted once by construction.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .checks import real
from .shapes import _as_spheres, rod_positions

GAUSS_NODES = 48


def _as_disks(centers, radii):
    return _as_spheres(centers, radii, dim=2, part="disk")


def _uncovered_arcs(c, r, i):
    """Angular intervals [a, b] (0 <= a < b <= 2 pi) of circle i covered by no other disk."""
    covered = []
    for j in range(len(r)):
        if j == i:
            continue
        dvec = c[j] - c[i]
        d = float(np.hypot(*dvec))
        if d <= r[j] - r[i]:
            # circle i lies inside disk j (identical disks: the first one keeps its boundary)
            if d == 0.0 and r[j] == r[i] and j > i:
                continue
            return []
        if d >= r[i] + r[j] or d <= r[i] - r[j]:
            continue  # apart, or disk j inside disk i
        a0 = np.arctan2(dvec[1], dvec[0])
        alpha = np.arccos(np.clip((r[i] ** 2 + d**2 - r[j] ** 2) / (2.0 * r[i] * d), -1.0, 1.0))
        lo, hi = np.mod(a0 - alpha, 2 * np.pi), np.mod(a0 - alpha, 2 * np.pi) + 2 * alpha
        if hi <= 2 * np.pi:
            covered.append((lo, hi))
        else:
            covered.append((lo, 2 * np.pi))
            covered.append((0.0, hi - 2 * np.pi))
    covered.sort()
    arcs = []
    t = 0.0
    for lo, hi in covered:
        if lo > t:
            arcs.append((t, lo))
        t = max(t, hi)
    if t < 2 * np.pi:
        arcs.append((t, 2 * np.pi))
    return arcs


def union_mass_properties_2d(centers, radii):
    """Area, centroid (2,) and second-moment tensor J (2, 2) about the centroid of the
    union of disks (unit density), exact by Green's theorem on the boundary arcs."""
    c, r = _as_disks(centers, radii)
    origin = c.mean(0)
    c = c - origin
    gx, gw = np.polynomial.legendre.leggauss(GAUSS_NODES)
    A = sx = sy = jxx = jyy = jxy = 0.0
    for i in range(len(r)):
        for a, b in _uncovered_arcs(c, r, i):
            t = 0.5 * (b - a) * gx + 0.5 * (a + b)
            w = 0.5 * (b - a) * gw
            x = c[i, 0] + r[i] * np.cos(t)
            y = c[i, 1] + r[i] * np.sin(t)
            dx = -r[i] * np.sin(t)
            dy = r[i] * np.cos(t)
            A += 0.5 * np.sum(w * (x * dy - y * dx))
            sx += 0.5 * np.sum(w * x**2 * dy)
            sy += -0.5 * np.sum(w * y**2 * dx)
            jxx += np.sum(w * x**3 * dy) / 3.0
            jyy += -np.sum(w * y**3 * dx) / 3.0
            jxy += 0.5 * np.sum(w * x**2 * y * dy)
    com = np.array([sx, sy]) / A
    J = np.array([[jxx, jxy], [jxy, jyy]]) - A * np.outer(com, com)
    return float(A), com + origin, J


def cluster_mass_properties_2d(centers, radii):
    """Area, centroid and J of disks that do not overlap: sums with the parallel-axis term."""
    c, r = _as_disks(centers, radii)
    a = np.pi * r**2
    A = a.sum()
    com = (a[:, None] * c).sum(0) / A
    d = c - com
    J = np.einsum("k,ki,kj->ij", a, d, d) + np.eye(2) * np.sum(a * r**2 / 4.0)
    return float(A), com, J


def max_overlap_2d(centers, radii) -> float:
    """Largest overlap depth r_i + r_j - |c_i - c_j| over disk pairs (<= 0: none)."""
    c, r = _as_disks(centers, radii)
    if len(c) < 2:
        return -np.inf
    d = np.linalg.norm(c[:, None] - c[None], axis=2)
    ov = r[:, None] + r[None] - d
    np.fill_diagonal(ov, -np.inf)
    return float(ov.max())


@dataclass
class Shape2D:
    """A planar grain: disks (centres (k, 2), radii (k,)) and mass properties per unit
    density and depth. Leave area/centroid/second_moment as None to get those of the union
    of the disks (exact); give all three to use properties computed elsewhere."""

    centers: np.ndarray
    radii: np.ndarray
    area: float | None = None
    centroid: np.ndarray | None = None
    second_moment: np.ndarray | None = None  # J = int (p - c)(p - c)^T dA, (2, 2)
    name: str = "shape2d"
    axis: np.ndarray | None = field(default=None)  # shape-frame long axis (2,), for orientation statistics

    def __post_init__(self):
        self.centers, self.radii = _as_disks(self.centers, self.radii)
        given = [self.area is not None, self.centroid is not None, self.second_moment is not None]
        if any(given) and not all(given):
            raise ValueError("give all of area, centroid and second_moment, or none of them")
        if not any(given):
            if max_overlap_2d(self.centers, self.radii) > 1e-12 * self.radii.min():
                self.area, self.centroid, self.second_moment = union_mass_properties_2d(self.centers, self.radii)
                self.mass_method = "union-arcs (exact)"
            else:
                self.area, self.centroid, self.second_moment = cluster_mass_properties_2d(self.centers, self.radii)
                self.mass_method = "cluster-sum"
        else:
            self.mass_method = "given"
        self.area = float(self.area)
        self.centroid = np.asarray(self.centroid, dtype=np.float64).reshape(2)
        self.second_moment = np.asarray(self.second_moment, dtype=np.float64).reshape(2, 2)
        if not self.area > 0:
            raise ValueError(f"area must be > 0, got {self.area}")
        if np.linalg.eigvalsh(0.5 * (self.second_moment + self.second_moment.T)).min() <= 0:
            raise ValueError("second_moment must be symmetric positive definite")
        if self.axis is not None:
            a = np.asarray(self.axis, dtype=np.float64).reshape(2)
            if not np.linalg.norm(a) > 0:
                raise ValueError("axis must be a non-zero 2-vector")
            self.axis = a / np.linalg.norm(a)

    @property
    def polar_moment(self) -> float:
        """int |p - c|^2 dA about the centroid (per unit density)."""
        return float(np.trace(self.second_moment))

    @property
    def bounding_radius(self) -> float:
        return float(np.max(np.linalg.norm(self.centers - self.centroid, axis=1) + self.radii))

    def scaled(self, factor: float) -> "Shape2D":
        """The same grain made factor times larger (area f^2, centroid f, second moment f^4,
        exactly); the name gets "x{factor}"."""
        f = real("factor", factor, lo=0.0, lo_open=True)
        out = Shape2D(self.centers * f, self.radii * f, area=self.area * f ** 2, centroid=self.centroid * f,
                       second_moment=self.second_moment * f ** 4, name=f"{self.name}x{f:g}", axis=self.axis)
        out.mass_method = self.mass_method  # computed as the original was
        return out

    def principal_angle(self) -> float:
        """Angle of J's major axis (the direction of largest spread) from the shape-frame x
        axis; 0 when J is isotropic (a disk, a square of disks)."""
        J = 0.5 * (self.second_moment + self.second_moment.T)
        if abs(J[0, 1]) <= 1e-12 * abs(J).max():
            return 0.0 if J[0, 0] >= J[1, 1] * (1 - 1e-12) else 0.5 * np.pi
        return float(0.5 * np.arctan2(2 * J[0, 1], J[0, 0] - J[1, 1]))


def disk(radius: float) -> Shape2D:
    """A single disk."""
    if not np.isfinite(radius) or radius <= 0:
        raise ValueError(f"radius must be > 0, got {radius}")
    return Shape2D(np.zeros((1, 2)), np.array([float(radius)]), name="disk", axis=np.array([1.0, 0.0]))


def disk_cluster(centers, radii, name: str = "cluster2d") -> Shape2D:
    """Disks touching, apart or overlapping, with the union's exact properties."""
    return Shape2D(centers, radii, name=name)


def rod_2d(aspect_ratio: float, diameter: float, n_disks: int | None = None, overlap: float | None = None) -> Shape2D:
    """A straight planar rod of equal disks along x, tip to tip length aspect_ratio *
    diameter: the 2D twin of `shapes.rod` (same arguments, n_disks for n_spheres)."""
    xs = rod_positions(aspect_ratio, diameter, n_disks, overlap, part="disks")
    n_disks = len(xs)
    centers = np.stack([xs, np.zeros_like(xs)], 1)
    return Shape2D(centers, np.full(n_disks, diameter / 2), name=f"rod2d{aspect_ratio:g}x{n_disks}",
                   axis=np.array([1.0, 0.0]))


def ellipse_2d(aspect_ratio: float, diameter: float, n_disks: int) -> Shape2D:
    """The 2D twin of `shapes.spheroid`: n_disks disks along x inscribed in the ellipse of
    length aspect_ratio * diameter and width diameter, each touching it."""
    from .shapes import spheroid_positions

    xs, r = spheroid_positions(aspect_ratio, diameter, n_disks)
    return Shape2D(np.stack([xs, np.zeros_like(xs)], 1), r, name=f"ellipse2d{aspect_ratio:g}x{len(xs)}",
                   axis=np.array([1.0, 0.0]))
