"""Mass properties and solid fraction of a UNION of spheres (overlap counted once).

Union mass properties by exact-along-rays integration over a power (Laguerre) partition.
The power of a point x with respect to sphere j is |x - c_j|^2 - r_j^2; the power cells
(points whose power is smallest for sphere i) tile space, and a point of the union lies in
sphere i whenever it lies in cell i, so the union is the disjoint union of the convex sets
B_i n cell_i. Only overlapping neighbours j cut sphere i's cell, each by the half-space
2 t d.(c_j - c_i) <= |c_i - c_j|^2 + r_i^2 - r_j^2 along the ray x = c_i + t d. A convex
set meets a ray in one interval, so along each direction d of an angular quadrature
(Gauss-Legendre in cos(theta) x uniform in phi) the owned part of the ray is one interval
[t0, t1] from a max and a min over the neighbours, and the radial moments int t^2, t^3,
t^4 dt are exact on it. Only the angular quadrature is approximate (the interval ends are
kinked functions of d, so it converges algebraically: within 2e-4 relative at the default
48 / 96 nodes for a 30-ball fitted clump against a 2e7-point Monte Carlo (+-2e-4) and
1.3e-4 for a dense row of 41 balls against the exact solid of revolution; the estimate
was 5 to 10 times the true error in both);
`union_mass_properties` doubles it and reports the change as the error estimate. Each
sphere's nodes are turned by a fixed pseudo-random rotation so that axis-aligned clumps
do not put every kink on the same nodes. Unit density.
"""

from __future__ import annotations

import numpy as np


def _directions(n_theta: int):
    x, w = np.polynomial.legendre.leggauss(n_theta)  # cos(theta)
    n_phi = 2 * n_theta
    phi = (np.arange(n_phi) + 0.5) * 2 * np.pi / n_phi
    ct, ph = np.meshgrid(x, phi, indexing="ij")
    st = np.sqrt(1 - ct**2)
    d = np.stack([st * np.cos(ph), st * np.sin(ph), ct], -1).reshape(-1, 3)
    wd = (np.repeat(w, n_phi) * (2 * np.pi / n_phi))  # solid-angle weights, sum 4 pi
    return d, wd


def _moments(centers, radii, n_theta, turn=True):
    c = np.asarray(centers, dtype=np.float64)
    r = np.asarray(radii, dtype=np.float64)
    # identical spheres would tie in power: keep one of each
    _, first = np.unique(np.concatenate([c, r[:, None]], 1), axis=0, return_index=True)
    first = np.sort(first)
    c, r = c[first], r[first]
    d, wd = _directions(n_theta)
    vol = 0.0
    m1 = np.zeros(3)
    m2 = np.zeros((3, 3))  # int x x^T
    dist = np.linalg.norm(c[:, None] - c[None], axis=2)
    rot = np.random.default_rng(12345)
    d_ref = d
    for i in range(len(r)):
        # each sphere's node set turned by its own fixed rotation, so that the kinks of
        # axis-aligned clumps (rods, lattices) do not line up with the nodes of every sphere
        d = d_ref @ np.linalg.qr(rot.normal(size=(3, 3)))[0] if turn else d_ref
        nb = np.flatnonzero((dist[i] < r[i] + r) & (np.arange(len(r)) != i))
        t0 = np.zeros(len(d))
        t1 = np.full(len(d), r[i])
        if len(nb):
            s = 2.0 * d @ (c[nb] - c[i]).T  # (M, J)
            n = dist[i, nb] ** 2 + r[i] ** 2 - r[nb] ** 2  # (J,)
            with np.errstate(divide="ignore", invalid="ignore"):
                q = n / s
            t1 = np.minimum(t1, np.where(s > 0, q, np.inf).min(1))
            t0 = np.maximum(t0, np.where(s < 0, q, -np.inf).max(1))
            t1 = np.where(np.any((s == 0) & (n < 0), 1), t0, t1)
        t1 = np.maximum(t1, t0)
        i2 = (t1**3 - t0**3) / 3
        i3 = (t1**4 - t0**4) / 4
        i4 = (t1**5 - t0**5) / 5
        v_i = np.sum(wd * i2)
        f_i = np.sum((wd * i3)[:, None] * d, 0)
        vol += v_i
        # x = c_i + t d
        m1 += c[i] * v_i + f_i
        m2 += (np.outer(c[i], c[i]) * v_i + np.outer(c[i], f_i) + np.outer(f_i, c[i])
               + np.einsum("n,ni,nj->ij", wd * i4, d, d))
    return vol, m1, m2


