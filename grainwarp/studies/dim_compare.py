"""Cost of a 2D column collapse against a 3D one with the same grains (a thin slab).

Runs the main job twice in one process, on one device: the planar column (`--dim 2`, rods
of disks) and a 3D slab of the same rods (spheres), the same number of grains, the same
L0, a channel one lattice cell (1.02 grain lengths) wide, so that the 3D column is one
grain thick. Both run to rest with the same solver settings. Writes
OUT (default results/dim_compare.json) and prints steps per second, time per contact-iteration and the
ratios.

    grainwarp study dim_compare --out docs/dim_compare.json     # 300 rods, CPU
    grainwarp study dim_compare --grains 1000 --device cuda:0
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

from ..checks import Parser
from .. import collapse


def main(argv=None):
    p = Parser(prog="grainwarp study dim_compare", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--grains", type=int, default=300)
    p.add_argument("--L0", type=float, default=0.12)
    p.add_argument("--device", default="cpu")
    p.add_argument("--out", default="results/dim_compare.json")
    p.add_argument("--settle-max", type=float, default=0.8, help="longest settling time, s")
    p.add_argument("--run-max", type=float, default=1.2, help="longest run after the gate opens, s")
    a = p.parse_args(argv)
    aspect, d, spheres = 3.0, 0.005, 3
    common = ["--grains", str(a.grains), "--L0", str(a.L0), "--aspect", str(aspect), "--diameter", str(d),
              "--spheres", str(spheres), "--device", a.device, "--quiet",
              "--settle-max", str(a.settle_max), "--run-max", str(a.run_max)]
    runs = {}
    for dim, extra in ((2, []), (3, ["--width", str(1.02 * aspect * d)])):
        out = os.path.join(os.path.dirname(os.path.abspath(a.out)), f"dim_compare_{dim}d.h5")
        t0 = time.perf_counter()
        res = collapse.main(common + ["--dim", str(dim), "--out", out] + extra)
        res["process_seconds"] = time.perf_counter() - t0
        res["seconds_per_contact_iteration"] = 1.0 / res["contact_iterations_per_second"]
        runs[f"{dim}d"] = res
    r2, r3 = runs["2d"], runs["3d"]
    summary = {
        "date": time.strftime("%Y-%m-%d"),
        "machine": f"{platform.processor() or platform.machine()} ({os.cpu_count()} cores)",
        "device": a.device,
        "command": "grainwarp study dim_compare " + " ".join(argv or []),
        "steps_per_second_ratio_2d_over_3d": r2["steps_per_second"] / r3["steps_per_second"],
        "contact_iteration_cost_ratio_3d_over_2d": r3["seconds_per_contact_iteration"] / r2["seconds_per_contact_iteration"],
        "runs": {k: {f: v[f] for f in ("steps", "wall_seconds", "steps_per_second", "contact_iterations_per_second",
                                       "seconds_per_contact_iteration", "stats_contacts_mean", "stats_iterations_mean",
                                       "runout", "H_inf_over_L0", "column_aspect_H0_over_L0", "orientation_a_final")}
                 for k, v in runs.items()},
    }
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    with open(a.out, "w") as fh:
        json.dump(summary, fh, indent=1)
    print(f"\n{'':4s} {'steps':>6s} {'wall s':>7s} {'steps/s':>8s} {'contacts':>8s} {'sweeps':>7s} {'ns/contact-it':>13s}")
    for k, v in summary["runs"].items():
        print(f"{k:4s} {v['steps']:6d} {v['wall_seconds']:7.1f} {v['steps_per_second']:8.1f} {v['stats_contacts_mean']:8.0f} "
              f"{v['stats_iterations_mean']:7.1f} {1e9 * v['seconds_per_contact_iteration']:13.0f}")
    print(f"2D steps/s over 3D: {summary['steps_per_second_ratio_2d_over_3d']:.2f}; "
          f"3D cost per contact-iteration over 2D: {summary['contact_iteration_cost_ratio_3d_over_2d']:.2f}")
    print(f"wrote {a.out}")
    return summary

