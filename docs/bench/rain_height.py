"""How high the 3D shape study's rains start: the top of the highest grain at t = 0 for the
lattice and the random rain (`--rain random`), and the time to build one replica's
column, for the study's points (docs/bench/shape_3d_cpu.toml and shape_3d_random_rain.toml:
channel 4 cm, L0 6 cm, a = 1, glued floor, 5 mm +- 20 %, isotropic rain), over the eight
replicas' seeds (mean +- sd).

    python docs/bench/rain_height.py
"""

import time
import warnings

import numpy as np

from grainwarp import collapse

BASE = ["--dim", "3", "--size-spread", "0.2", "--L0", "0.06", "--width", "0.04", "--column-aspect", "1",
        "--floor", "glued", "--floor-length", "0.4", "--orientation", "isotropic", "--out", "/tmp/rain_height.h5"]
POINTS = [("rods 3, lattice", ["--aspect", "3", "--spheres", "5"]),
          ("rods 3, random", ["--aspect", "3", "--spheres", "5", "--rain", "random"]),
          ("rods 6, lattice", ["--aspect", "6", "--spheres", "11"]),
          ("rods 6, random, packing 0.32", ["--aspect", "6", "--spheres", "11", "--rain", "random", "--packing", "0.32"])]


def main():
    warnings.simplefilter("ignore")
    print("| point | grains | rain top, m | build, s |\n|---|---|---|---|")
    for name, extra in POINTS:
        tops, secs = [], []
        for seed in range(8):
            a = collapse.parse(BASE + extra + ["--seed", str(seed)])
            t = time.perf_counter()
            sim, _ = collapse.build(a)
            secs.append(time.perf_counter() - t)
            st = sim.state.numpy()
            free = ~sim.model.body_fixed
            tops.append(float(st["x"][free, -1].max()))
            n = int(free.sum())
        print(f"| {name} | {n} | {np.mean(tops):.3f} +- {np.std(tops, ddof=1):.3f} | "
              f"{np.mean(secs):.2f} +- {np.std(secs, ddof=1):.2f} |", flush=True)


if __name__ == "__main__":
    main()
