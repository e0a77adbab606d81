"""Body stages: sphere world positions, free velocities, position update.

Moreau-Jean (DESIGN.md section 4):
    u_free = u^i + dt M^-1 f^i,   u^{i+1} = u_free + M^-1 H^T P,
    x^{i+1} = x^i + dt v^{i+1},   q^{i+1} = exp(dt w^{i+1} / 2) q^i.
The gyroscopic term is integrated with the implicit midpoint rule,
    I (w' - w) / dt + w_m x I w_m = 0,  w_m = (w + w') / 2,
which keeps |I w| and w . I w exactly for a torque-free body (solved by Newton).
"""

import warp as wp

GYRO_NEWTON = wp.constant(4)


@wp.func
def skew(a: wp.vec3):
    return wp.mat33(0.0, -a[2], a[1], a[2], 0.0, -a[0], -a[1], a[0], 0.0)


@wp.func
def gyroscopic_midpoint(w: wp.vec3, I: wp.mat33, dt: float):
    """Implicit midpoint step of the torque-free Euler equations, in the world frame with
    the world inertia I = R diag(I_body) R^T of the start of the step. Working in the world
    frame avoids rotating w into the body frame and back every step, whose float32
    round-off otherwise accumulates into a steady energy drift."""
    wn = w
    for _k in range(GYRO_NEWTON):
        wm = 0.5 * (w + wn)
        Lm = I * wm
        F = I * (wn - w) + dt * wp.cross(wm, Lm)
        J = I + 0.5 * dt * (skew(wm) * I - skew(Lm))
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
    R = wp.quat_to_matrix(body_q[b])
    v_free[b] = body_v[b] + dt * gravity
    I_world = R * wp.diag(body_inertia[b]) * wp.transpose(R)
    w_free[b] = gyroscopic_midpoint(body_w[b], I_world, dt)
    inv_I_world[b] = R * wp.diag(body_inv_inertia[b]) * wp.transpose(R)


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


# ---------------------------------------------------------------------- 2D (3 DOF)
# A planar body has position x (vec2), angle theta (float, rad), velocity v (vec2) and
# angular velocity w (float). Its polar moment I is a scalar, so there is no gyroscopic
# term and the Moreau-Jean step is exact for free flight:
#     v_free = v + dt g,   w_free = w,   x' = x + dt v',   theta' = theta + dt w'.


@wp.func
def rotate_2d(theta: float, p: wp.vec2):
    c = wp.cos(theta)
    s = wp.sin(theta)
    return wp.vec2(c * p[0] - s * p[1], s * p[0] + c * p[1])


@wp.kernel
def sphere_world_positions_2d(
    grid_z: float,
    # Model:
    sphere_body: wp.array(dtype=int),
    sphere_offset: wp.array(dtype=wp.vec2),
    # State in:
    body_x: wp.array(dtype=wp.vec2),
    body_q: wp.array(dtype=float),
    # Out: disk centres embedded at z = grid_z for the hash grid
    sphere_x: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    b = sphere_body[i]
    p = body_x[b] + rotate_2d(body_q[b], sphere_offset[i])
    sphere_x[i] = wp.vec3(p[0], p[1], grid_z)


@wp.kernel
def free_velocities_2d(
    # Model:
    body_inertia: wp.array(dtype=float),
    body_inv_inertia: wp.array(dtype=float),
    gravity: wp.vec2,
    dt: float,
    # State in:
    body_q: wp.array(dtype=float),
    body_v: wp.array(dtype=wp.vec2),
    body_w: wp.array(dtype=float),
    # Out:
    v_free: wp.array(dtype=wp.vec2),
    w_free: wp.array(dtype=float),
    inv_I_world: wp.array(dtype=float),
):
    b = wp.tid()
    v_free[b] = body_v[b] + dt * gravity
    w_free[b] = body_w[b]
    inv_I_world[b] = body_inv_inertia[b]  # a polar moment does not turn with the body


@wp.kernel
def integrate_positions_2d(
    dt: float,
    # Velocities in:
    body_v: wp.array(dtype=wp.vec2),
    body_w: wp.array(dtype=float),
    # State in/out:
    body_x: wp.array(dtype=wp.vec2),
    body_q: wp.array(dtype=float),
):
    b = wp.tid()
    body_x[b] = body_x[b] + dt * body_v[b]
    theta = body_q[b] + dt * body_w[b]
    # keep the angle in [-pi, pi) so float32 keeps its resolution over many turns
    if theta >= wp.pi or theta < -wp.pi:
        theta = theta - 2.0 * wp.pi * wp.floor((theta + wp.pi) / (2.0 * wp.pi))
    body_q[b] = theta
