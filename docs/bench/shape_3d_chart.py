"""The 3D shape study at a = 1 (CPU, per-point means in CSV files) and a = 4 (GPU, a
gathered H5 of docs/gpu/gather_points.py with each replica's values): runout per unit of
the settled H0/L0 against the grains' aspect, the P(theta) fit's order settled and
deposited, and (a = 4, each replica) runout / (H0/L0) against the change of order.

    python docs/bench/shape_3d_chart.py --a1 docs/bench/shape_3d_a1_points.csv \
        --a1-random docs/bench/shape_3d_random_points.csv \
        --a4 docs/bench/gpu_2026-12-25_h200/points_shape_3d_a4.h5 \
        --json docs/bench/shape_3d_runout.json --out docs/bench/shape_3d_runout.png

runout / (H0/L0) is drawn as the mean runout over the mean settled H0/L0, its bar the
runout's sd over that mean (the a = 1 files keep no replica values); the JSON holds the
a = 4 points' per-replica means of the ratio too and the Pearson correlation of the right
panel (rods of aspect > 1, every start) with its 95 % bootstrap interval.
"""

import argparse
import csv
import json
import os
import sys

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from shape_runout_chart import pearson_ci  # noqa: E402


def a1_points(path, random_path=None):
    """Points of the a = 1 CSVs: (kind, aspect, start, runout, sd, H0, a_settled, a_final)."""
    out = []
    for x in csv.DictReader(open(path)):
        if x["status"] == "complete":
            out.append(dict(kind="rod" if float(x["aspect"]) > 1 else "sphere", aspect=float(x["aspect"]),
                            start=x["orientation"], runout=float(x["runout_mean"]), sd=float(x["runout_std"]),
                            H0=float(x["H0_over_L0_mean"]), a_set=float(x["orientation_a_settled_mean"]),
                            a_fin=float(x["orientation_a_final_mean"])))
    if random_path:
        for x in csv.DictReader(open(random_path)):
            s = x["sweep"]
            if s == "shape_3d_random" and float(x["grains.aspect"]) == 6.0:
                kind = "rod"
            elif "spheroid" in s:
                kind = "spheroid"
            elif "shape_3d_sh" in s:
                kind = "sh"
            else:
                continue
            out.append(dict(kind=kind, aspect=float(x["grains.aspect"]), start="isotropic", runout=float(x["runout_mean"]),
                            sd=float(x["runout_std"]), H0=float(x["H0_over_L0_mean"]),
                            a_set=float(x["orientation_a_settled_mean"]), a_fin=float(x["orientation_a_final_mean"])))
    return out


def a4_points(path):
    out = []
    with h5py.File(path, "r") as f:
        for g in f["points"].values():
            at, r = g.attrs, g["replicas"]
            v = {k: r[k][()] for k in ("runout", "H0_over_L0", "orientation_a_settled", "orientation_a_final")}
            shape = str(at["shape"])
            kind = "sphere" if shape == "rod" and float(at["aspect"]) == 1 else shape
            out.append(dict(kind=kind, aspect=float(at["aspect"]), start=str(at["orientation"]),
                            runout=float(v["runout"].mean()), sd=float(v["runout"].std(ddof=1)),
                            H0=float(v["H0_over_L0"].mean()), a_set=float(v["orientation_a_settled"].mean()),
                            a_fin=float(v["orientation_a_final"].mean()),
                            ratio_mean=float((v["runout"] / v["H0_over_L0"]).mean()),
                            ratio_sd=float((v["runout"] / v["H0_over_L0"]).std(ddof=1)),
                            d_a=(v["orientation_a_final"] - v["orientation_a_settled"]).tolist(),
                            ratio=(v["runout"] / v["H0_over_L0"]).tolist()))
    return out


