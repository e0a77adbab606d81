"""Answers from states: runout, deposit height, orientation statistics."""

from __future__ import annotations

import numpy as np


def orientation_angles(axes: np.ndarray, plane=None) -> np.ndarray:
    """Angle theta in [0, pi) of each grain axis projected on a plane (default: the
    vertical x-z plane of the flow in 3D, the x-y plane itself for 2D axes (n, 2)),
    measured from the first axis of the plane. Grains whose axis is (nearly) normal to
    the plane carry no angle and are dropped."""
    a = np.asarray(axes, dtype=np.float64)
    if plane is None:
        plane = (0, 1) if a.shape[1] == 2 else (0, 2)
    u, v = a[:, plane[0]], a[:, plane[1]]
    keep = np.hypot(u, v) > 1e-6
    return np.mod(np.arctan2(v[keep], u[keep]), np.pi)


def fit_orientation(theta: np.ndarray) -> dict:
    """Fit P(theta) = (1/2pi)(1 + a cos 2(theta - theta*)) from second moments.

    With C = <cos 2 theta>, S = <sin 2 theta>: a = 2 sqrt(C^2 + S^2) and
    theta* = atan2(S, C) / 2 (moment estimates, exact for the model density). The
    standard error of a for n independent angles is about sqrt(2 / n). The model is a
    density only for a <= 1; the estimate runs up to 2 (all grains at one angle), and
    a > 1 says the distribution is more peaked than the model (common for 2D rods
    deposited flat)."""
    theta = np.asarray(theta, dtype=np.float64)
    if len(theta) == 0:
        return {"a": float("nan"), "theta_star": float("nan"), "n": 0, "a_stderr": float("nan")}
    C = float(np.mean(np.cos(2 * theta)))
    S = float(np.mean(np.sin(2 * theta)))
    return {
        "a": 2.0 * float(np.hypot(C, S)),
        "theta_star": float(np.mod(0.5 * np.arctan2(S, C), np.pi)),
        "n": int(len(theta)),
        "a_stderr": float(np.sqrt(2.0 / len(theta))),
    }


def deposit_extent(sphere_x: np.ndarray, sphere_r: np.ndarray, max_gap: float | None = None) -> dict:
    """Extent of the deposit along the flow (x) and its height (the last coordinate: z in
    3D, y in 2D).

    front: end of the connected deposit. The x-intervals [x - r, x + r] of the spheres are
    merged from the smallest x on; a gap wider than max_gap (default: the mean sphere
    diameter) ends the deposit, so grains that rolled away alone do not count.
    front_max: the largest x + r of any sphere. height: the largest z + r.
    """
    x = np.asarray(sphere_x, dtype=np.float64)
    r = np.asarray(sphere_r, dtype=np.float64)
    if max_gap is None:
        max_gap = 2.0 * float(r.mean())
    lo = x[:, 0] - r
    hi = x[:, 0] + r
    order = np.argsort(lo, kind="stable")
    reach = np.maximum.accumulate(hi[order])
    gaps = lo[order][1:] - reach[:-1]
    cut = np.nonzero(gaps > max_gap)[0]
    front = float(reach[cut[0]]) if len(cut) else float(reach[-1])
    return {"front": front, "front_max": float(hi.max()), "height": float((x[:, -1] + r).max()),
            "detached": int(len(x) - (cut[0] + 1 if len(cut) else len(x)))}


def solid_fraction_field(model, state, lo, hi, cells, sub: int = 4) -> np.ndarray:
    """Solid fraction of the packing in each cell of a regular grid over [lo, hi] with
    `cells` cells per axis (dim entries each), overlaps between a grain's spheres (and
    between grains) counted once: `grainwarp.union.solid_fraction` on the world spheres
    of `state` (a State or the dict of State.numpy()). In 2D it is the area fraction of
    the disks. Porosity, for fluid coupling, is 1 minus it."""
    from .union import solid_fraction

    st = state if isinstance(state, dict) else state.numpy()
    sx = model.sphere_world(st["x"], st["q"])
    return solid_fraction(sx, model.sphere_radius.numpy().copy(), lo, hi, cells, sub)
