"""The markdown rows of docs/validation.md's sweep tables, from finished sweep points.

    python docs/bench/points_table.py results/dimension results/dimension_walls
    python docs/bench/points_table.py results/shape_2d_a4 --orientation docs/bench/shape_2d_a4_orientation.json
    python docs/bench/points_table.py --gathered points.h5 sweep.csv   # a GPU sweep brought back by gather_points.py

Per point (each `OUT/points/p-*/result.json` with its run.h5; unfinished points skipped):
dimension, width, mu_wall, grains (spheres) per replica, settled H0/L0, packing, runout and
H_inf / L0 (mean +- sd over the replicas), runout / (H0/L0) (mean of each replica's ratio),
the P(theta) fits' a settled and deposited (mean +- sd) with the deposit's theta* (circular
mean of 2 theta*, degrees), replicas at rest, steps, run wall time, and wall seconds per
simulated second (steps x dt) of the ensemble. With --orientation (the JSON of
orientation_compare.py): each point's grains and rain first, and last its total-variation
distances to the other starts, with its noise floor in brackets.
"""

import argparse
import glob
import json
import os

import h5py
import numpy as np


def _cells(at, r, s, steps, wall):
    """The columns shared by both sources: at, the run's attributes; r, its /replicas table
    (arrays); s, the ensemble's H0_over_L0, packing_fraction, runout, H_inf_over_L0 (means)
    with runout_std, H_inf_over_L0_std and at_rest (replicas at rest)."""
    dim, g, sph, dt = int(at["dim"]), int(at["grains"]), int(at["spheres"]), float(at["dt"])
    a_set, a_fin, ts = (np.asarray(r[k]) for k in ("orientation_a_settled", "orientation_a_final",
                                                    "orientation_theta_star_final"))
    ratio = np.asarray(r["runout"]) / np.asarray(r["H0_over_L0"])
    width = "-" if dim == 2 else f"{float(at['width']) * 1e3:.1f} mm"
    theta = np.degrees(np.mod(0.5 * np.arctan2(np.sin(2 * ts).mean(), np.cos(2 * ts).mean()), np.pi))
    return [f"{dim}D", width, f"{float(at['mu_wall']):g}", f"{g} ({g * sph:,})", f"{s['H0_over_L0']:.2f}",
            f"{s['packing_fraction']:.3f}", f"{s['runout']:.3f} +- {s['runout_std']:.3f}",
            f"{s['H_inf_over_L0']:.2f} +- {s['H_inf_over_L0_std']:.2f}",
            f"{ratio.mean():.2f} +- {ratio.std(ddof=1):.2f}",
            f"{a_set.mean():.2f} +- {a_set.std(ddof=1):.2f}", f"{a_fin.mean():.2f} +- {a_fin.std(ddof=1):.2f}, {theta:.0f}",
            f"{s['at_rest']}/{len(ratio)}", f"{int(steps):,}", f"{wall:.0f} s", f"{wall / (steps * dt):.0f}"]


def row(rj, tv=None):
    x = json.load(open(rj))["results"]
    with h5py.File(os.path.join(os.path.dirname(rj), "run.h5"), "r") as f:
        at = dict(f.attrs)
        r = {k: v[()] for k, v in f["replicas"].items() if isinstance(v, h5py.Dataset)}
    s = {k: x[f"{k}_mean"] for k in ("H0_over_L0", "packing_fraction", "runout", "H_inf_over_L0")}
    s.update(runout_std=x["runout_std"], H_inf_over_L0_std=x["H_inf_over_L0_std"],
             at_rest=int(round(x["at_rest_mean"] * len(r["runout"]))))
    cells = _cells(at, r, s, float(x["steps"]), float(x["wall_seconds"]))
    if tv is not None:
        t = tv.get(os.path.basename(os.path.dirname(rj)))
        other = ", ".join(f"{k} {v:.2f}" for k, v in sorted(t.get("tv_to_other_starts", {}).items())) if t else ""
        cells.append(f"{other or '-'} ({t['tv_halves']:.2f})" if t else "-")
        cells = [t["grain"] if t else "-", t["start"] if t else "-"] + cells
    return "| " + " | ".join(cells) + " |"


def gathered_row(g, x):
    """A row as row()'s (without the TV column) from a point of docs/gpu/gather_points.py's
    file (its attributes and /replicas) and the point's line of the sweep's sweep.csv, x
    (steps and wall seconds). The means are the replicas' own."""
    r = {k: v[()] for k, v in g["replicas"].items()}
    s = {k: float(np.mean(r[k])) for k in ("H0_over_L0", "packing_fraction", "runout", "H_inf_over_L0")}
    s.update(runout_std=float(np.std(r["runout"], ddof=1)), H_inf_over_L0_std=float(np.std(r["H_inf_over_L0"], ddof=1)),
             at_rest=int(np.sum(r["at_rest"])))
    return "| " + " | ".join(_cells(g.attrs, r, s, float(x["steps"]), float(x["wall_seconds"]))) + " |"


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("sweeps", nargs="+", help="sweep output folders (with --gathered: the gathered H5 and its sweep.csv)")
    p.add_argument("--gathered", action="store_true", help="read gather_points.py's H5 and the sweep's CSV")
    p.add_argument("--orientation", default=None, help="orientation_compare.py's JSON, for the TV column")
    a = p.parse_args(argv)
    tv = None
    if a.orientation:
        tv = {os.path.basename(os.path.dirname(t["path"])): t for t in json.load(open(a.orientation))}
    head = ["dim", "width", "mu_wall", "grains (spheres) per replica", "settled a", "packing", "runout", "H_inf / L0",
            "runout / (H0/L0)", "settled a of P(theta)", "deposit a, theta*", "at rest", "steps", "wall",
            "s per simulated s"]
    if tv is not None:
        head = ["grains", "rain"] + head + ["TV to the other starts (noise)"]
    if a.gathered:
        head = ["grains, start"] + head
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    if a.gathered:
        import csv

        h5, table = a.sweeps
        lines = {f"p-{x['point']}": x for x in csv.DictReader(open(table))}
        with h5py.File(h5, "r") as f:
            for k, g in f["points"].items():
                if g.attrs.get("status") == "complete":
                    print(f"| {g.attrs['shape']} {g.attrs['aspect']:g}, {g.attrs['orientation']} " + gathered_row(g, lines[k]))
        return
    for s in a.sweeps:
        for rj in sorted(glob.glob(os.path.join(s, "points", "p-*", "result.json"))):
            if json.load(open(rj))["results"].get("status") == "complete":
                print(row(rj, tv))


if __name__ == "__main__":
    main()
