"""Runout against grain shape and against the change of orientational order, from the 2D
shape sweeps (`grainwarp sweep docs/bench/shape_2d_sweep.toml` and `shape_2d_a4_sweep.toml`):
the seed's claim that elongated grains run out less because their orientation changes.

    python docs/bench/shape_runout_chart.py results/shape_2d_a1 results/shape_2d_a4 \
        --json docs/bench/shape_runout.json --out docs/bench/shape_runout.png

Reads every point's run.h5 (per replica: runout, settled H0/L0, the P(theta) fits' a when
settled and deposited). Left: runout (mean +- sd over the replicas) against the grains'
aspect, one line per column aspect ratio, rods from the isotropic rain with the disks at
aspect 1 and the ellipses as separate markers. Middle: the same runout divided by the
settled column's H0/L0 (the columns of looser grains stand taller at the same grain
count). Right: each replica's runout / (H0/L0) against the change of order a_final -
a_settled, all starts. The JSON has the per-point means and the Pearson correlation of
the right panel per column aspect ratio (rods only) with a bootstrap 95 % interval.
"""

import argparse
import glob
import json
import os

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def read(path):
    with h5py.File(path, "r") as f:
        at = f.attrs
        r = f["replicas"]
        return dict(path=path, shape=str(at["shape"]), aspect=float(at["aspect"]),
                    column_aspect=float(at["column_aspect"]), start=str(at["orientation"] or "isotropic"),
                    runout=r["runout"][()], H0=r["H0_over_L0"][()], a_set=r["orientation_a_settled"][()],
                    a_fin=r["orientation_a_final"][()])


def pearson_ci(x, y, n_boot=2000, seed=0):
    rng = np.random.default_rng(seed)
    r = float(np.corrcoef(x, y)[0, 1])
    boot = []
    for _ in range(n_boot):
        k = rng.integers(0, len(x), len(x))
        if np.ptp(x[k]) > 0 and np.ptp(y[k]) > 0:
            boot.append(np.corrcoef(x[k], y[k])[0, 1])
    lo, hi = np.percentile(boot, [2.5, 97.5])
    return r, float(lo), float(hi)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("sweeps", nargs="+", help="sweep output folders (OUT of `grainwarp sweep`)")
    p.add_argument("--json", default=None)
    p.add_argument("--out", default="shape_runout.png")
    a = p.parse_args(argv)
    runs = [read(h) for s in a.sweeps for h in sorted(glob.glob(os.path.join(s, "points", "p-*", "run.h5")))]
    if not runs:
        raise SystemExit(f"no points/p-*/run.h5 under {a.sweeps}")
    col_aspects = sorted({round(r["column_aspect"], 6) for r in runs})
    fig, ax = plt.subplots(1, 3, figsize=(13.5, 4.0))
    points, corr = [], {}
    for ca, colour in zip(col_aspects, ("C0", "C3", "C2", "C1")):
        mine = [r for r in runs if round(r["column_aspect"], 6) == ca]
        for r in mine:
            n = r["runout"] / r["H0"]
            points.append(dict(path=r["path"], shape=r["shape"], aspect=r["aspect"], column_aspect=ca, start=r["start"],
                               runout_mean=float(r["runout"].mean()), runout_std=float(r["runout"].std(ddof=1)),
                               H0_mean=float(r["H0"].mean()), runout_over_H0_mean=float(n.mean()),
                               runout_over_H0_std=float(n.std(ddof=1)),
                               delta_a_mean=float((r["a_fin"] - r["a_set"]).mean())))
        rods = sorted([r for r in mine if r["shape"] == "rod" and r["start"] == "isotropic"], key=lambda r: r["aspect"])
        for j, (y, lab) in enumerate(((lambda r: r["runout"], "runout (L_inf - L0) / L0"),
                                      (lambda r: r["runout"] / r["H0"], "runout / (H0 / L0)"))):
            ax[j].errorbar([r["aspect"] for r in rods], [y(r).mean() for r in rods],
                           yerr=[y(r).std(ddof=1) for r in rods], color=colour, marker="o", capsize=3,
                           label=f"rods (disks at 1), a = {ca:g}")
            for r in mine:
                if r["shape"] == "spheroid":
                    ax[j].errorbar([r["aspect"] + 0.08], [y(r).mean()], yerr=[y(r).std(ddof=1)], color=colour,
                                   marker="D", mfc="white", capsize=3, ls="none", label=f"ellipses, a = {ca:g}")
                elif r["shape"] == "rod" and r["start"] != "isotropic" and r["aspect"] > 1:
                    ax[j].errorbar([r["aspect"] + (0.16 if r["start"] == "standing" else -0.16)], [y(r).mean()],
                                   yerr=[y(r).std(ddof=1)], color=colour, alpha=0.5, capsize=2, ls="none",
                                   marker="^" if r["start"] == "standing" else "s", ms=4)
            ax[j].set_xlabel("grain aspect (length / diameter)")
            ax[j].set_ylabel(lab)
        xs, ys = [], []
        for r in mine:
            if r["shape"] != "rod" or r["aspect"] == 1:
                continue
            mk = {"isotropic": "o", "standing": "^", "lying": "s"}.get(r["start"], "x")
            ax[2].scatter(r["a_fin"] - r["a_set"], r["runout"] / r["H0"], color=colour, marker=mk, s=12, alpha=0.6)
            xs.append(r["a_fin"] - r["a_set"])
            ys.append(r["runout"] / r["H0"])
        if xs:
            x, y = np.concatenate(xs), np.concatenate(ys)
            c, lo, hi = pearson_ci(x, y)
            corr[f"{ca:g}"] = dict(pearson_r=c, ci95=[lo, hi], n=len(x))
            ax[2].plot([], [], color=colour, marker="o", ls="none", label=f"a = {ca:g}: r = {c:.2f} [{lo:.2f}, {hi:.2f}]")
    ax[2].set_xlabel("change of order a_final - a_settled (each replica)")
    ax[2].set_ylabel("runout / (H0 / L0)")
    ax[2].set_title("rods: o isotropic, ^ standing, s lying start", fontsize=8)
    for x in ax:
        x.legend(fontsize=7)
        x.grid(alpha=0.3)
    ax[0].set_title("isotropic rain (pale: ^ standing, s lying)", fontsize=8)
    fig.tight_layout()
    fig.savefig(a.out, dpi=110)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(dict(points=points, correlation_rods=corr), f, indent=1)
    for k, v in corr.items():
        print(f"a = {k}: runout/(H0/L0) against a_final - a_settled, rods: r = {v['pearson_r']:.3f} "
              f"[{v['ci95'][0]:.3f}, {v['ci95'][1]:.3f}] over {v['n']} replicas")
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
