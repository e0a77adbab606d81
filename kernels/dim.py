"""The functions that differ by dimension, overloaded on their argument types.

Every stage kernel is written once with `typing.Any` and calls these; Warp picks the 2D
or 3D overload from the concrete types of the instantiation. The types of one dimension:

    quantity                        3D                 2D
    position, velocity, normal, P   vec3               vec2
    orientation q                   quat (xyzw)        float angle (rad, ccw)
    angular velocity w, torque      vec3 (world)       float
    inertia (principal)             vec3               float (polar)
    world inverse inertia           mat33              float
    Delassus block W                mat33 (n, t, s)    mat22 (n, t)

`ROLES` maps each generic argument name of the stage kernels to one of these quantities
and `instantiate` overloads a generic kernel for both dimensions at import, so that no
launch ever instantiates one implicitly (which would reload the module).
"""

from typing import Any

import warp as wp

from .enums import Wall

# a symmetric block stored once (contacts' W and W_s): 3D (a00, a01, a02, a11, a12, a22),
# 2D (a00, a01, a11); `sym_pack` / `sym_unpack` (exact: the blocks are symmetrised bit for bit)
vec6 = wp.types.vector(length=6, dtype=wp.float32)

TYPES = {
    3: dict(vec=wp.vec3, rot=wp.quat, ang=wp.vec3, inertia=wp.vec3, inv_I=wp.mat33, mat=wp.mat33, sym=vec6),
    2: dict(vec=wp.vec2, rot=float, ang=float, inertia=float, inv_I=float, mat=wp.mat22, sym=wp.vec3),
}

# generic argument name -> quantity (names shared by every kernel that takes them)
ROLES = {
    "body_x": "vec", "body_q": "rot", "body_v": "vec", "body_w": "ang", "body_L": "ang",
    "body_inertia": "inertia", "body_inv_inertia": "inertia", "inv_I_world": "inv_I",
    "v_free": "vec", "w_free": "ang", "body_dv": "vec", "body_dw": "ang",
    "gravity": "vec", "sphere_offset": "vec",
    "wall_normal": "vec", "wall_lo": "vec", "wall_hi": "vec",
    "c_normal": "vec", "c_tangent": "vec", "c_point": "vec", "c_ra": "vec", "c_rb": "vec",
    "c_W": "sym", "c_Ws": "sym", "c_P": "vec", "c_X": "vec", "prev_P_world": "vec",
    "entry_f": "vec", "entry_tau": "ang", "c_M": "ang", "c_MX": "ang", "prev_M_world": "ang",
    "roll_A": "inv_I", "roll_n": "vec", "roll_w0": "ang", "roll_M": "ang",
    # assembled problems and local-solver batches
    "blocks": "mat", "D_blocks": "mat", "W": "mat", "q": "vec", "r": "vec", "r_in": "vec", "r_out": "vec", "P": "vec",
}


def _is_generic(t) -> bool:
    return t is Any or getattr(t, "dtype", None) is Any


def instantiate(kernel):
    """Overload a generic kernel for 2D and 3D (arrays keep their ndim); returns it."""
    for dim in (3, 2):
        types = {}
        for a in kernel.adj.args:
            if not _is_generic(a.type):
                continue
            if a.label not in ROLES:
                raise TypeError(f"kernel {kernel.key}: generic argument {a.label!r} has no entry in dim.ROLES")
            t = TYPES[dim][ROLES[a.label]]
            types[a.label] = wp.array(dtype=t, ndim=a.type.ndim) if a.type is not Any else t
        wp.overload(kernel, types)
    return kernel


# ---------------------------------------------------------------------- small algebra
@wp.func
def sym_pack(a: wp.mat33):
    return vec6(a[0, 0], a[0, 1], a[0, 2], a[1, 1], a[1, 2], a[2, 2])


@wp.func
def sym_pack(a: wp.mat22):  # noqa: F811
    return wp.vec3(a[0, 0], a[0, 1], a[1, 1])


@wp.func
def sym_unpack(v: vec6):
    return wp.mat33(v[0], v[1], v[2], v[1], v[3], v[4], v[2], v[4], v[5])


@wp.func
def sym_unpack(v: wp.vec3):  # noqa: F811
    return wp.mat22(v[0], v[1], v[1], v[2])


@wp.func
def skew(a: wp.vec3):
    return wp.mat33(0.0, -a[2], a[1], a[2], 0.0, -a[0], -a[1], a[0], 0.0)


