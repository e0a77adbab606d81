"""The deposit angle and the runout against rolling resistance, 2D disks and 3D spheres in
the validation's channel, on one chart (docs/validation.md, the repose sections).

    python docs/bench/repose_chart.py results/repose_3d_cpu docs/bench/validation_3d_glued_points.h5 \
        --out docs/bench/repose.png --csv docs/bench/repose_3d_summary.csv

The 3D rows: the sweep's points (results/repose_3d_cpu/points/*/result.json) and the a = 1
point of the 3D glued-floor validation (the sweep's settings at mu_r = 0.1, gathered in the
.h5 by docs/gpu/gather_points.py). The 2D rows: docs/bench/repose_2d_summary.csv.
"""

import argparse
import csv
import json
from pathlib import Path

import h5py
import numpy as np

HERE = Path(__file__).parent
QUANTITIES = ("surface_angle_final", "runout", "H_inf_over_L0", "H0_over_L0", "packing_fraction")


def stats(x) -> dict:
    x = np.asarray(x, dtype=np.float64)
    return dict(mean=float(x.mean()), std=float(x.std(ddof=1)), sem=float(x.std(ddof=1) / np.sqrt(len(x))), n=len(x))


def sweep_rows(folder: Path) -> list:
    rows = []
    for f in sorted(folder.glob("points/*/result.json")):
        rec = json.loads(f.read_text())
        if rec.get("status") != "complete":
            continue
        mu_r = float(next(a for a in rec["argv"] if a.startswith("materials.mu_r=")).split("=")[1])
        reps = rec["replicas"]
        row = {"mu_r": mu_r, "source": f.parent.name, "wall_seconds": rec["results"]["wall_seconds"]}
        for q in QUANTITIES:
            if q in reps:
                row.update({f"{q}_{k}": v for k, v in stats(reps[q]).items()})
            else:
                row.update({f"{q}_{k}": rec["results"][f"{q}_{k}"] for k in ("mean", "std", "sem", "n")})
        rows.append(row)
    return rows


def gathered_rows(path: Path, aspect: float = 1.0) -> list:
    rows = []
    with h5py.File(path, "r") as f:
        for name, g in f["points"].items():
            if float(g.attrs["column_aspect"]) != aspect:
                continue
            row = {"mu_r": float(g.attrs["mu_r"]), "source": f"{path.name}:{name}", "wall_seconds": float("nan")}
            for q in QUANTITIES:
                row.update({f"{q}_{k}": v for k, v in stats(g["replicas"][q][()]).items()})
            rows.append(row)
    return rows


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("sweep", type=Path, help="the 3D repose sweep's folder")
    p.add_argument("gathered", type=Path, nargs="*", help="gathered 3D points files with more mu_r at a = 1")
    p.add_argument("--csv", type=Path, default=None, help="write the 3D rows here")
    p.add_argument("--out", type=Path, default=HERE / "repose.png")
    a = p.parse_args(argv)
    rows3 = sweep_rows(a.sweep) + [r for g in a.gathered for r in gathered_rows(g)]
    rows3.sort(key=lambda r: r["mu_r"])
    if a.csv:
        with open(a.csv, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows3[0]))
            w.writeheader()
            w.writerows(rows3)
    with open(HERE / "repose_2d_summary.csv") as f:
        rows2 = sorted(csv.DictReader(f), key=lambda r: float(r["materials.mu_r"]))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for i, (q, label) in enumerate((("surface_angle_final", "deposit angle (deg)"), ("runout", "(L_inf - L0) / L0"))):
        for rows, key, name in ((rows2, "materials.mu_r", "2D disks"), (rows3, "mu_r", "3D spheres, channel 4 d")):
            x = [float(r[key]) for r in rows]
            ax[i].errorbar(x, [float(r[f"{q}_mean"]) for r in rows], yerr=[float(r[f"{q}_std"]) for r in rows],
                           marker="o", capsize=3, label=name)
        ax[i].set_xlabel("rolling resistance mu_r")
        ax[i].set_ylabel(label)
        ax[i].grid(alpha=0.3)
    ax[0].legend()
    fig.suptitle("a = 1 on a glued floor, mu = 0.4, 8 replicas a point (bars: one standard deviation)")
    fig.tight_layout()
    fig.savefig(a.out, dpi=120)
    for r in rows3:
        print(f"| {r['mu_r']:g} | {r['surface_angle_final_mean']:.1f} +- {r['surface_angle_final_std']:.1f} "
              f"({r['surface_angle_final_sem']:.1f}) | {r['runout_mean']:.2f} +- {r['runout_std']:.2f} | "
              f"{r['H_inf_over_L0_mean']:.2f} +- {r['H_inf_over_L0_std']:.2f} | {r['H0_over_L0_mean']:.3f} | "
              f"{r['packing_fraction_mean']:.3f} | {r['wall_seconds']:.0f} s |")
    print(f"wrote {a.out}" + (f" and {a.csv}" if a.csv else ""))


if __name__ == "__main__":
    main()
