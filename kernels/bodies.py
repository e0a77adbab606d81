"""Body stages: sphere world positions, free velocities, position update (2D and 3D).

Moreau-Jean (docs/method.md):
    v_free = v^i + dt g,   w_free = I(q^i)^-1 L^i,   u^{i+1} = u_free + M^-1 H^T P,
    x^{i+1} = x^i + dt v^{i+1},   L^{i+1} = L^i + I(q^i) (w^{i+1} - w_free),
    q^{i+1} = the torque-free rotation over dt at L^{i+1} (`dim.free_rotation`; 2D: theta + dt w),
    w^{i+1} <- I(q^{i+1})^-1 L^{i+1}.
The rotational state carried from step to step is the world angular momentum L (body_L);
body_w is its angular velocity, written by the step.
"""

from typing import Any

import warp as wp

from .dim import embed, free_rotation, instantiate, momentum_update, rotate, spin, world_inertia


@wp.kernel
def sphere_world_positions(
    grid_z: float,  # 2D: the height of the hash grid's one layer (3D: unused)
    # Model:
    sphere_body: wp.array(dtype=int),
    sphere_offset: wp.array(dtype=Any),
    # State in:
    body_x: wp.array(dtype=Any),
    body_q: wp.array(dtype=Any),
    # Out: sphere centres as hash-grid points (2D: at z = grid_z)
    sphere_x: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    b = sphere_body[i]
    sphere_x[i] = embed(body_x[b] + rotate(body_q[b], sphere_offset[i]), grid_z)


@wp.kernel
def free_velocities(
    # Model:
    body_inv_mass: wp.array(dtype=float),  # 0: a fixed grain (gravity does not move it)
    body_inertia: wp.array(dtype=Any),
    body_inv_inertia: wp.array(dtype=Any),
    gravity: Any,
    dt: float,
    # State in:
    body_q: wp.array(dtype=Any),
    body_v: wp.array(dtype=Any),
    body_L: wp.array(dtype=Any),
    # Out:
    v_free: wp.array(dtype=Any),
    w_free: wp.array(dtype=Any),
    inv_I_world: wp.array(dtype=Any),
):
    b = wp.tid()
    q = body_q[b]
    v = body_v[b]
    if body_inv_mass[b] > 0.0:
        v = v + dt * gravity
    v_free[b] = v
    w_free[b] = spin(q, body_L[b], body_inv_inertia[b])
    inv_I_world[b] = world_inertia(q, body_inv_inertia[b])


@wp.kernel
def integrate_positions(
    dt: float,
    # Model:
    body_inertia: wp.array(dtype=Any),
    body_inv_inertia: wp.array(dtype=Any),
    # In: the step's free and end velocities
    w_free: wp.array(dtype=Any),
    body_v: wp.array(dtype=Any),
    # State in/out:
    body_x: wp.array(dtype=Any),
    body_q: wp.array(dtype=Any),
    body_L: wp.array(dtype=Any),
    body_w: wp.array(dtype=Any),  # in: the solve's w^{i+1}; out: I(q^{i+1})^-1 L^{i+1}
):
    b = wp.tid()
    body_x[b] = body_x[b] + dt * body_v[b]
    q = body_q[b]
    L = momentum_update(body_L[b], q, body_inertia[b], body_w[b], w_free[b])
    q = free_rotation(q, L, body_inertia[b], body_inv_inertia[b], dt)
    body_L[b] = L
    body_q[b] = q
    body_w[b] = spin(q, L, body_inv_inertia[b])


@wp.kernel
def advance_clock(t0: float, dt: float, time: wp.array(dtype=float), step_counter: wp.array(dtype=int)):
    # t = t0 + k dt, not a float32 running sum
    k = step_counter[0] + 1
    step_counter[0] = k
    time[0] = t0 + float(k) * dt


for _k in (sphere_world_positions, free_velocities, integrate_positions):
    instantiate(_k)