@wp.func
def perp(a: wp.vec2):
    return wp.vec2(-a[1], a[0])


@wp.func
def moment(r: wp.vec3, p: wp.vec3):
    """Angular impulse r x p (3D: vec3)."""
    return wp.cross(r, p)


@wp.func
def moment(r: wp.vec2, p: wp.vec2):  # noqa: F811
    """2D: the scalar r_x p_y - r_y p_x."""
    return r[0] * p[1] - r[1] * p[0]


@wp.func
def zero(like: wp.array(dtype=wp.vec3)):
    """The zero of an array's element type (no load: a constant)."""
    return wp.vec3(0.0, 0.0, 0.0)


@wp.func
def zero(like: wp.array(dtype=wp.vec2)):  # noqa: F811
    return wp.vec2(0.0, 0.0)


@wp.func
def zero(like: wp.array(dtype=float)):  # noqa: F811
    return float(0.0)


@wp.func
def finite(x: wp.vec3):
    return wp.isfinite(x[0]) and wp.isfinite(x[1]) and wp.isfinite(x[2])


@wp.func
def finite(x: wp.vec2):  # noqa: F811
    return wp.isfinite(x[0]) and wp.isfinite(x[1])


@wp.func
def finite(x: float):  # noqa: F811
    return wp.isfinite(x)


@wp.func
def magnitude(x: wp.vec3):
    return wp.length(x)


@wp.func
def magnitude(x: wp.vec2):  # noqa: F811
    return wp.length(x)


@wp.func
def magnitude(x: float):  # noqa: F811
    return wp.abs(x)


# ---------------------------------------------------------------------- bodies
@wp.func
def rotate(q: wp.quat, p: wp.vec3):
    """A body-frame point p in world axes."""
    return wp.quat_rotate(q, p)


@wp.func
def rotate(theta: float, p: wp.vec2):  # noqa: F811
    c = wp.cos(theta)
    s = wp.sin(theta)
    return wp.vec2(c * p[0] - s * p[1], s * p[0] + c * p[1])


@wp.func
def embed(p: wp.vec3, z: float):
    """A point as the hash grid stores it: 3D as it is, 2D at height z."""
    return p


@wp.func
def embed(p: wp.vec2, z: float):  # noqa: F811
    return wp.vec3(p[0], p[1], z)


@wp.func
def grid_point(p: wp.vec3, like: wp.array(dtype=wp.vec3)):
    """The inverse of `embed`: a hash-grid point in the dimension of the array `like`."""
    return p


@wp.func
def grid_point(p: wp.vec3, like: wp.array(dtype=wp.vec2)):  # noqa: F811
    return wp.vec2(p[0], p[1])


@wp.func
def world_inertia(q: wp.quat, inertia: wp.vec3):
    """R diag(inertia) R^T: principal moments (or their inverses) in world axes."""
    R = wp.quat_to_matrix(q)
    return R * wp.diag(inertia) * wp.transpose(R)


@wp.func
def world_inertia(theta: float, inertia: float):  # noqa: F811
    return inertia  # a polar moment does not turn with the body


@wp.func
def rotation_step(q: wp.quat, w: wp.vec3, dt: float):
    """q' = exp(dt w / 2) q (w in the world frame)."""
    angle = wp.length(w) * dt
    if angle > 0.0:
        dq = wp.quat_from_axis_angle(wp.normalize(w), angle)
        q = wp.normalize(dq * q)
    return q


@wp.func
def rotation_step(theta: float, w: float, dt: float):  # noqa: F811
    t = theta + dt * w
    # keep the angle in [-pi, pi) so float32 keeps its resolution over many turns
    if t >= wp.pi or t < -wp.pi:
        t = t - 2.0 * wp.pi * wp.floor((t + wp.pi) / (2.0 * wp.pi))
    return t


@wp.func
def spin(q: wp.quat, L: wp.vec3, inv_inertia: wp.vec3):
    """The angular velocity w = I(q)^-1 L of angular momentum L (world frame)."""
    return world_inertia(q, inv_inertia) * L


@wp.func
def spin(theta: float, L: float, inv_inertia: float):  # noqa: F811
    return L * inv_inertia


