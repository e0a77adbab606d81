"""The main job's time series, from its HDF5 file: `series(path, L0, t_gate)` writes
NAME_series.png with the height profile h(x) at several times after the gate opened, the
front L(t), the orientation fit a(t) and theta*(t), and the coordination and sliding
fraction of the contact network (from /frames/net_*; a glued floor's and a lifted gate's
fixed grains left out of every measure, heights from the bed's top)."""

from __future__ import annotations

import os

import numpy as np

from . import analysis


def _free_masks(f):
    """(free spheres, floor spheres) of a run's file (fixed grains: /model/body_fixed)."""
    body = f["model/sphere_body"][()]
    if "body_fixed" not in f["model"]:
        return np.ones(len(body), bool), np.zeros(len(body), bool)
    fixed = f["model/body_fixed"][()].astype(bool)[body]
    names = np.array(f["model"].attrs["templates"].split(","))
    floor = fixed & (names[f["model/template"][()][body]] == "floor")
    return ~fixed, floor


def profile(x: np.ndarray, r: np.ndarray, L0: float, bins: int = 96, x_max: float = 12.0) -> np.ndarray:
    """h(x) / L0: the highest sphere top in each of `bins` bins of x / L0 over [0, x_max)."""
    b = np.floor(x[:, 0] / L0 / x_max * bins).astype(np.int64)
    ok = (b >= 0) & (b < bins)
    h = np.zeros(bins)
    np.maximum.at(h, b[ok], (x[ok, -1] + r[ok]) / L0)
    return h


def series(path: str, L0: float, t_gate: float, n_profiles: int = 5) -> str:
    import h5py
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with h5py.File(path, "r") as f:
        t = f["frames/time"][()]
        sx_all = f["frames/sphere_x"]
        r_all = f["model/sphere_radius"][()]
        dim = int(f["model"].attrs["dim"])
        free, floor = _free_masks(f)
        r = r_all[free]
        after = np.flatnonzero(t >= t_gate - 1e-9)
        fronts, profiles = np.full(len(t), np.nan), {}
        picks = set(after[np.linspace(0, len(after) - 1, min(n_profiles, len(after))).astype(int)]) if len(after) else set()
        for k in after:
            sx = sx_all[k][:, :dim]
            base = float(np.mean(sx[floor, -1] + r_all[floor])) if floor.any() else 0.0
            x = sx[free].astype(np.float64)
            x[:, -1] -= base
            fronts[k] = (analysis.deposit_extent(x, r)["front"] - L0) / L0
            if k in picks:
                profiles[k] = x
        net = {q: f[f"frames/net_{q}"][()] for q in ("orientation_a", "orientation_theta_star", "z", "sliding_fraction")
               if f"net_{q}" in f["frames"]}
    fig, ax = plt.subplots(2, 2, figsize=(11, 7))
    x_max = float(np.ceil(np.nanmax(fronts, initial=0.0) + 1.5))  # the view: past the farthest front
    bins = int(16 * x_max)
    edges = np.linspace(0, x_max, bins + 1)
    for k in sorted(profiles):
        h = profile(profiles[k], r, L0, bins, x_max)
        ax[0, 0].step(edges[:-1], h, where="post", lw=0.9, label=f"t - t_gate = {t[k] - t_gate:.2f} s")
    ax[0, 0].set(xlabel="x / L0", ylabel="h / L0", title="height profiles")
    ax[0, 0].axvline(1.0, color="0.5", ls=":", lw=0.8)
    ax[0, 0].legend(fontsize=7)
    ax[0, 1].plot(t[after] - t_gate, fronts[after], "C0")
    ax[0, 1].set(xlabel="time since the gate opened, s", ylabel="front (L - L0) / L0", title="front L(t)")
    tt = t - t_gate
    if "orientation_a" in net:
        ax[1, 0].plot(tt, net["orientation_a"], "C0", label="a")
        ax[1, 0].set(xlabel="t - t_gate, s", ylabel="a of P(theta)", title="orientation: a(t) and theta*(t)")
        tw = ax[1, 0].twinx()
        tw.plot(tt, np.degrees(net["orientation_theta_star"]), "C1", lw=0.8, label="theta*")
        tw.set_ylabel("theta*, deg", color="C1")
    if "z" in net:
        ax[1, 1].plot(tt, net["z"], "C0", label="z (grain neighbours)")
        tw = ax[1, 1].twinx()
        tw.plot(tt, net["sliding_fraction"], "C3", lw=0.8)
        tw.set_ylabel("sliding fraction", color="C3")
        ax[1, 1].set(xlabel="t - t_gate, s", ylabel="coordination z", title="contact network")
    for a_ in ax.ravel():
        a_.grid(alpha=0.3)
    fig.tight_layout()
    out = os.path.splitext(path)[0] + "_series.png"
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out
