"""Runout r* = (L_inf - L0) / L0 against the settled column's aspect ratio a = H0 / L0,
from `grainwarp collapse --replicas` files (each replica a point, each file its mean with
the standard error), with the published quasi-2D laws of ../shared/data/collapse_laws.md.

    python docs/bench/validation_2d.py RUN.h5 [RUN.h5 ...] --out runout_laws.png
"""

import argparse

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("files", nargs="+")
    p.add_argument("--out", default="runout_laws.png")
    a = p.parse_args(argv)
    fig, ax = plt.subplots(figsize=(6, 4.5))
    series = {}
    for path in a.files:
        with h5py.File(path, "r") as f:
            t = f["replicas"]
            key = (float(f.attrs["mu_r"]), int(f.attrs["dim"]))
            series.setdefault(key, []).append((t["H0_over_L0"][()], t["runout"][()], t["at_rest"][()]))
    for (mu_r, dim), runs in sorted(series.items()):
        runs.sort(key=lambda r: r[0].mean())
        a0 = np.array([r[0].mean() for r in runs])
        m = np.array([r[1].mean() for r in runs])
        e = np.array([r[1].std(ddof=1) / np.sqrt(len(r[1])) for r in runs])
        rest = sum(int(r[2].sum()) for r in runs)
        n = sum(len(r[2]) for r in runs)
        line = ax.errorbar(a0, m, yerr=e, marker="o", capsize=3, label=f"{dim}D disks, mu_r = {mu_r:g} ({rest}/{n} at rest)")
        for r in runs:
            ax.plot(r[0], r[1], ".", color=line[0].get_color(), alpha=0.4)
    x = np.logspace(np.log10(0.3), np.log10(10), 100)
    # each law's two regimes joined where they meet (min of the two: c1 a below, c2 a^2/3 above)
    ax.plot(x, np.minimum(1.2 * x, 1.9 * x ** (2 / 3)), "k--", lw=1, label="Lube et al. 2005: 1.2 a, 1.9 a^2/3")
    ax.plot(x, np.minimum(1.8 * x, 2.3 * x ** (2 / 3)), "k:", lw=1, label="Lajeunesse et al. 2005: 1.8 a, 2.3 a^2/3")
    ax.set(xscale="log", yscale="log", xlabel="a = H0 / L0 (settled)", ylabel="runout (L_inf - L0) / L0")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(a.out, dpi=120)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