def union_mass_properties(centers, radii, n_theta: int = 48, turn: bool = True):
    """(volume, centroid, inertia about the centroid, error estimate) of the union of
    spheres, unit density. The error estimate is the relative change of (volume, inertia)
    between n_theta and 2 n_theta angular nodes; the finer result is returned. turn=False
    uses the same nodes for every sphere (kept to show what the per-sphere turn buys:
    grainwarp study union_accuracy)."""
    out = []
    for n in (n_theta, 2 * n_theta):
        vol, m1, m2 = _moments(centers, radii, n, turn)
        com = m1 / vol
        second = m2 - vol * np.outer(com, com)  # int (x - com)(x - com)^T
        inertia = np.trace(second) * np.eye(3) - second
        out.append((vol, com, inertia))
    (v0, _, j0), (v1, c1, j1) = out
    err = max(abs(v1 - v0) / v1, np.abs(j1 - j0).max() / np.abs(j1).max())
    return v1, c1, j1, float(err)


def solid_fraction(centers, radii, lo, hi, shape, sub: int = 4) -> np.ndarray:
    """Solid fraction of the union of spheres (3D) or disks (2D, from centres (n, 2)) in
    each cell of a regular grid spanning [lo, hi] with `shape` cells: sub^dim midpoint
    samples per cell, a sample inside several spheres counted once. Cells the surface
    misses are exact (0 or 1); in a cell the surface crosses the error is the sampling
    error of the midpoint rule, O(1 / sub) at worst and in practice far smaller (the
    errors of neighbouring samples cancel along a smooth surface); tests/test_shapes.py
    checks cells cut by a sphere against exact volumes. Porosity is 1 - solid fraction."""
    c = np.asarray(centers, dtype=np.float64)
    if c.ndim != 2 or c.shape[1] not in (2, 3):
        raise ValueError(f"centers must have shape (n, 2) or (n, 3), got {c.shape}")
    dim = c.shape[1]
    r = np.asarray(radii, dtype=np.float64).reshape(-1)
    if r.shape != (len(c),):
        raise ValueError(f"radii must have shape ({len(c)},), got {r.shape}")
    if not (np.all(np.isfinite(c)) and np.all(np.isfinite(r))) or np.any(r <= 0):
        raise ValueError("centers must be finite and radii finite and > 0")
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    shape = tuple(int(k) for k in shape)
    if len(shape) != dim or lo.shape != (dim,) or hi.shape != (dim,):
        raise ValueError(f"lo, hi and shape need {dim} entries each for {dim}D centres")
    if min(shape) < 1 or int(sub) != sub or sub < 1:
        raise ValueError(f"shape needs positive cell counts and sub an integer >= 1, got {shape}, {sub}")
    if np.any(hi <= lo):
        raise ValueError(f"hi must exceed lo on every axis, got lo={lo}, hi={hi}")
    ns = np.array(shape) * sub
    step = (hi - lo) / ns
    inside = np.zeros(tuple(ns), dtype=bool)
    for ci, ri in zip(c, r):
        # the block of samples within the sphere's bounding box
        a = np.maximum(np.floor((ci - ri - lo) / step - 0.5).astype(int), 0)
        b = np.minimum(np.ceil((ci + ri - lo) / step - 0.5).astype(int) + 1, ns)
        if np.any(b <= a):
            continue
        ax = [lo[k] + (np.arange(a[k], b[k]) + 0.5) * step[k] - ci[k] for k in range(dim)]
        d2 = sum(np.meshgrid(*[x**2 for x in ax], indexing="ij"))
        block = tuple(slice(a[k], b[k]) for k in range(dim))
        inside[block] |= d2 <= ri**2
    split = [v for k in range(dim) for v in (shape[k], sub)]
    return inside.reshape(split).sum(tuple(range(1, 2 * dim, 2))) / sub**dim
