"""Scenes of an ensemble (replicas in one model, `ModelBuilder.combine`): which scene a
body, sphere, contact or wall belongs to, and where its solver state sits.

A model of one scene passes arrays without entries: every lookup gives scene 0 and the
kernels read nothing more than before. Each scene keeps its own slice of the solver's
small arrays (`ITER` ints of iter_state, floats of iter_max and accel, from `4 s`) and its
own column of the per-step statistics (`stats_int[slot, s, :]`).
"""

import warp as wp

ITER = wp.constant(4)  # entries of iter_state, iter_max and accel per scene


@wp.func
def scene_of(i: int, scene: wp.array(dtype=int)):
    """The scene of element i (body, sphere or contact); 0 without per-element scenes."""
    s = int(0)
    if scene.shape[0] > 0:
        s = scene[i]
    return s


@wp.func
def scene_base(i: int, scene: wp.array(dtype=int)):
    """Where element i's scene keeps its solver state in iter_state / iter_max / accel."""
    return ITER * scene_of(i, scene)


@wp.func
def scene_range(s: int, scene_start: wp.array(dtype=int), n: int):
    """The elements [lo, hi) of scene s (walls, spheres) from the exclusive scan
    scene_start (n_scenes + 1 entries); [0, n) without scenes."""
    lo = int(0)
    hi = n
    if scene_start.shape[0] > 0:
        lo = scene_start[s]
        hi = scene_start[s + 1]
    return lo, hi


@wp.kernel
def grid_points(
    sphere_scene: wp.array(dtype=int),
    scene_shift: wp.array(dtype=wp.vec3),
    sphere_x: wp.array(dtype=wp.vec3),
    # Out:
    grid_x: wp.array(dtype=wp.vec3),
):
    """The hash grid's points of an ensemble: each scene shifted apart (only the grid sees
    the shift; contacts are computed from sphere_x), so a query meets its own scene's
    spheres and not the n_scenes - 1 others at the same place."""
    i = wp.tid()
    grid_x[i] = sphere_x[i] + scene_shift[sphere_scene[i]]
