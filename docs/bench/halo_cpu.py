"""Halos of a slab decomposition of the packed rod column at release (t = 0), on the CPU:
the contacts found by `Simulation.detect`, cut into P equal-count slabs along x
(`grainwarp.decomposition.slab_halos`). The input of docs/scaling.md that needs no GPU;
`grainwarp study million --halo-slabs` measures the same during the collapse.

    python docs/bench/halo_cpu.py --rods 100000,1000000 --json docs/bench/halo_cpu.json
"""

import argparse
import json
import time

import grainwarp as gw
from grainwarp.decomposition import slab_halos
from grainwarp.scenes import packed_column


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--rods", default="100000,1000000")
    p.add_argument("--slabs", default="2,4,8,16")
    p.add_argument("--json", default=None)
    a = p.parse_args()
    out = dict(date=time.strftime("%Y-%m-%d"), device="cpu", sizes=[])
    for n in [int(float(t)) for t in a.rods.split(",")]:
        b, walls, geo = packed_column(n)
        model = b.finalize("cpu", overlap_tol=float("inf"))
        sim = gw.Simulation(model, dt=2e-4, capacity=int(2.2 * model.n_spheres) + 64)
        c = sim.detect()
        x = sim.state.numpy()["x"][:, 0]
        row = dict(rods=n, contacts=int(c["body_a"].shape[0]), length=float(geo["L0"]), layers=geo["layers"], slabs=[])
        for P in [int(t) for t in a.slabs.split(",")]:
            h = slab_halos(x, c["body_a"], c["body_b"], P)
            h["slab_width"] = float(geo["L0"]) / P
            row["slabs"].append(h)
            print(f"{n} rods, {P:2d} slabs ({h['slab_width'] * 100:.1f} cm): halo max {h['halo_max']} grains "
                  f"({h['halo_max'] / (n / P):.2%} of a slab's), {h['bytes_per_sweep_max'] / 1e6:.2f} MB per sweep, "
                  f"cross contacts {h['cross_contacts']}, largest share of contacts {h['contacts_held_max_fraction']:.4f}",
                  flush=True)
        out["sizes"].append(row)
        if a.json:
            with open(a.json, "w") as f:
                json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
