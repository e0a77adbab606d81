"""Where a large 3D collapse stands, from its checkpoint alone (no simulation built): the
grains' speeds and spins, how many are past given distances and how many of those still
move, the front of the deposit (`analysis.deposit_extent`: the median of strips across a
wide channel, and the single x-projection it replaced), and the share of the fast grains
lying on the floor. It reads only the checkpoint's state and model groups, so it runs on
the GPU machine beside a run that was stopped (the checkpoint of `grainwarp collapse
--checkpoint-every`), where the run's file is too large to bring back.

    python docs/bench/bigcollapse_state.py RUN.ckpt.h5 [--L0 0.24] [--json OUT.json]
"""

import argparse
import json
import os
import sys

import h5py
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))

from grainwarp import analysis  # noqa: E402
from grainwarp.model import quat_rotate_np  # noqa: E402

FAST = 1e-2  # m/s: a grain still moving


def state(path: str, L0: float) -> dict:
    with h5py.File(path, "r") as f:
        if int(f.attrs["dim"]) != 3:
            raise SystemExit(f"{path}: dim = {int(f.attrs['dim'])}; this summary reads 3D checkpoints")
        x, q = f["state/body_x"][()].astype(np.float64), f["state/body_q"][()].astype(np.float64)
        v, w = f["state/body_v"][()].astype(np.float64), f["state/body_w"][()].astype(np.float64)
        t = float(f["state/time"][0])
        sb, off = f["model/sphere_body"][()], f["model/sphere_offset"][()].astype(np.float64)
        r = f["model/sphere_radius"][()].astype(np.float64)
        fixed = f["model/body_inv_mass"][()] == 0.0
    # a checkpoint's rows are the simulation's (re-sorted) numbering; its sphere arrays match them
    free = ~fixed
    sx = x[sb] + quat_rotate_np(q[sb], off)
    keep = free[sb]
    ext = analysis.deposit_extent(sx[keep], r[keep])
    one = analysis.deposit_extent(sx[keep], r[keep], strip=np.inf)
    speed, spin = np.linalg.norm(v[free], axis=1), np.linalg.norm(w[free], axis=1)
    xs, zs = x[free, 0], x[free, 2]
    fast = speed > FAST
    qs = [50, 90, 99, 99.9, 99.99, 100]
    out = {
        "checkpoint": os.path.basename(path), "time": t, "grains": int(free.sum()),
        "speed_quantiles": dict(zip(map(str, qs), np.percentile(speed, qs).tolist())),
        "spin_quantiles": dict(zip(map(str, qs), np.percentile(spin, qs).tolist())),
        "x_quantiles": dict(zip(map(str, qs), np.percentile(xs, qs).tolist())),
        "faster_than": {str(s): int((speed > s).sum()) for s in (1e-3, 1e-2, 1e-1)},
        "fast_on_floor": int((fast & (zs < 1.5 * r.min())).sum()),
        "front_strips_median": ext["front"], "front_strips": len(ext["front_strips"]), "front_iqr": ext["front_iqr"],
        "front_one_strip": one["front"], "front_max": ext["front_max"],
        "runout_strips": (ext["front"] - L0) / L0, "runout_one_strip": (one["front"] - L0) / L0,
        "spheres_beyond_front": ext["detached"],
        "beyond": {str(d): [int((xs > d).sum()), int(((xs > d) & fast).sum())] for d in (1.25 * L0, 2 * L0, 4 * L0, 8 * L0)},
    }
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("checkpoint")
    p.add_argument("--L0", type=float, default=0.24, help="the column's length (m), for the runouts")
    p.add_argument("--json", default=None)
    a = p.parse_args(argv)
    if not os.path.exists(a.checkpoint):
        p.error(f"checkpoint: {a.checkpoint} does not exist")
    out = state(a.checkpoint, a.L0)
    print(json.dumps(out, indent=1))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)
    return out


if __name__ == "__main__":
    main()
