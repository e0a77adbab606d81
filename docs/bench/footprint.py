"""Device memory of the benchmark column (`grainwarp bench`'s packed rods of 5 spheres) by
holder and by array, per rod: what `Simulation.memory_bytes` counts, after one step and
`fit_capacity` (as the bench and the main job do). The bytes do not depend on the device
(the same contacts on the CPU and a GPU), so the CPU measures the GPU's footprint: all of
it but the batch's warm-start copy (snapshot_warm), which a GPU keeps in host memory.

    python docs/bench/footprint.py 20000 200000 --out docs/bench/footprint.json
"""

import argparse
import json

from grainwarp import Simulation, SolverSettings
from grainwarp.scenes import packed_column


def footprint(n: int) -> dict:
    b, _, _ = packed_column(n)
    m = b.finalize("cpu", overlap_tol=float("inf"))
    sim = Simulation(m, dt=2e-4, solver=SolverSettings(tol=0.0, max_iter=2, stop="change"), capacity=3 * m.n_spheres)
    sim.step(1)
    guess = sim.memory_bytes()
    sim.fit_capacity()
    contacts = int(sim.contacts.count.numpy()[0])
    arrays = sim.memory_by_array()
    mem = sim.memory_bytes()
    gpu = sum(v for k, v in mem.items() if k != "snapshot_warm")
    return dict(rods=n, spheres=m.n_spheres, contacts=contacts, capacity=sim.contacts.capacity,
                memory_bytes=mem, total=sum(mem.values()), before_fit_total=sum(guess.values()),
                gpu_device_bytes=gpu, gib_per_million_rods=sum(mem.values()) / n * 1e6 / 2**30,
                gpu_gib_per_million_rods=gpu / n * 1e6 / 2**30, arrays=arrays)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("sizes", nargs="+", type=int)
    p.add_argument("--out", default=None)
    a = p.parse_args()
    rows = [footprint(n) for n in a.sizes]
    for r in rows:
        n = r["rods"]
        print(f"{n} rods, {r['contacts']} contacts ({r['contacts'] / n:.2f} per rod), capacity {r['capacity']}: "
              f"{r['total'] / n:.0f} B per rod = {r['gib_per_million_rods']:.2f} GiB per million rods "
              f"(at 3 contacts per sphere of capacity: {r['before_fit_total'] / n:.0f} B per rod); on a GPU "
              f"(warm-start copy in host memory) {r['gpu_device_bytes'] / n:.0f} B per rod = "
              f"{r['gpu_gib_per_million_rods']:.2f} GiB per million rods")
        print("  " + ", ".join(f"{k} {v / n:.0f}" for k, v in r["memory_bytes"].items()))
        top = sorted(r["arrays"].items(), key=lambda kv: -kv[1])[:12]
        print("  largest arrays (B per rod): " + ", ".join(f"{k} {v / n:.0f}" for k, v in top))
    if a.out:
        with open(a.out, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
