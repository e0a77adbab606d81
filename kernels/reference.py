"""The reference velocity v_ref of each scene's step: the unit of the contact-law residual
that stop="law" compares with tol and `sim.stats.law_residual` reports.

v_ref = v0 + (mean |v| of the scene's bodies at the start of the step) with reference="flow",
v0 alone with reference="gravity" (v0 = |g| dt, or SolverSettings.reference_velocity).
The mean is summed in fixed point (|v| / v0 in units of 1/256, each body's term capped at
2^32) with integer atomics, so that it is the same in any summation order: bit-identical
runs on every device.
"""

from typing import Any

import warp as wp

from .dim import finite, instantiate, magnitude
from .enums import FStat
from .scenes import scene_of

SPEED_UNITS = wp.constant(256.0)  # fixed-point units of the speed sum per v0
SPEED_CAP = wp.constant(4294967296.0)  # 2^32: one body's largest term (2^24 v0)


@wp.kernel
def body_speed_sum(
    v0: float,
    body_v: wp.array(dtype=Any),
    body_scene: wp.array(dtype=int),  # no entries: one scene
    # Out (zero before: `scene_reference` leaves it so):
    speed_sum: wp.array(dtype=wp.int64),
):
    """Each body's |v| / v0 in fixed point, added into its scene's sum."""
    b = wp.tid()
    v = body_v[b]
    q = float(0.0)
    if finite(v):
        q = wp.min(magnitude(v) / v0 * SPEED_UNITS + 0.5, SPEED_CAP)
    if q >= 1.0:
        wp.atomic_add(speed_sum, scene_of(b, body_scene), wp.int64(q))


@wp.kernel
def scene_reference(
    v0: float,
    scene_bodies: wp.array(dtype=int),
    step_counter: wp.array(dtype=int),
    hist_len: int,
    # In/out: read, then set to zero for the next step
    speed_sum: wp.array(dtype=wp.int64),
    # Out:
    v_ref: wp.array(dtype=float),
    stats_float: wp.array3d(dtype=float),
):
    """One thread per scene: v_ref = v0 (1 + sum / (256 n_bodies)), recorded in the step's
    statistics (FStat.V_REF)."""
    s = wp.tid()
    mean = float(0.0)
    n = scene_bodies[s]
    if n > 0:
        mean = float(float(speed_sum[s]) / float(SPEED_UNITS)) / float(n)
    speed_sum[s] = wp.int64(0)
    r = v0 * (1.0 + mean)
    v_ref[s] = r
    stats_float[step_counter[0] % hist_len, s, FStat.V_REF] = r


instantiate(body_speed_sum)
