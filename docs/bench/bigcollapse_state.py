"""Where a large 3D collapse stands, from its checkpoint or its finished output alone (no
simulation built): the grains' speeds and spins, how many are past given distances and how
many of those still move, the front of the deposit (`analysis.deposit_extent`: the median
of strips across a wide channel, and the single x-projection it replaced), the share of the
fast grains lying on the floor, and the height profile (the top of the spheres in bins of
1 cm along the channel: the median and 90th percentile over strips 0.1 m wide across it).
It reads only the file's state and model groups, so it runs on the GPU machine beside the
run (a stopped run's checkpoint, `grainwarp collapse --checkpoint-every`, or a finished
run's RUN.h5, whose `results` it copies too), where those files are too large to bring back.

    python docs/bench/bigcollapse_state.py RUN.ckpt.h5|RUN.h5 [--L0 0.24] [--json OUT.json]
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


PROFILE_BIN, PROFILE_STRIP = 0.01, 0.1  # m: along the channel, across it


def read(path: str) -> dict:
    """The grains' state, model and time of a checkpoint (the simulation's re-sorted
    numbering, its sphere arrays matching) or of a finished run's file (build order), and
    a finished run's results."""
    with h5py.File(path, "r") as f:
        if int(f.attrs["dim"]) != 3:
            raise SystemExit(f"{path}: dim = {int(f.attrs['dim'])}; this summary reads 3D runs")
        if "state" in f:  # a checkpoint
            g, names, t = f["state"], ("body_x", "body_q", "body_v", "body_w"), float(f["state/time"][0])
            fixed, results = f["model/body_inv_mass"][()] == 0.0, None
        elif "final" in f:  # a finished RUN.h5
            g, names, t = f["final"], ("x", "q", "v", "w"), float(f["final"].attrs["time"])
            fixed = f["model/body_fixed"][()].astype(bool)
            results = {k: (v.item() if hasattr(v, "item") else v) for k, v in f["results"].attrs.items()}
        else:
            raise SystemExit(f"{path}: neither a checkpoint (no 'state' group) nor a finished run (no 'final' group)")
        x, q, v, w = (g[n][()].astype(np.float64) for n in names)
        sb, off = f["model/sphere_body"][()], f["model/sphere_offset"][()].astype(np.float64)
        r = f["model/sphere_radius"][()].astype(np.float64)
    return dict(x=x, q=q, v=v, w=w, t=t, sb=sb, off=off, r=r, fixed=fixed, results=results)


def height_profile(sx: np.ndarray, r: np.ndarray) -> list:
    """[x of the bin's start, median, 90th percentile of the strips' heights, spheres] per
    PROFILE_BIN along x, out to the farthest sphere; a strip with no sphere in the bin
    counts as height 0."""
    top, n_strips = sx[:, 2] + r, int(np.floor(sx[:, 1].max() / PROFILE_STRIP)) + 1
    ix = np.floor(sx[:, 0] / PROFILE_BIN).astype(np.int64)
    iy = np.clip(np.floor(sx[:, 1] / PROFILE_STRIP).astype(np.int64), 0, n_strips - 1)
    h = np.zeros((ix.max() + 1, n_strips))
    np.maximum.at(h, (ix, iy), top)
    n = np.bincount(ix, minlength=len(h))
    return [[i * PROFILE_BIN, float(np.median(h[i])), float(np.percentile(h[i], 90)), int(n[i])]
            for i in range(len(h)) if n[i]]


def state(path: str, L0: float) -> dict:
    d = read(path)
    x, q, v, w, sb, off, r = (d[k] for k in ("x", "q", "v", "w", "sb", "off", "r"))
    free = ~d["fixed"]
    sx = x[sb] + quat_rotate_np(q[sb], off)
    keep = free[sb]
    ext = analysis.deposit_extent(sx[keep], r[keep])
    one = analysis.deposit_extent(sx[keep], r[keep], strip=np.inf)
    speed, spin = np.linalg.norm(v[free], axis=1), np.linalg.norm(w[free], axis=1)
    xs, zs = x[free, 0], x[free, 2]
    fast = speed > FAST
    qs = [50, 90, 99, 99.9, 99.99, 100]
    out = {
        "file": os.path.basename(path), "time": d["t"], "grains": int(free.sum()),
        "speed_quantiles": dict(zip(map(str, qs), np.percentile(speed, qs).tolist())),
        "spin_quantiles": dict(zip(map(str, qs), np.percentile(spin, qs).tolist())),
        "x_quantiles": dict(zip(map(str, qs), np.percentile(xs, qs).tolist())),
        "faster_than": {str(s): int((speed > s).sum()) for s in (1e-3, 1e-2, 1e-1)},
        "fast_on_floor": int((fast & (zs < 1.5 * r.min())).sum()),
        "fast_height_median": float(np.median(zs[fast])) if fast.any() else None,
        "front_strips_median": ext["front"], "front_strips": len(ext["front_strips"]), "front_iqr": ext["front_iqr"],
        "front_one_strip": one["front"], "front_max": ext["front_max"],
        "runout_strips": (ext["front"] - L0) / L0, "runout_one_strip": (one["front"] - L0) / L0,
        "spheres_beyond_front": ext["detached"],
        "beyond": {str(d): [int((xs > d).sum()), int(((xs > d) & fast).sum())] for d in (1.25 * L0, 2 * L0, 4 * L0, 8 * L0)},
        "height_profile": height_profile(sx[keep], r[keep]),
    }
    if d["results"] is not None:
        out["results"] = d["results"]
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("file", help="a checkpoint (RUN.ckpt.h5) or a finished run (RUN.h5)")
    p.add_argument("--L0", type=float, default=0.24, help="the column's length (m), for the runouts")
    p.add_argument("--json", default=None)
    a = p.parse_args(argv)
    if not os.path.exists(a.file):
        p.error(f"file: {a.file} does not exist")
    out = state(a.file, a.L0)
    print(json.dumps({k: v for k, v in out.items() if k not in ("height_profile", "results")}, indent=1, default=str))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1, default=str)
    return out


if __name__ == "__main__":
    main()
