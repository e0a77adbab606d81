"""Body stages: sphere world positions, free velocities, position update.

Moreau-Jean (DESIGN.md section 4):
    u_free = u^i + dt M^-1 f^i,   u^{i+1} = u_free + M^-1 H^T P,
    x^{i+1} = x^i + dt v^{i+1},   q^{i+1} = exp(dt w^{i+1} / 2) q^i.
The gyroscopic term is integrated in the body frame with the implicit midpoint rule,
    I (w' - w) / dt + w_m x I w_m = 0,  w_m = (w + w') / 2,
which keeps |I w| and w . I w exactly for a torque-free body (solved by Newton).
"""

import warp as wp

GYRO_NEWTON = wp.constant(4)


@wp.func
def world_inv_inertia(q: wp.quat, inv_inertia: wp.vec3):
    """R diag(1/I) R^T."""
    R = wp.quat_to_matrix(q)
    return R * wp.diag(inv_inertia) * wp.transpose(R)


@wp.func
def skew(a: wp.vec3):
    return wp.mat33(0.0, -a[2], a[1], a[2], 0.0, -a[0], -a[1], a[0], 0.0)


@wp.func
def gyroscopic_midpoint(w: wp.vec3, inertia: wp.vec3, dt: float):
    """Body-frame implicit midpoint step of torque-free Euler equations."""
    Id = wp.diag(inertia)
    wn = w
    for _k in range(GYRO_NEWTON):
        wm = 0.5 * (w + wn)
        Lm = wp.cw_mul(inertia, wm)
        F = wp.cw_mul(inertia, wn - w) + dt * wp.cross(wm, Lm)
        J = Id + 0.5 * dt * (skew(wm) * Id - skew(Lm))
        wn = wn - wp.inverse(J) * F
    return wn


@wp.kernel
def sphere_world_positions(
    # Model:
    sphere_body: wp.array(dtype=int),
    sphere_offset: wp.array(dtype=wp.vec3),
    # State in:
    body_x: wp.array(dtype=wp.vec3),
    body_q: wp.array(dtype=wp.quat),
    # Out:
    sphere_x: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    b = sphere_body[i]
    sphere_x[i] = body_x[b] + wp.quat_rotate(body_q[b], sphere_offset[i])


@wp.kernel
def free_velocities(
    # Model:
    body_inertia: wp.array(dtype=wp.vec3),
    body_inv_inertia: wp.array(dtype=wp.vec3),
    gravity: wp.vec3,
    dt: float,
    # State in:
    body_q: wp.array(dtype=wp.quat),
    body_v: wp.array(dtype=wp.vec3),
    body_w: wp.array(dtype=wp.vec3),
    # Out:
    v_free: wp.array(dtype=wp.vec3),
    w_free: wp.array(dtype=wp.vec3),
    inv_I_world: wp.array(dtype=wp.mat33),
):
    b = wp.tid()
    q = body_q[b]
    v_free[b] = body_v[b] + dt * gravity
    wb = wp.quat_rotate_inv(q, body_w[b])
    wb = gyroscopic_midpoint(wb, body_inertia[b], dt)
    w_free[b] = wp.quat_rotate(q, wb)
    inv_I_world[b] = world_inv_inertia(q, body_inv_inertia[b])


@wp.kernel
def integrate_positions(
    dt: float,
    # Velocities in:
    body_v: wp.array(dtype=wp.vec3),
    body_w: wp.array(dtype=wp.vec3),
    # State in/out:
    body_x: wp.array(dtype=wp.vec3),
    body_q: wp.array(dtype=wp.quat),
):
    b = wp.tid()
    body_x[b] = body_x[b] + dt * body_v[b]
    w = body_w[b]
    angle = wp.length(w) * dt
    q = body_q[b]
    if angle > 0.0:
        dq = wp.quat_from_axis_angle(wp.normalize(w), angle)
        q = wp.normalize(dq * q)
    body_q[b] = q


@wp.kernel
def advance_clock(t0: float, dt: float, time: wp.array(dtype=float), step_counter: wp.array(dtype=int)):
    # t = t0 + k dt, not a float32 running sum
    k = step_counter[0] + 1
    step_counter[0] = k
    time[0] = t0 + float(k) * dt
