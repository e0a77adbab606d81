"""Ensembles: several independent scenes in one model, stepped together.

    b = ModelBuilder.combine([scene_builder(seed) for seed in seeds])
    sim = Simulation(b.finalize("cuda:0"), dt)
    sim.step(1000)
    sim.scene_state(3)            # scene 3's bodies
    sim.stats.scene(3).summary()  # its per-step statistics

How the scenes stay apart (docs/method.md, "Ensembles"): a sphere meets only spheres and
walls of its own scene in detection; each scene keeps its own sweep count, stopping test
and statistics, and a scene that has converged stops changing while the others sweep on.
Contacts are listed in the same order a scene would list them alone (each sphere's pairs
sorted by partner, `kernels/detection.order_sphere_contacts`) and the per-body sums run
over the same entries in the same order, so scene k's results are bit-identical to
those of the same scene run alone on the same device (tests/test_ensemble.py).

The hash grid sees each scene shifted apart (`grid_shifts`; the contacts are computed
from the unshifted positions): without the shift every query would visit the spheres of
all n scenes at the same place.
"""

from __future__ import annotations

import numpy as np

from .kernels.enums import Stat

# per-step statistics merged over the scenes of a batch (what the run-time guards see):
# counts add up, maxima are maxima
_INT_MAX = (Stat.ITERATIONS, Stat.NEEDED, Stat.COLORS)


def grid_shifts(model, cell_width: float) -> np.ndarray:
    """(n_scenes, 3) shifts of the scenes' hash-grid points. 3D: along the axis on which
    the scenes' initial spheres are narrowest, by twice that extent plus four cells, in
    whole cells (grains that spread farther only share cells with another scene, which
    costs time, never a wrong contact). 2D: scene s in grid layer s (z = s cells), whatever
    the disks do in the plane."""
    k = model.n_scenes
    out = np.zeros((k, 3))
    if k == 1:
        return out
    if model.dim == 2:
        out[:, 2] = np.arange(k) * cell_width
        return out
    x = model.sphere_world(model.x0, model.q0)
    r = model.sphere_radius.numpy()
    ext = np.zeros(3)
    for s in range(k):
        sl = model.scene_spheres(s)
        ext = np.maximum(ext, (x[sl] + r[sl, None]).max(0) - (x[sl] - r[sl, None]).min(0))
    axis = int(np.argmin(ext))
    spacing = np.ceil((2.0 * ext[axis] + 4.0 * cell_width) / cell_width) * cell_width
    out[:, axis] = np.arange(k) * spacing
    return out


def merge_scenes(si: np.ndarray, sf: np.ndarray) -> tuple:
    """(steps, scenes, columns) statistics to (steps, columns): sums of the counts, maxima
    of the sweep counts and of every float column (the clock is the same in each)."""
    mi = si.sum(axis=1)
    for c in _INT_MAX:
        mi[:, c] = si[:, :, c].max(axis=1)
    return mi, sf.max(axis=1)


def first_scene(a: np.ndarray, step: int) -> int:
    """The first scene with a non-zero entry at `step` of a (steps, scenes) array."""
    return int(np.argmax(a[step] > 0))


__all__ = ["grid_shifts", "merge_scenes", "first_scene"]


def spread(values) -> dict:
    """Mean, standard deviation (ddof 1; 0 for one value), standard error of the mean,
    minimum, maximum and count of a per-scene measure."""
    v = np.asarray(values, dtype=np.float64)
    sd = float(v.std(ddof=1)) if len(v) > 1 else 0.0
    return dict(mean=float(v.mean()), std=sd, sem=sd / np.sqrt(len(v)), min=float(v.min()), max=float(v.max()), n=len(v))