@wp.func
def momentum_update(L: wp.vec3, q: wp.quat, inertia: wp.vec3, w: wp.vec3, w_free: wp.vec3):
    """L + I(q) (w - w_free): the angular momentum after the step's contact impulses, whose
    velocity change w - w_free = I(q)^-1 sum r x P the solve worked with. A body without
    contacts has w == w_free bit for bit, so its L does not change at all."""
    return L + world_inertia(q, inertia) * (w - w_free)


@wp.func
def momentum_update(L: float, theta: float, inertia: float, w: float, w_free: float):  # noqa: F811
    return L + inertia * (w - w_free)


@wp.func
def axis_turn(q: wp.quatd, pi: wp.vec3d, k: int, inertia: wp.vec3d, h: wp.float64):
    """The exact flow, over h, of the part pi_k^2 / (2 I_k) of the kinetic energy: the body
    turns about its own axis k by h pi_k / I_k, and pi (body frame) turns the other way.
    Returns the new orientation and pi."""
    e = wp.vec3d(wp.float64(0.0))
    e[k] = wp.float64(1.0)
    dq = wp.quat_from_axis_angle(e, h * pi[k] / inertia[k])
    return q * dq, wp.quat_rotate_inv(dq, pi)


@wp.func
def free_rotation(q: wp.quat, L: wp.vec3, inertia: wp.vec3, inv_inertia: wp.vec3, dt: float):
    """The torque-free rotation over dt at world angular momentum L: the symmetric
    splitting of the free rigid body into rotations about the principal axes
    (x, y for dt/2, z for dt, y, x for dt/2; Dullweber, Leimkuhler & McLachlan 1997),
    each integrated exactly. L is not touched, so it is kept exactly; the energy is kept
    to O(dt^2) without drift (the map is symplectic). Worked in float64 (a few dozen
    operations per body), so that only the storage of q rounds: float32 turns would
    drift the energy by about 1e-9 per step."""
    qd = wp.quatd(wp.float64(q[0]), wp.float64(q[1]), wp.float64(q[2]), wp.float64(q[3]))
    I = wp.vec3d(wp.float64(inertia[0]), wp.float64(inertia[1]), wp.float64(inertia[2]))
    pi = wp.quat_rotate_inv(qd, wp.vec3d(wp.float64(L[0]), wp.float64(L[1]), wp.float64(L[2])))
    h = wp.float64(0.5 * dt)
    qd, pi = axis_turn(qd, pi, 0, I, h)
    qd, pi = axis_turn(qd, pi, 1, I, h)
    qd, pi = axis_turn(qd, pi, 2, I, wp.float64(dt))
    qd, pi = axis_turn(qd, pi, 1, I, h)
    qd, pi = axis_turn(qd, pi, 0, I, h)
    qd = wp.normalize(qd)
    return wp.quat(float(qd[0]), float(qd[1]), float(qd[2]), float(qd[3]))


@wp.func
def free_rotation(theta: float, L: float, inertia: float, inv_inertia: float, dt: float):  # noqa: F811
    return rotation_step(theta, L * inv_inertia, dt)


# ---------------------------------------------------------------------- contact frames
@wp.func
def tangent(n: wp.vec3):
    """A unit tangent t orthogonal to n (s = n x t completes the frame)."""
    a = wp.vec3(1.0, 0.0, 0.0)
    if wp.abs(n[0]) > 0.57735:
        a = wp.vec3(0.0, 1.0, 0.0)
    return wp.normalize(a - wp.dot(a, n) * n)


@wp.func
def tangent(n: wp.vec2):  # noqa: F811
    return perp(n)


@wp.func
def frame(n: wp.vec3, t: wp.vec3):
    """F = [n t s] (columns), s = n x t: local (n, t, s) components to world."""
    s = wp.cross(n, t)
    return wp.mat33(n[0], t[0], s[0], n[1], t[1], s[1], n[2], t[2], s[2])


@wp.func
def frame(n: wp.vec2, t: wp.vec2):  # noqa: F811
    """F = [n t] with t = perp(n)."""
    return wp.mat22(n[0], -n[1], n[1], n[0])


@wp.func
def default_normal(dx: wp.vec3):
    """The normal of two coincident centres (any unit vector will do)."""
    return wp.vec3(0.0, 0.0, 1.0)


@wp.func
def default_normal(dx: wp.vec2):  # noqa: F811
    return wp.vec2(0.0, 1.0)


@wp.func
def along_normal(b: float, like: wp.vec3):
    """b e_n in the local frame."""
    return wp.vec3(b, 0.0, 0.0)


