"""P(theta) of the grains' long axes, settled and deposited, pooled over the replicas of
each run, for runs that differ in their start (isotropic, standing, lying) and grain shape:
the seed's claim that the orientation goes to one configuration whatever the start.

    python docs/bench/orientation_compare.py results/shape_2d/points/p-*/run.h5 \
        --json orientation.json --out orientation.png
    python docs/bench/orientation_compare.py gathered.h5 ...   # docs/gpu/gather_points.py's files

For each run (a `grainwarp collapse --replicas` file): theta in [0, 180) deg of every free
grain's axis in the plane of the flow (2D: the plane; 3D: x-z), in each replica's frame at
its gate opening (settled) and in its state when done (/replicas/x_done, q_done: the
deposit); the fit P(theta) = (1 + a cos 2(theta - theta*)) / pi of each replica
(`grainwarp.analysis.fit_orientation`), mean +- sd over the replicas; and the pooled
histograms (18 bins). Runs of the same grains share a row of the chart (rods by aspect,
then disks, ellipses, ...), one polar panel per start. The two-sample distance between the
final histograms of two starts is the total-variation distance 0.5 sum |p - q| of the pooled histograms, with its value
for two halves of the same run's replicas as the noise floor.
"""

import argparse
import json

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from grainwarp import analysis  # noqa: E402
from grainwarp.model import quat_rotate_np, rotate_2d_np  # noqa: E402

BINS = np.linspace(0.0, np.pi, 19)


def _local_axes(q0, axis0, dim):
    """Each grain's long axis in its own frame, from one frame's orientation and world axis."""
    if dim == 2:
        return rotate_2d_np(-np.asarray(q0, np.float64), axis0[:, :2])
    inv = np.asarray(q0, np.float64) * np.array([-1.0, -1.0, -1.0, 1.0])
    return quat_rotate_np(inv, axis0)


def _world_axes(q, local, dim):
    return rotate_2d_np(q, local) if dim == 2 else quat_rotate_np(q, local)


def read_gathered(path):
    """The runs of a file of docs/gpu/gather_points.py (a GPU sweep brought back): each
    point's angles as read() gives them, path "FILE:p-HASH"."""
    runs = []
    with h5py.File(path, "r") as f:
        for key, g in f["points"].items():
            if "orientation" not in g:
                continue
            o = g["orientation"]
            get = lambda name: [o[name][k][()].astype(np.float64) for k in sorted(o[name], key=int)]  # noqa: E731
            runs.append(dict(path=f"{path}:{key}", dim=int(g.attrs["dim"]), aspect=float(g.attrs["aspect"]),
                             grain=str(o.attrs["grain"]), orientation=str(o.attrs["start"]),
                             settled=get("settled"), final=get("final")))
    return runs


def read(path):
    with h5py.File(path, "r") as f:
        dim = int(f.attrs["dim"])
        fixed = f["model/body_fixed"][()].astype(bool)
        n = len(fixed)
        starts = f["model/scene_body_start"][()] if "scene_body_start" in f["model"] else \
            np.linspace(0, n, len(f["replicas/seed"]) + 1).astype(int)
        t = f["frames/time"][()]
        t_gate = f["replicas/t_gate"][()]
        axes_frames = f["frames/axis3"]
        q_done = f["replicas/q_done"][()]
        # each grain's axis in its own frame (frames/axis3 and frames/q of the first frame),
        # turned by its orientation when done (the deposit)
        local = _local_axes(f["frames/q"][0], axes_frames[0][:, : (2 if dim == 2 else 3)], dim)
        settled, final = [], []
        for k in range(len(starts) - 1):
            sl = slice(int(starts[k]), int(starts[k + 1]))
            free = ~fixed[sl]
            i = min(int(np.searchsorted(t, t_gate[k] - 1e-9)), len(t) - 1)  # the frame at its gate opening
            a3 = axes_frames[i, sl][free]
            settled.append(analysis.orientation_angles(a3[:, :2] if dim == 2 else a3))
            final.append(analysis.orientation_angles(_world_axes(q_done[sl][free], local[sl][free], dim)))
        attrs = {k: (v.item() if hasattr(v, "item") else v) for k, v in f.attrs.items()}
    aspect, shape = float(attrs.get("aspect", np.nan)), str(attrs.get("shape", "rod") or "rod")
    return dict(path=path, dim=dim, aspect=aspect, grain=grain_name(shape, aspect, dim),
                orientation=str(attrs.get("orientation", "") or "default"), settled=settled, final=final)


