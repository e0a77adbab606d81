"""What a column of shaped grains costs to simulate, per grain, against a sphere column.

Runs the main job (`grainwarp collapse`: rain, settle, open the gate, run to rest)
once per grain shape, in one process on one device, all with the same number of grains,
the same box, time step and solver, and reports the cost per grain-step and per
sphere-step relative to the column of spheres.

    grainwarp study shape_cost --out docs/shape_cost.json     # about 10 minutes on 2 CPU cores

Shapes: spheres of the rod's volume-equivalent diameter; rods of aspect 3 with 3 and 5
spheres; the spheroid clump of aspect 3 with 5 spheres; a set of 8 random
spherical-harmonic grains (elongation 0.7, flatness 0.8) fitted with 10 and 30 spheres.
Writes OUT (default results/shape_cost.json).
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from ..checks import Parser
from .. import collapse, shapes


def main(argv=None):
    p = Parser(prog="grainwarp study shape_cost", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--grains", type=int, default=300)
    p.add_argument("--device", default="cpu")
    p.add_argument("--out", default="results/shape_cost.json")
    p.add_argument("--settle-max", type=float, default=0.8, help="longest settling time, s")
    p.add_argument("--run-max", type=float, default=1.2, help="longest run after the gate opens, s")
    p.add_argument("--only", default=None, help="comma-separated subset of the case names")
    a = p.parse_args(argv)
    d = 0.005
    d_eq = (6 * shapes.rod(3.0, d, n_spheres=3).volume / np.pi) ** (1 / 3)
    cases = {
        "spheres": ["--aspect", "1", "--diameter", f"{d_eq:.6g}", "--spheres", "1"],
        "rod 3": ["--spheres", "3"],
        "rod 5": ["--spheres", "5"],
        "spheroid 5": ["--shape", "spheroid", "--spheres", "5"],
        "SH 10": ["--shape", "sh", "--spheres", "10"],
        "SH 30": ["--shape", "sh", "--spheres", "30"],
    }
    if a.only:
        cases = {k: v for k, v in cases.items() if k in a.only.split(",")}
    runs = os.path.join(os.path.dirname(os.path.abspath(a.out)), "shape_cost")
    os.makedirs(runs, exist_ok=True)
    rows = {}
    for name, extra in cases.items():
        t0 = time.perf_counter()
        argv_case = ["--grains", str(a.grains), "--device", a.device, "--quiet", "--settle-max", str(a.settle_max),
                     "--run-max", str(a.run_max), "--out", os.path.join(runs, f"{name.replace(' ', '_')}.h5")] + extra
        r = collapse.main(argv_case)
        steps, wall = r["steps"], r["wall_seconds"]
        rows[name] = dict(
            args=" ".join(extra), steps=steps, wall_seconds=wall, setup_seconds=time.perf_counter() - t0 - wall,
            spheres_per_grain=r["n_spheres_total"] / r["n_grains"],
            us_per_grain_step=1e6 * wall / (steps * r["n_grains"]),
            us_per_sphere_step=1e6 * wall / (steps * r["n_spheres_total"]),
            contacts_per_grain=r["stats_contacts_mean"] / r["n_grains"],
            sweeps_per_step=r["stats_iterations_mean"],
            ns_per_contact_iteration=1e9 / r["contact_iterations_per_second"],
            simulated_per_wall=r["simulated_seconds"] / wall,
            runout=r["runout"], H_inf_over_L0=r["H_inf_over_L0"], H0_over_L0=r["column_aspect_H0_over_L0"],
            at_rest=r["at_rest"])
        print(f"--- {name}: {rows[name]['us_per_grain_step']:.1f} us per grain-step", flush=True)
    base = rows.get("spheres")
    print("\n| grains | spheres/grain | steps | wall s | us per grain-step | x spheres | us per sphere-step | "
          "contacts/grain | sweeps/step | ns per contact-iteration | runout | H_inf/L0 |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name, r in rows.items():
        ratio = r["us_per_grain_step"] / base["us_per_grain_step"] if base else float("nan")
        r["cost_vs_spheres"] = ratio
        print(f"| {name} | {r['spheres_per_grain']:g} | {r['steps']} | {r['wall_seconds']:.1f} | {r['us_per_grain_step']:.1f} | "
              f"{ratio:.2f} | {r['us_per_sphere_step']:.2f} | {r['contacts_per_grain']:.2f} | {r['sweeps_per_step']:.1f} | "
              f"{r['ns_per_contact_iteration']:.0f} | {r['runout']:.2f} | {r['H_inf_over_L0']:.2f} |")
    os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
    with open(a.out, "w") as f:
        json.dump(dict(grains=a.grains, device=a.device, d_eq=d_eq, rows=rows), f, indent=1)
    print(f"wrote {a.out}")
    return rows