@wp.func
def along_normal(b: float, like: wp.vec2):  # noqa: F811
    return wp.vec2(b, 0.0)


@wp.func
def point_velocity(v: wp.vec3, w: wp.vec3, r: wp.vec3):
    """Velocity of the body point at lever arm r: v + w x r (2D: v + w perp(r))."""
    return v + wp.cross(w, r)


@wp.func
def point_velocity(v: wp.vec2, w: float, r: wp.vec2):  # noqa: F811
    return v + w * perp(r)


@wp.func
def point_mobility(inv_mass: float, inv_I: wp.mat33, r: wp.vec3):
    """K with dv(point) = K p for an impulse p at lever arm r: I/m - [r]x I^-1 [r]x."""
    S = skew(r)
    return inv_mass * wp.identity(n=3, dtype=float) - S * inv_I * S


@wp.func
def point_mobility(inv_mass: float, inv_I: float, r: wp.vec2):  # noqa: F811
    """2D: I/m + perp(r) perp(r)^T / I_polar."""
    p = perp(r)
    return wp.mat22(inv_mass + inv_I * p[0] * p[0], inv_I * p[0] * p[1],
                    inv_I * p[1] * p[0], inv_mass + inv_I * p[1] * p[1])


@wp.func
def ill_posed(W: wp.mat33, mu: float):
    """mu |W_nT| >= W_nn: the cone-boundary conic is no ellipse (3D Painleve condition)."""
    return mu * wp.sqrt(W[0, 1] * W[0, 1] + W[0, 2] * W[0, 2]) >= W[0, 0]


@wp.func
def ill_posed(W: wp.mat22, mu: float):  # noqa: F811
    return mu * wp.abs(W[0, 1]) >= W[0, 0]


# ---------------------------------------------------------------------- walls
@wp.func
def wall_gap(kind: int, normal: wp.vec3, offset: float, lo: wp.vec3, hi: wp.vec3, x: wp.vec3, r: float):
    """Gap and unit normal (from the sphere towards the wall) between sphere (x, r) and a
    plane {n . x = offset} or a solid axis-aligned box [lo, hi]."""
    if kind == Wall.PLANE:
        return wp.dot(normal, x) - offset - r, -normal
    c = wp.vec3(wp.clamp(x[0], lo[0], hi[0]), wp.clamp(x[1], lo[1], hi[1]), wp.clamp(x[2], lo[2], hi[2]))
    diff = x - c
    dist = wp.length(diff)
    if dist > 0.0:
        return dist - r, -diff / dist
    # centre inside the box: leave through the nearest face
    best = x[0] - lo[0]
    n = wp.vec3(1.0, 0.0, 0.0)
    if hi[0] - x[0] < best:
        best = hi[0] - x[0]
        n = wp.vec3(-1.0, 0.0, 0.0)
    if x[1] - lo[1] < best:
        best = x[1] - lo[1]
        n = wp.vec3(0.0, 1.0, 0.0)
    if hi[1] - x[1] < best:
        best = hi[1] - x[1]
        n = wp.vec3(0.0, -1.0, 0.0)
    if x[2] - lo[2] < best:
        best = x[2] - lo[2]
        n = wp.vec3(0.0, 0.0, 1.0)
    if hi[2] - x[2] < best:
        best = hi[2] - x[2]
        n = wp.vec3(0.0, 0.0, -1.0)
    return -best - r, n


@wp.func
def wall_gap(kind: int, normal: wp.vec2, offset: float, lo: wp.vec2, hi: wp.vec2, x: wp.vec2, r: float):  # noqa: F811
    """2D: a line or a solid axis-aligned rectangle."""
    if kind == Wall.PLANE:
        return wp.dot(normal, x) - offset - r, -normal
    c = wp.vec2(wp.clamp(x[0], lo[0], hi[0]), wp.clamp(x[1], lo[1], hi[1]))
    diff = x - c
    dist = wp.length(diff)
    if dist > 0.0:
        return dist - r, -diff / dist
    best = x[0] - lo[0]
    n = wp.vec2(1.0, 0.0)
    if hi[0] - x[0] < best:
        best = hi[0] - x[0]
        n = wp.vec2(-1.0, 0.0)
    if x[1] - lo[1] < best:
        best = x[1] - lo[1]
        n = wp.vec2(0.0, 1.0)
    if hi[1] - x[1] < best:
        best = hi[1] - x[1]
        n = wp.vec2(0.0, -1.0)
    return -best - r, n