MARK = {("rod", "isotropic"): "o", ("sphere", "isotropic"): "o", ("rod", "standing"): "^", ("rod", "lying"): "s",
        ("spheroid", "isotropic"): "D", ("sh", "isotropic"): "*"}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--a1", required=True)
    p.add_argument("--a1-random", default=None)
    p.add_argument("--a4", required=True)
    p.add_argument("--json", default=None)
    p.add_argument("--out", default="shape_3d_runout.png")
    a = p.parse_args(argv)
    sets = [("a = 1 (CPU)", "C0", a1_points(a.a1, a.a1_random)), ("a = 4 (H200)", "C3", a4_points(a.a4))]
    fig, ax = plt.subplots(1, 3, figsize=(14, 4.2))
    for lab, c, pts in sets:
        line = sorted((q for q in pts if q["kind"] in ("rod", "sphere") and q["start"] == "isotropic"),
                      key=lambda q: q["aspect"])
        ax[0].errorbar([q["aspect"] for q in line], [q["runout"] / q["H0"] for q in line],
                       yerr=[q["sd"] / q["H0"] for q in line], color=c, marker="o", capsize=3,
                       label=f"{lab}: spheres (aspect 1) and rods")
        ax[1].plot([q["aspect"] for q in line], [q["a_fin"] for q in line], "o-", color=c, label=f"{lab} deposit")
        ax[1].plot([q["aspect"] for q in line], [q["a_set"] for q in line], "o:", color=c, mfc="white",
                   label=f"{lab} settled")
        for q in pts:
            mk = MARK.get((q["kind"], q["start"]))
            if mk is None or mk == "o":
                continue
            dx = {"^": 0.25, "s": -0.25, "D": 0.1, "*": -0.1}[mk]
            ax[0].errorbar([q["aspect"] + dx], [q["runout"] / q["H0"]], yerr=[q["sd"] / q["H0"]], color=c, marker=mk,
                           ls="none", capsize=2, alpha=0.7)
            ax[1].plot([q["aspect"] + dx, q["aspect"] + dx], [q["a_set"], q["a_fin"]], ":", color=c, alpha=0.6)
            ax[1].plot([q["aspect"] + dx], [q["a_fin"]], marker=mk, color=c, ls="none", alpha=0.8)
    rods = [q for q in sets[1][2] if q["kind"] == "rod"]
    x = np.concatenate([q["d_a"] for q in rods])
    y = np.concatenate([q["ratio"] for q in rods])
    r, lo, hi = pearson_ci(x, y)
    for q in rods:
        ax[2].scatter(q["d_a"], q["ratio"], marker=MARK[("rod", q["start"])], s=14, alpha=0.7,
                      label=f"aspect {q['aspect']:g}, {q['start']}")
    ax[2].set_title(f"a = 4, rods, each replica: r = {r:.2f} [{lo:.2f}, {hi:.2f}] ({len(x)})", fontsize=8)
    ax[0].set_ylabel("runout / (settled H0 / L0)")
    ax[1].set_ylabel("P(theta) fit's a (projected on x-z)")
    ax[2].set_xlabel("change of order a_final - a_settled")
    ax[2].set_ylabel("runout / (H0 / L0)")
    for k in (0, 1):
        ax[k].set_xlabel("grain aspect (^ standing, s lying start; D spheroids, * SH set)")
    for k in ax:
        k.grid(alpha=0.3)
        k.legend(fontsize=6)
    fig.suptitle("3D shape study: channel 8 d, L0 = 12 d, glued floor, mu = 0.4, mu_r = 0.1, 8 replicas a point",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(a.out, dpi=110)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(dict(a1=sets[0][2], a4=[{k: v for k, v in q.items() if k not in ("d_a", "ratio")}
                                              for q in sets[1][2]],
                           correlation_a4_rods=dict(pearson_r=r, ci95=[lo, hi], n=len(x))), f, indent=1)
    print(f"a = 4 rods: runout/(H0/L0) against a_final - a_settled: r = {r:.3f} [{lo:.3f}, {hi:.3f}] over {len(x)}")
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
