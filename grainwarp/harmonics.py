"""Star-shaped grains from spherical harmonics, and random sets of them with given statistics.

A star-shaped surface is r(theta, phi) = sum_{n <= N} sum_{|m| <= n} a_nm Y_nm(theta, phi)
(theta polar from +z, phi azimuth). `coeffs` is an array (N + 1, 2N + 1) with a_nm at
[n, N + m]; `basis="real"` uses the real orthonormal harmonics (Y_n0, sqrt 2 (-1)^m Re Y_nm
for m > 0, sqrt 2 (-1)^m Im Y_n|m| for m < 0), `basis="complex"` the complex ones with
r = Re(sum a_nm Y_nm) (real exactly when a_n,-m = (-1)^m conj(a_nm)). `sh_mesh` meshes the
surface through trimesh by moving the vertices of an icosphere out to r along their
directions (a closed, watertight mesh whenever r > 0 everywhere).

Descriptors (Zhou, Wei et al.): D_n = sqrt(sum_m |a_nm|^2) / |a_00|. `random_grains` builds
sets of statistically identical grains:
- degree 0 sets the size, degree 1 is left out (it only moves the surface);
- degree 2 sets elongation and flatness: it is the degree-2 projection of the radius of an
  ellipsoid with axes (1, e, e f), aligned with x, y, z, whose e and f are calibrated (a
  few fixed-point steps on the whole set) so that the set's MEAN elongation I/L and
  flatness S/I equal the requested ones;
- degrees 3..N carry the roughness: D_n = roughness (n / 3)^(-beta) with random phases
  (each degree's 2n + 1 real coefficients a uniformly random direction of that norm).
`shape_statistics` measures a mesh: L >= I >= S are its extents along its principal axes
of inertia, elongation I/L, flatness S/I, and Wadell's sphericity pi^(1/3) (6V)^(2/3) / A.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import sph_harm_y


def _check_coeffs(coeffs, basis):
    a = np.asarray(coeffs)
    if basis not in ("real", "complex"):
        raise ValueError(f"basis must be 'real' or 'complex', got {basis!r}")
    if a.ndim != 2 or a.shape[1] != 2 * a.shape[0] - 1:
        raise ValueError(f"coeffs must have shape (N + 1, 2N + 1) with a_nm at [n, N + m], got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError("coeffs must be finite")
    N = a.shape[0] - 1
    n, m = np.meshgrid(np.arange(N + 1), np.arange(-N, N + 1), indexing="ij")
    if np.any(a[np.abs(m) > n] != 0):
        raise ValueError("coeffs has entries with |m| > n; those must be 0")
    if basis == "real" and np.iscomplexobj(a) and np.any(a.imag != 0):
        raise ValueError("real-basis coeffs must be real")
    return a if basis == "complex" else a.real.astype(np.float64)


def real_harmonics(N: int, theta, phi):
    """Real orthonormal harmonics: (len(theta), N + 1, 2N + 1), entry [.., n, N + m]."""
    theta, phi = np.asarray(theta, float).ravel(), np.asarray(phi, float).ravel()
    Y = np.zeros((len(theta), N + 1, 2 * N + 1))
    for n in range(N + 1):
        Y[:, n, N] = sph_harm_y(n, 0, theta, phi).real
        for m in range(1, n + 1):
            y = sph_harm_y(n, m, theta, phi)
            Y[:, n, N + m] = np.sqrt(2) * (-1) ** m * y.real
            Y[:, n, N - m] = np.sqrt(2) * (-1) ** m * y.imag
    return Y


def sh_radius(coeffs, theta, phi, basis: str = "real"):
    """r(theta, phi) of the expansion at the given angles."""
    a = _check_coeffs(coeffs, basis)
    N = a.shape[0] - 1
    theta, phi = np.asarray(theta, float).ravel(), np.asarray(phi, float).ravel()
    if basis == "real":
        return np.einsum("pnm,nm->p", real_harmonics(N, theta, phi), a)
    r = np.zeros(len(theta), dtype=complex)
    for n in range(N + 1):
        for m in range(-n, n + 1):
            if a[n, N + m] != 0:
                r += a[n, N + m] * sph_harm_y(n, m, theta, phi)
    return r.real


def sh_mesh(coeffs, subdivisions: int = 4, basis: str = "real"):
    """trimesh.Trimesh of the star-shaped surface (an icosphere's vertices moved out to
    r along their directions; 10 * 4^subdivisions faces). ValueError if r <= 0 anywhere
    on the vertices (the expansion is not a star-shaped surface there)."""
    import trimesh

    if int(subdivisions) != subdivisions or not 1 <= subdivisions <= 7:
        raise ValueError(f"subdivisions must be an integer in [1, 7], got {subdivisions}")
    ico = trimesh.creation.icosphere(subdivisions=int(subdivisions))
    u = ico.vertices / np.linalg.norm(ico.vertices, axis=1, keepdims=True)
    theta, phi = np.arccos(np.clip(u[:, 2], -1, 1)), np.arctan2(u[:, 1], u[:, 0])
    r = sh_radius(coeffs, theta, phi, basis)
    if not r.min() > 0:
        raise ValueError(f"r(theta, phi) must be > 0 everywhere for a star-shaped surface; min r = {r.min():.3g}")
    return trimesh.Trimesh(u * r[:, None], ico.faces, process=False)


def descriptors(coeffs, basis: str = "real"):
    """D_n = sqrt(sum_m |a_nm|^2) / |a_00| for n = 0..N."""
    a = _check_coeffs(coeffs, basis)
    return np.sqrt(np.sum(np.abs(a) ** 2, 1)) / abs(a[0, a.shape[0] - 1])


def shape_statistics(mesh):
    """dict: L, I, S (extents along the principal axes of inertia, L >= I >= S),
    elongation I/L, flatness S/I, sphericity pi^(1/3) (6V)^(2/3) / A, volume, area."""
    v = mesh.vertices - mesh.center_mass
    _, R = np.linalg.eigh(mesh.moment_inertia)
    ext = np.sort(np.ptp(v @ R, axis=0))[::-1]
    L, I, S = ext
    return dict(L=float(L), I=float(I), S=float(S), elongation=float(I / L), flatness=float(S / I),
                sphericity=float(np.pi ** (1 / 3) * (6 * mesh.volume) ** (2 / 3) / mesh.area),
                volume=float(mesh.volume), area=float(mesh.area))


def _ellipsoid_degree2(axes, N):
    """Real coefficients (N + 1, 2N + 1) of the degrees 0 and 2 of the radius function of
    the ellipsoid with semi-axes `axes`, by Gauss quadrature (exact for these degrees of a
    smooth function to quadrature accuracy, 40 x 80 nodes)."""
    x, w = np.polynomial.legendre.leggauss(40)
    ph = (np.arange(80) + 0.5) * 2 * np.pi / 80
    ct, pp = np.meshgrid(x, ph, indexing="ij")
    st = np.sqrt(1 - ct**2)
    u = np.stack([st * np.cos(pp), st * np.sin(pp), ct], -1).reshape(-1, 3)
    wd = np.repeat(w, 80) * (2 * np.pi / 80)
    r = 1.0 / np.sqrt(np.sum((u / np.asarray(axes)) ** 2, 1))
    Y = real_harmonics(2, np.arccos(ct.ravel()), pp.ravel())
    a2 = np.einsum("p,pnm->nm", wd * r, Y)
    a = np.zeros((N + 1, 2 * N + 1))
    a[0, N] = a2[0, 2]
    a[2, N - 2:N + 3] = a2[2]
    return a


@dataclass
class GrainSet:
    """A random set of spherical-harmonic grains: coefficients, meshes, their statistics
    and the requested ones."""

    coeffs: list
    meshes: list
    stats: list
    requested: dict
    calibrated_axes: tuple

    def summary(self):
        """Mean and standard deviation of each statistic over the set, with the request."""
        out = {}
        for k in ("elongation", "flatness", "sphericity"):
            v = np.array([s[k] for s in self.stats])
            out[k] = dict(mean=float(v.mean()), std=float(v.std(ddof=1)) if len(v) > 1 else 0.0,
                          requested=self.requested.get(k))
        D = np.array([descriptors(a) for a in self.coeffs])
        out["descriptors_mean"] = D.mean(0).tolist()
        out["descriptors_requested"] = self.requested["descriptors"]
        return out


def random_grains(n: int, elongation: float = 0.7, flatness: float = 0.8, roughness: float = 0.05,
                  beta: float = 1.6, degree: int = 12, size: float = 1.0, seed: int = 0,
                  subdivisions: int = 4, calibrate_steps: int = 4) -> GrainSet:
    """n grains with mean elongation I/L and flatness S/I as requested (each in (0.3, 1]),
    roughness descriptors D_n = roughness (n / 3)^(-beta) for n = 3..degree, random
    phases, equivalent diameter about `size` (module docstring)."""
    if int(n) != n or n < 1:
        raise ValueError(f"n must be an integer >= 1, got {n}")
    for name, val in (("elongation", elongation), ("flatness", flatness)):
        if not 0.3 < val <= 1.0:
            raise ValueError(f"{name} must be in (0.3, 1] (degree 2 alone cannot make a thinner star shape), got {val}")
    if not 0 <= roughness < 0.5:
        raise ValueError(f"roughness must be in [0, 0.5), got {roughness}")
    if not beta > 0:
        raise ValueError(f"beta must be > 0 (descriptors decay with degree), got {beta}")
    if int(degree) != degree or degree < 2:
        raise ValueError(f"degree must be an integer >= 2, got {degree}")
    if not size > 0:
        raise ValueError(f"size must be > 0, got {size}")
    N = int(degree)
    rng = np.random.default_rng(seed)
    rough = []
    for _ in range(int(n)):
        a = np.zeros((N + 1, 2 * N + 1))
        for k in range(3, N + 1):
            u = rng.normal(size=2 * k + 1)
            a[k, N - k:N + k + 1] = roughness * (k / 3.0) ** (-beta) * u / np.linalg.norm(u)
        rough.append(a)
    e, f = elongation, flatness
    for step in range(calibrate_steps + 1):
        base = _ellipsoid_degree2((1.0, e, e * f), N)
        base /= base[0, N]  # a_00 = 1: the roughness descriptors are relative to it
        coeffs = [base + a for a in rough]
        meshes = [sh_mesh(a, subdivisions) for a in coeffs]
        stats = [shape_statistics(m) for m in meshes]
        me = np.mean([s["elongation"] for s in stats])
        mf = np.mean([s["flatness"] for s in stats])
        if step < calibrate_steps:
            e = float(np.clip(e * elongation / me, 0.05, 1.5))
            f = float(np.clip(f * flatness / mf, 0.05, 1.5))
    # scale to the requested equivalent diameter
    out_c, out_m, out_s = [], [], []
    for a, m in zip(coeffs, meshes):
        k = size / (6 * m.volume / np.pi) ** (1 / 3)
        out_c.append(a * k)
        mm = m.copy()
        mm.apply_scale(k)
        out_m.append(mm)
        out_s.append(shape_statistics(mm))
    D = [0.0] * (N + 1)
    D[0] = 1.0
    for k in range(3, N + 1):
        D[k] = roughness * (k / 3.0) ** (-beta)
    req = dict(elongation=elongation, flatness=flatness, sphericity=None, descriptors=D, roughness=roughness,
               beta=beta, degree=N)
    return GrainSet(out_c, out_m, out_s, req, (1.0, e, e * f))
