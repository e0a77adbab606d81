"""Shape error against sphere count: the shape families, clumps fitted to meshes and
polygons, and a random set of spherical-harmonic grains.

    grainwarp study shape_fit --out docs      # about 5 minutes on 2 CPU cores

Writes OUT/shapes.json (every row), OUT/shape_fit.png (the chart; OUT defaults to results) and prints the tables
that docs/shapes.md quotes. Errors: volume (2D: area) of the union, inertia tensor
(Frobenius, relative), mean and max surface distance both ways in units of the
volume-equivalent diameter d_eq (grainwarp.fitting.shape_error).
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np
import trimesh

from ..checks import Parser, cli_int
from .. import fitting, harmonics, shapes, shapes2d, targets

FAMILY_COUNTS = (1, 2, 3, 5, 9, 17, 33)
FIT_COUNTS = (1, 2, 5, 10, 20, 50, 100)
FIT_COUNTS_2D = (1, 2, 5, 10, 20, 50)


def ellipse_polygon(a, b, k):
    """The ellipse with semi-axes a, b as a k-gon (area error ~ (2 pi / k)^2 / 6)."""
    t = np.linspace(0, 2 * np.pi, k + 1)[:-1]
    return np.stack([a * np.cos(t), b * np.sin(t)], 1)


def families(aspect, counts=FAMILY_COUNTS, n_surface=20000):
    """Rows for the rod and spheroid families (3D) and their 2D twins."""
    d = 1.0
    span = (aspect - 1) * d
    ell_poly = ellipse_polygon(aspect / 2, 0.5, 2048)
    rows = []
    for n in counts:
        cases = []
        if n >= 2:
            cases.append(("rod", shapes.rod(aspect, d, n_spheres=n), targets.Capsule(span, d / 2)))
            cases.append(("rod_2d", shapes2d.rod_2d(aspect, d, n_disks=n), targets.Stadium(span, d / 2)))
        cases.append(("spheroid", shapes.spheroid(aspect, d, n), targets.Ellipsoid(aspect / 2, 0.5, 0.5)))
        cases.append(("ellipse_2d", shapes2d.ellipse_2d(aspect, d, n), targets.PolygonTarget(ell_poly)))
        for fam, s, tgt in cases:
            rep = fitting.shape_error(s.centers, s.radii, tgt, n_surface=n_surface)
            rows.append(dict(family=fam, aspect=aspect, **rep.row()))
    return rows


def outline_2d(seed=0, k=256):
    """A grain-like polygon: r(phi) = 1 + random Fourier modes 2..8 decaying as n^-1.6."""
    rng = np.random.default_rng(seed)
    phi = np.linspace(0, 2 * np.pi, k + 1)[:-1]
    r = np.ones(k) + 0.25 * np.cos(2 * (phi - 0.3))
    for n in range(3, 9):
        r += 0.05 * (n / 3) ** -1.6 * np.cos(n * phi + rng.uniform(0, 2 * np.pi))
    return np.stack([r * np.cos(phi), r * np.sin(phi)], 1)


def mesh_fits(n_samples, n_samples_2d, seed, counts=None, n_surface=20000):
    grain = harmonics.random_grains(1, elongation=0.7, flatness=0.8, roughness=0.05, seed=seed).meshes[0]
    solids = {
        "box 1 x 0.7 x 0.4": trimesh.creation.box((1.0, 0.7, 0.4)),
        "ellipsoid 1 : 0.6 : 0.4": trimesh.creation.icosphere(4).apply_scale([1.0, 0.6, 0.4]),
        "SH grain (EI 0.7, FI 0.8)": grain,
    }
    polys = {
        "square": np.array([[0, 0], [1, 0], [1, 1], [0, 1.0]]),
        "ellipse 1 : 0.5 (polygon)": ellipse_polygon(1.0, 0.5, 512),
        "grain outline": outline_2d(seed),
    }
    rows = []
    for name, m in solids.items():
        t0 = time.perf_counter()
        for rep in fitting.fit_curve(m, counts or FIT_COUNTS, n_samples=n_samples, n_surface=n_surface):
            rows.append(dict(family=name, dim=3, **rep.row()))
        print(f"  fitted {name} in {time.perf_counter() - t0:.1f} s", flush=True)
    for name, v in polys.items():
        for rep in fitting.fit_curve(v, counts or FIT_COUNTS_2D, n_samples=n_samples_2d, n_surface=n_surface):
            rows.append(dict(family=name, dim=2, **rep.row()))
    return rows


def sh_set(n, counts, seed, n_samples, n_surface=20000):
    gs = harmonics.random_grains(n, elongation=0.7, flatness=0.8, roughness=0.05, beta=1.6, degree=12, seed=seed)
    summary = gs.summary()
    fits = {}
    for k in counts:
        reps, secs = [], []
        for m in gs.meshes:
            s = fitting.from_mesh(m, n_spheres=k, n_samples=n_samples, n_surface=n_surface)
            reps.append(s.fit_report)
            secs.append(s.fit_report.seconds)
        fits[k] = {f: dict(mean=float(np.mean([getattr(r, f) for r in reps])), std=float(np.std([getattr(r, f) for r in reps], ddof=1)))
                   for f in ("volume_error", "inertia_error", "surface_mean", "surface_max", "coverage")}
        fits[k]["seconds_per_fit"] = float(np.mean(secs))
    return dict(n=n, summary=summary, calibrated_axes=gs.calibrated_axes, fits=fits)


def table(rows, title):
    print(f"\n{title}\n| shape | spheres | volume error | inertia error | surface mean / d_eq | surface max / d_eq |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['family']} | {r['n_spheres']} | {r['volume_error']:+.2e} | {r['inertia_error']:.2e} | "
              f"{r['surface_mean']:.2e} | {r['surface_max']:.2e} |")


def chart(path, fam, fits):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 2, figsize=(11, 8), sharex=True)
    groups = [("3D", [r for r in fam if r["family"] in ("rod", "spheroid")] + [r for r in fits if r["dim"] == 3]),
              ("2D", [r for r in fam if r["family"] in ("rod_2d", "ellipse_2d")] + [r for r in fits if r["dim"] == 2])]
    for row, (dim, rows) in enumerate(groups):
        names = list(dict.fromkeys(r["family"] for r in rows))
        for k, name in enumerate(names):
            rr = [r for r in rows if r["family"] == name]
            n = [r["n_spheres"] for r in rr]
            ls = "-" if name in ("rod", "spheroid", "rod_2d", "ellipse_2d") else "--"
            ax[row, 0].loglog(n, [abs(r["volume_error"]) for r in rr], ls, marker="o", ms=3, label=name, color=f"C{k}")
            ax[row, 1].loglog(n, [r["surface_mean"] for r in rr], ls, marker="o", ms=3, label=name, color=f"C{k}")
            ax[row, 1].loglog(n, [r["surface_max"] for r in rr], ":", lw=0.8, color=f"C{k}")
        ax[row, 0].set_ylabel(f"{dim}: |{'volume' if dim == '3D' else 'area'} error| (relative)")
        ax[row, 1].set_ylabel(f"{dim}: surface distance / d_eq")
        ax[row, 1].set_title("mean (markers), max (dotted)", fontsize=8)
        ax[row, 0].legend(fontsize=7)
        for a in ax[row]:
            a.grid(True, which="both", lw=0.3)
    for a in ax[1]:
        a.set_xlabel("spheres (2D: disks) per grain")
    fig.suptitle("Shape error against sphere count: families (solid) and greedy inscribed fits (dashed)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv=None):
    p = Parser(prog="grainwarp study shape_fit", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--aspect", type=float, default=3.0, help="aspect ratio of the rod and spheroid families")
    p.add_argument("--samples", type=int, default=30000, help="interior grid points for the 3D fits")
    p.add_argument("--samples-2d", type=int, default=100000, help="interior grid points for the 2D fits")
    p.add_argument("--set", type=int, default=20, help="grains in the random spherical-harmonic set")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="results", help="folder for shapes.json and shape_fit.png")
    p.add_argument("--counts", default=None, help="comma-separated sphere counts of the fits (default 1,2,5,10,20,50,100)")
    p.add_argument("--family-counts", default=",".join(map(str, FAMILY_COUNTS)),
                   help="sphere counts of the rod and spheroid families")
    p.add_argument("--set-counts", default="10,30", help="sphere counts of the spherical-harmonic set fits")
    p.add_argument("--surface", type=cli_int(100, 10**7), default=20000, help="points on each surface for the surface distances")
    a = p.parse_args(argv)
    os.makedirs(a.out, exist_ok=True)
    t0 = time.perf_counter()
    fam = families(a.aspect, tuple(int(x) for x in a.family_counts.split(",")), a.surface)
    table(fam, f"Families (aspect {a.aspect:g}) against their exact solids")
    counts = tuple(int(x) for x in a.counts.split(",")) if a.counts else None
    fits = mesh_fits(a.samples, a.samples_2d, a.seed, counts, a.surface)
    table(fits, "Greedy inscribed fits against meshes (3D) and polygons (2D)")
    sh = sh_set(a.set, tuple(int(x) for x in a.set_counts.split(",")), a.seed + 1, a.samples, a.surface)
    s = sh["summary"]
    print(f"\nSpherical-harmonic set of {a.set}: requested elongation 0.7, flatness 0.8, roughness D_n = 0.05 (n/3)^-1.6")
    for k in ("elongation", "flatness", "sphericity"):
        print(f"  {k}: {s[k]['mean']:.3f} +- {s[k]['std']:.3f} (requested {s[k]['requested']})")
    for k, f in sh["fits"].items():
        print(f"  {k} spheres: volume error {f['volume_error']['mean']:+.3f} +- {f['volume_error']['std']:.3f}, "
              f"surface mean {f['surface_mean']['mean']:.4f} +- {f['surface_mean']['std']:.4f} d_eq, "
              f"max {f['surface_max']['mean']:.3f}, {f['seconds_per_fit']:.2f} s per fit")
    chart(os.path.join(a.out, "shape_fit.png"), fam, fits)
    with open(os.path.join(a.out, "shapes.json"), "w") as f:
        json.dump(dict(families=fam, fits=fits, sh_set=sh, seconds=time.perf_counter() - t0), f, indent=1)
    print(f"\nwrote {a.out}/shapes.json and {a.out}/shape_fit.png in {time.perf_counter() - t0:.0f} s")
    return dict(families=fam, fits=fits, sh_set=sh)