def grain_name(shape, aspect, dim):
    """The row label of a run's grains: "rods 3", "ellipses 3", "disks", ..."""
    if shape == "rod":
        return ("disks" if dim == 2 else "spheres") if aspect == 1 else f"rods {aspect:g}"
    if shape == "spheroid":
        return f"{'ellipses' if dim == 2 else 'spheroids'} {aspect:g}"
    return f"{shape} {aspect:g}"


def hist(thetas):
    h, _ = np.histogram(np.concatenate(thetas), bins=BINS)
    return h / max(1, h.sum())


def fits(thetas):
    f = [analysis.fit_orientation(th) for th in thetas]
    a = np.array([x["a"] for x in f])
    ts = np.array([x["theta_star"] for x in f])  # radians, axial: circular mean of 2 theta*
    mean_ts = 0.5 * np.arctan2(np.mean(np.sin(2 * ts)), np.mean(np.cos(2 * ts)))
    return dict(a_mean=float(a.mean()), a_std=float(a.std(ddof=1)) if len(a) > 1 else 0.0,
                theta_star_deg=float(np.degrees(np.mod(mean_ts, np.pi))))


def tv(p, q):
    return float(0.5 * np.abs(p - q).sum())


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("files", nargs="+")
    p.add_argument("--json", default=None)
    p.add_argument("--out", default="orientation_compare.png")
    a = p.parse_args(argv)
    runs = []
    for f in a.files:
        with h5py.File(f, "r") as h:
            gathered = "points" in h and "model" not in h
        runs += read_gathered(f) if gathered else [read(f)]
    grains = sorted({r["grain"] for r in runs}, key=lambda g: (g.split()[0] != "rods", g.split()[0],
                                                                  float(g.split()[1]) if " " in g else 1.0))
    starts = sorted({r["orientation"] for r in runs})
    table = []
    for r in runs:
        n = len(r["final"])
        half = tv(hist(r["final"][: n // 2]), hist(r["final"][n // 2:])) if n >= 2 else float("nan")
        table.append(dict(path=r["path"], grain=r["grain"], aspect=r["aspect"], start=r["orientation"], replicas=n,
                          grains=int(sum(len(x) for x in r["final"])), settled=fits(r["settled"]),
                          final=fits(r["final"]), final_hist=hist(r["final"]).tolist(), tv_halves=half))
    for g in grains:
        group = [t for t in table if t["grain"] == g]
        for i, t in enumerate(group):
            t["tv_to_other_starts"] = {u["start"]: tv(np.array(t["final_hist"]), np.array(u["final_hist"]))
                                       for u in group if u is not t}
    for t in table:
        print(f"{t['grain']:>11} start {t['start']:>9}: settled a {t['settled']['a_mean']:.2f} +- "
              f"{t['settled']['a_std']:.2f} theta* {t['settled']['theta_star_deg']:.1f}; final a "
              f"{t['final']['a_mean']:.2f} +- {t['final']['a_std']:.2f} theta* {t['final']['theta_star_deg']:.1f}; "
              f"TV to other starts {json.dumps({k: round(v, 3) for k, v in t.get('tv_to_other_starts', {}).items()})}"
              f", halves {t['tv_halves']:.3f}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(table, f, indent=1)
    fig, axes = plt.subplots(len(grains), len(starts), subplot_kw=dict(projection="polar"),
                             figsize=(3.0 * len(starts), 2.6 * len(grains)), squeeze=False)
    centres = 0.5 * (BINS[1:] + BINS[:-1])
    for r, t in zip(runs, table):
        ax = axes[grains.index(t["grain"]), starts.index(t["start"])]
        for thetas, colour, lab in ((r["settled"], "C0", "settled"), (r["final"], "C3", "deposit")):
            h = hist(thetas) / (BINS[1] - BINS[0])
            ax.bar(np.concatenate([centres, centres + np.pi]), np.concatenate([h, h]), width=BINS[1] - BINS[0],
                   color=colour, alpha=0.45, label=lab)
        ax.set_title(f"{t['grain']}, {t['start']}: a {t['final']['a_mean']:.2f}, "
                     f"theta* {t['final']['theta_star_deg']:.0f}", fontsize=7)
        ax.set_yticklabels([])
        ax.tick_params(labelsize=6)
    used = {(grains.index(t["grain"]), starts.index(t["start"])) for t in table}
    for i in range(len(grains)):
        for j in range(len(starts)):
            if (i, j) not in used:
                axes[i, j].set_axis_off()
    axes[0, 0].legend(fontsize=6, loc="lower left")
    fig.tight_layout()
    fig.savefig(a.out, dpi=110)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
