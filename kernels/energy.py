"""The grains' energies on the device, in float64 (2D and 3D): what the energy check, the
rest tests and `Simulation.kinetic_energy` read after a batch, without copying the state
to the host.

Each thread sums one chunk of consecutive bodies in a fixed order (`energy_partials`):
chunks start at every scene's first body, so a scene's partial sums, and their sum on
the host, are those of the scene run alone, bit for bit; the order never depends on
scheduling (no atomics), so reruns give the same bits.

Per chunk, three float64 sums: sum m |v|^2, sum I_k (w_body,k)^2 (the spin in the body's
principal frame, w_body = q^-1 w q; 2D: I w^2) and sum m (x . g).
"""

from typing import Any

import warp as wp

from .dim import instantiate


@wp.func
def spin_energy2(inertia: wp.vec3, q: wp.quat, w: wp.vec3):
    """I_k (w_body,k)^2 summed over the principal axes, float64."""
    qd = wp.quatd(wp.float64(q[0]), wp.float64(q[1]), wp.float64(q[2]), wp.float64(q[3]))
    wb = wp.quat_rotate_inv(qd, wp.vec3d(wp.float64(w[0]), wp.float64(w[1]), wp.float64(w[2])))
    return (wp.float64(inertia[0]) * wb[0] * wb[0] + wp.float64(inertia[1]) * wb[1] * wb[1]
            + wp.float64(inertia[2]) * wb[2] * wb[2])


@wp.func
def spin_energy2(inertia: float, q: float, w: float):  # noqa: F811
    wd = wp.float64(w)
    return wp.float64(inertia) * wd * wd


@wp.func
def dot64(a: wp.vec3, b: wp.vec3):
    return (wp.float64(a[0]) * wp.float64(b[0]) + wp.float64(a[1]) * wp.float64(b[1])
            + wp.float64(a[2]) * wp.float64(b[2]))


@wp.func
def dot64(a: wp.vec2, b: wp.vec2):  # noqa: F811
    return wp.float64(a[0]) * wp.float64(b[0]) + wp.float64(a[1]) * wp.float64(b[1])


@wp.kernel
def energy_partials(
    chunk_start: wp.array(dtype=int),  # (chunks + 1,): chunk k holds bodies chunk_start[k] .. chunk_start[k+1]-1
    body_mass: wp.array(dtype=wp.float64),
    body_inertia: wp.array(dtype=Any),
    gravity: Any,
    # State:
    body_x: wp.array(dtype=Any),
    body_q: wp.array(dtype=Any),
    body_v: wp.array(dtype=Any),
    body_w: wp.array(dtype=Any),
    # Out: (chunks, 3) sum m |v|^2, sum I w_body^2, sum m x . g
    partials: wp.array2d(dtype=wp.float64),
):
    k = wp.tid()
    translation = wp.float64(0.0)
    rotation = wp.float64(0.0)
    height = wp.float64(0.0)
    for b in range(chunk_start[k], chunk_start[k + 1]):
        m = body_mass[b]
        translation += m * dot64(body_v[b], body_v[b])
        rotation += spin_energy2(body_inertia[b], body_q[b], body_w[b])
        height += m * dot64(body_x[b], gravity)
    partials[k, 0] = translation
    partials[k, 1] = rotation
    partials[k, 2] = height


instantiate(energy_partials)
