"""Mass properties and solid fraction of a UNION of spheres (overlap counted once).

Union mass properties by exact-along-rays integration: the union is split into the parts
owned by each sphere, S_i minus the spheres before it. From the centre c_i, along each
direction d of an angular quadrature (Gauss-Legendre in cos(theta) x uniform in phi), the
owned part of the ray [0, r_i] is [0, r_i] minus the intervals where the ray is inside an
earlier sphere; those are found exactly (ray-sphere intersection) and the radial moments
int t^2, t^3, t^4 dt are integrated exactly on what is left. Only the angular quadrature
is approximate; `union_mass_properties` doubles it and reports the change as the error
estimate. Volume, centroid and inertia tensor are for unit density.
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


def _moments(centers, radii, n_theta):
    c = np.asarray(centers, dtype=np.float64)
    r = np.asarray(radii, dtype=np.float64)
    d, wd = _directions(n_theta)
    vol = 0.0
    m1 = np.zeros(3)
    m2 = np.zeros((3, 3))  # int x x^T
    for i in range(len(r)):
        # intervals [a_j, b_j] (along t >= 0) inside earlier spheres j < i
        lo = [np.zeros(len(d))]
        hi = [np.full(len(d), r[i])]
        a_list, b_list = [], []
        for j in range(i):
            oc = c[i] - c[j]
            bq = d @ oc
            cq = oc @ oc - r[j] ** 2
            disc = bq**2 - cq
            s = np.sqrt(np.clip(disc, 0, None))
            a = np.where(disc > 0, -bq - s, np.inf)
            b = np.where(disc > 0, -bq + s, -np.inf)
            a_list.append(np.clip(a, 0, r[i]))
            b_list.append(np.clip(b, 0, r[i]))
        # kept set = [0, r_i] minus the union of [a_j, b_j]: evaluate on the pieces
        # between sorted breakpoints
        pts = np.sort(np.stack(lo + hi + a_list + b_list, 1), axis=1)
        t0, t1 = pts[:, :-1], pts[:, 1:]
        mid = 0.5 * (t0 + t1)
        keep = (t1 > t0) & (mid <= r[i])
        for a, b in zip(a_list, b_list):
            keep &= ~((mid > a[:, None]) & (mid < b[:, None]))
        k = keep.astype(np.float64)
        i2 = np.sum(k * (t1**3 - t0**3) / 3, 1)
        i3 = np.sum(k * (t1**4 - t0**4) / 4, 1)
        i4 = np.sum(k * (t1**5 - t0**5) / 5, 1)
        vol += np.sum(wd * i2)
        # x = c_i + t d
        m1 += c[i] * np.sum(wd * i2) + np.sum((wd * i3)[:, None] * d, 0)
        m2 += (np.outer(c[i], c[i]) * np.sum(wd * i2)
               + np.outer(c[i], np.sum((wd * i3)[:, None] * d, 0))
               + np.outer(np.sum((wd * i3)[:, None] * d, 0), c[i])
               + np.einsum("n,ni,nj->ij", wd * i4, d, d))
    return vol, m1, m2


def union_mass_properties(centers, radii, n_theta: int = 48):
    """(volume, centroid, inertia about the centroid, error estimate) of the union of
    spheres, unit density. The error estimate is the relative change of (volume, inertia)
    between n_theta and 2 n_theta angular nodes; the finer result is returned."""
    out = []
    for n in (n_theta, 2 * n_theta):
        vol, m1, m2 = _moments(centers, radii, n)
        com = m1 / vol
        second = m2 - vol * np.outer(com, com)  # int (x - com)(x - com)^T
        inertia = np.trace(second) * np.eye(3) - second
        out.append((vol, com, inertia))
    (v0, _, j0), (v1, c1, j1) = out
    err = max(abs(v1 - v0) / v1, np.abs(j1 - j0).max() / np.abs(j1).max())
    return v1, c1, j1, float(err)


def solid_fraction(centers, radii, lo, hi, shape, sub: int = 4) -> np.ndarray:
    """Solid fraction of the union of spheres in each cell of a regular grid spanning
    [lo, hi] with `shape` cells, from sub^3 midpoint samples per cell (a point in several
    spheres counts once). Error O(1/sub) in cells the surface crosses."""
    c = np.asarray(centers, dtype=np.float64).reshape(-1, 3)
    r = np.asarray(radii, dtype=np.float64).reshape(-1)
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    shape = tuple(int(s) for s in shape)
    if len(shape) != 3 or min(shape) < 1 or sub < 1:
        raise ValueError("shape needs 3 positive cell counts and sub >= 1")
    if np.any(hi <= lo):
        raise ValueError("hi must exceed lo on every axis")
    axes = [lo[k] + (np.arange(shape[k] * sub) + 0.5) * (hi[k] - lo[k]) / (shape[k] * sub) for k in range(3)]
    frac = np.zeros(shape)
    # one z-slab of samples at a time keeps memory bounded
    X, Y = np.meshgrid(axes[0], axes[1], indexing="ij")
    for iz, z in enumerate(axes[2]):
        inside = np.zeros(X.shape, dtype=bool)
        for ci, ri in zip(c, r):
            if abs(z - ci[2]) > ri:
                continue
            inside |= (X - ci[0]) ** 2 + (Y - ci[1]) ** 2 + (z - ci[2]) ** 2 <= ri**2
        frac[:, :, iz // sub] += inside.reshape(shape[0], sub, shape[1], sub).sum((1, 3))
    return frac / sub**3
