"""Model (static), State (per step) and Contacts (fixed capacity) containers.

Units are SI-consistent but free: lengths L, masses M, times T. Every array lives on
`Model.device`. Bodies are stored in their principal frame: a body-frame point p is at
x + R(q) p in the world; the body-frame inertia is diagonal.

Dimension: the same containers serve both modes, with the element types of the mode.
In 3D a body has 6 DOF (x, v, w: vec3; q: quat xyzw; inertia: vec3 of principal
moments). In 2D (`dim = 2`) a body has 3 DOF: x, v are vec2, the orientation q is the
angle theta (float, rad, counter-clockwise), w is a float and the inertia is the polar
moment (float); disks sit at vec2 offsets, contact frames are (n, t = perp(n)) with 2x2
blocks and vec2 impulses. Masses in 2D are per unit depth (density is M/L^2).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import warp as wp



@dataclass
class Template:
    """Host-side record of one grain template (a shape with a density)."""

    name: str
    density: float
    mass: float
    inertia: np.ndarray  # (3,) principal moments, M L^2
    offsets: np.ndarray  # (k, 3) sphere centres in the principal frame, L
    radii: np.ndarray  # (k,) L
    q_principal: np.ndarray  # (4,) xyzw, rotation principal frame -> shape frame
    centroid: np.ndarray  # (3,) centroid in the shape frame, L
    axis: np.ndarray  # (3,) long axis in the principal frame (unit)
    mass_method: str


@dataclass
class Model:
    """Static description of a scene. Built by `ModelBuilder.finalize(device)`."""

    device: wp.context.Device
    dim: int
    n_bodies: int
    n_spheres: int
    n_walls: int
    mu: float  # grain-grain Coulomb coefficient
    mu_r: float  # grain-grain rolling-resistance coefficient (0: none)
    templates: list
    r_max: float  # largest sphere radius, L
    r_min: float

    # Bodies (n_bodies,)
    body_inv_mass: wp.array  # float, 1/M (0: a fixed grain, `ModelBuilder.add_grains(fixed=True)`)
    body_inertia: wp.array  # vec3 principal moments (2D: float polar moment), M L^2
    body_inv_inertia: wp.array  # the inverses, same type
    body_sphere_start: wp.array  # int, first sphere of the body
    body_sphere_count: wp.array  # int
    body_template: np.ndarray  # host (n_bodies,) int
    body_mass_host: np.ndarray  # host (n_bodies,) float64

    # Spheres (n_spheres,), grouped by body
    sphere_body: wp.array  # int
    sphere_offset: wp.array  # vec3 (2D: vec2), body (principal) frame, L
    sphere_radius: wp.array  # float, L

    # Walls (n_walls,)
    wall_kind: wp.array  # int: kernels.enums.Wall (PLANE or BOX)
    wall_normal: wp.array  # vec3 (2D: vec2): plane (line) normal pointing into the free side
    wall_offset: wp.array  # float: plane is {x : n . x = offset}
    wall_lo: wp.array  # vec3 (2D: vec2): box lower corner
    wall_hi: wp.array  # vec3 (2D: vec2): box upper corner
    wall_mu: wp.array  # float: grain-wall Coulomb coefficient
    wall_mu_r: wp.array  # float: grain-wall rolling-resistance coefficient
    wall_remove_at: wp.array  # float: the wall is gone for t >= remove_at (inf: never)
    wall_host: list  # host dicts describing the walls

    # Initial state (host, float64)
    x0: np.ndarray  # (n_bodies, 3) centre of mass, L   (2D: (n_bodies, 2))
    q0: np.ndarray  # (n_bodies, 4) xyzw                (2D: (n_bodies,) angle, rad)
    v0: np.ndarray  # (n_bodies, 3) L/T                  (2D: (n_bodies, 2))
    w0: np.ndarray  # (n_bodies, 3) world angular velocity, 1/T   (2D: (n_bodies,))

    # Scenes of an ensemble (`ModelBuilder.combine`): scene s holds the bodies
    # [scene_body_start[s], scene_body_start[s + 1]), their spheres and the walls
    # [scene_wall_start[s], scene_wall_start[s + 1]); host (n_scenes + 1,) int64 bounds,
    # default one scene of everything. The device lookups (`kernels/scenes.py`) have no
    # entries for one scene: its kernels read nothing more than before.
    scene_body_start: np.ndarray | None = None
    scene_wall_start: np.ndarray | None = None
    # grainwarp.fluid.Fluid of an immersed scene (`ModelBuilder.add_fluid`), else None
    fluid: object = None

    def __post_init__(self):
        if self.scene_body_start is None:
            self.scene_body_start = np.array([0, self.n_bodies], dtype=np.int64)
        if self.scene_wall_start is None:
            self.scene_wall_start = np.array([0, len(self.wall_host)], dtype=np.int64)
        self.scene_body_start = np.asarray(self.scene_body_start, dtype=np.int64)
        self.scene_wall_start = np.asarray(self.scene_wall_start, dtype=np.int64)
        starts = self.body_sphere_start.numpy()
        self.scene_sphere_start = np.append(starts[self.scene_body_start[:-1]], self.n_spheres).astype(np.int64)
        # host (n_bodies,) bool: grains glued in place (zero inverse mass)
        self.body_fixed = self.body_inv_mass.numpy() == 0.0
        self.sphere_fixed = np.repeat(self.body_fixed, self.body_sphere_count.numpy())
        self.sphere_body_host = self.sphere_body.numpy()
        k = self.n_scenes
        body_scene = np.repeat(np.arange(k, dtype=np.int32), np.diff(self.scene_body_start))
        sphere_scene = np.repeat(np.arange(k, dtype=np.int32), np.diff(self.scene_sphere_start))
        many = k > 1
        with wp.ScopedDevice(self.device):
            def dev(a):
                return wp.array(np.asarray(a, dtype=np.int32) if many else np.zeros(0, np.int32), dtype=int)
            self.body_scene = dev(body_scene)  # (n_bodies,) int, or no entries
            self.sphere_scene = dev(sphere_scene)  # (n_spheres,) int, or no entries
            self.scene_sphere_start_dev = dev(self.scene_sphere_start)  # (n_scenes + 1,), or no entries
            self.scene_wall_start_dev = dev(self.scene_wall_start)  # (n_scenes + 1,), or no entries
            # (n_mobile,) int: the bodies each sweep's gather updates (a fixed grain's velocity
            # is its free one), or no entries when no grain is fixed (every body)
            mobile = np.flatnonzero(~self.body_fixed) if self.body_fixed.any() else np.zeros(0)
            self.solve_bodies = wp.array(mobile.astype(np.int32), dtype=int)

    @property
    def n_scenes(self) -> int:
        return len(self.scene_body_start) - 1

    def scene_bodies(self, scene: int) -> slice:
        """The bodies of scene `scene` (a slice of every per-body array)."""
        s = self._scene(scene)
        return slice(int(self.scene_body_start[s]), int(self.scene_body_start[s + 1]))

    def scene_spheres(self, scene: int) -> slice:
        s = self._scene(scene)
        return slice(int(self.scene_sphere_start[s]), int(self.scene_sphere_start[s + 1]))

    def scene_walls(self, scene: int) -> slice:
        """The wall ids of scene `scene` (indices into wall_host)."""
        s = self._scene(scene)
        return slice(int(self.scene_wall_start[s]), int(self.scene_wall_start[s + 1]))

    def _scene(self, scene) -> int:
        from .checks import count

        return count("scene", scene, 0, self.n_scenes - 1)

    @property
    def rolling(self) -> bool:
        """Whether any contact has rolling resistance (mu_r > 0 between grains or at a wall):
        only then do the contacts carry moment impulses (`kernels/rolling.py`)."""
        return self.mu_r > 0.0 or any(w.get("mu_r", 0.0) > 0.0 for w in self.wall_host)

    def state(self) -> "State":
        """A fresh State holding the initial conditions."""
        vec, rot, ang = (wp.vec3, wp.quat, wp.vec3) if self.dim == 3 else (wp.vec2, float, float)
        with wp.ScopedDevice(self.device):
            return State(
                body_x=wp.array(self.x0, dtype=vec),
                body_q=wp.array(self.q0, dtype=rot),
                body_v=wp.array(self.v0, dtype=vec),
                body_w=wp.array(self.w0, dtype=ang),
                body_L=wp.array(self.angular_momentum(self.q0, self.w0), dtype=ang),
                time=wp.zeros(1, dtype=float),
            )

    def angular_momentum(self, q: np.ndarray, w: np.ndarray) -> np.ndarray:
        """L = I(q) w about each body's centre of mass, world frame, float64 on the host:
        (n_bodies, 3) from quaternions and world angular velocities (2D: (n_bodies,))."""
        inertia = self.body_inertia.numpy().astype(np.float64)
        w = np.asarray(w, dtype=np.float64)
        if self.dim == 2:
            return inertia * w
        q = np.asarray(q, dtype=np.float64)
        q = q / np.linalg.norm(q, axis=1, keepdims=True)
        q_inv = q * np.array([-1.0, -1.0, -1.0, 1.0])
        return quat_rotate_np(q, inertia * quat_rotate_np(q_inv, w))

    def body_axes(self, q: np.ndarray, bodies: slice = slice(None)) -> np.ndarray:
        """World long axis of each body (n_bodies, dim) from orientations q (quaternions
        (n_bodies, 4), or angles (n_bodies,) in 2D); bodies: the rows q holds (a scene's)."""
        ax = np.stack([self.templates[t].axis for t in self.body_template[bodies]])
        if self.dim == 2:
            return rotate_2d_np(q, ax)
        return quat_rotate_np(q, ax)

    def sphere_permutation(self, order) -> np.ndarray:
        """The sphere renumbering that goes with the body renumbering `order` (body k of the
        new numbering is body order[k]): (n_spheres,) int64, new sphere -> old sphere, each
        body's spheres kept together in their order."""
        return self._sphere_permutation(self._body_order(order))

    def _sphere_permutation(self, order: np.ndarray) -> np.ndarray:
        counts = self.body_sphere_count.numpy().astype(np.int64)[order]
        old_start = self.body_sphere_start.numpy().astype(np.int64)[order]
        new_start = np.concatenate(([0], np.cumsum(counts)[:-1]))
        return np.repeat(old_start - new_start, counts) + np.arange(self.n_spheres, dtype=np.int64)

    def _body_order(self, order) -> np.ndarray:
        from .checks import InputError

        order = np.asarray(order)
        n = self.n_bodies
        if order.shape != (n,) or order.dtype.kind not in "iu" or not np.array_equal(np.sort(order), np.arange(n)):
            raise InputError(f"order must be a permutation of the {n} body ids (shape ({n},), integers), got "
                             f"shape {order.shape}, dtype {order.dtype}")
        scene = np.repeat(np.arange(self.n_scenes), np.diff(self.scene_body_start))
        if self.n_scenes > 1 and not np.array_equal(scene[order], scene):
            k = int(np.flatnonzero(scene[order] != scene)[0])
            raise InputError(f"order must keep each scene's bodies in their scene: new body {k} (scene {scene[k]}) "
                             f"would be body {int(order[k])} of scene {scene[order[k]]}")
        return order.astype(np.int64)

    def permuted(self, order) -> "Model":
        """The same scene with its bodies renumbered: body k of the result is body order[k]
        of this one, its spheres follow it (`sphere_permutation`), walls, templates and
        scenes unchanged (order must keep every scene's bodies in the scene). A new Model
        on the same device; this one is left as it is (it may be shared)."""
        order = self._body_order(order)
        sph = self._sphere_permutation(order)
        counts = self.body_sphere_count.numpy()[order]
        starts = np.concatenate(([0], np.cumsum(counts)[:-1])).astype(np.int32)

        def take(a, idx):
            return wp.array(a.numpy()[idx], dtype=a.dtype, device=self.device)

        fields = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        fields.update(
            body_inv_mass=take(self.body_inv_mass, order), body_inertia=take(self.body_inertia, order),
            body_inv_inertia=take(self.body_inv_inertia, order),
            body_sphere_start=wp.array(starts, dtype=int, device=self.device),
            body_sphere_count=wp.array(counts.astype(np.int32), dtype=int, device=self.device),
            body_template=np.asarray(self.body_template)[order], body_mass_host=np.asarray(self.body_mass_host)[order],
            sphere_body=wp.array(np.repeat(np.arange(self.n_bodies, dtype=np.int32), counts), dtype=int,
                                 device=self.device),
            sphere_offset=take(self.sphere_offset, sph), sphere_radius=take(self.sphere_radius, sph),
            x0=self.x0[order], q0=self.q0[order], v0=self.v0[order], w0=self.w0[order],
            scene_body_start=self.scene_body_start.copy(), scene_wall_start=self.scene_wall_start.copy())
        return Model(**fields)

    def sphere_world(self, x: np.ndarray, q: np.ndarray) -> np.ndarray:
        """World centres of all spheres (disks), float64 on the host."""
        sb = self.sphere_body.numpy()
        off = self.sphere_offset.numpy().astype(np.float64)
        if self.dim == 2:
            return x[sb] + rotate_2d_np(q[sb], off)
        return x[sb] + quat_rotate_np(q[sb], off)


@dataclass
class State:
    """Per-step state of the bodies (n_bodies,) and the clock."""

    body_x: wp.array  # vec3 (2D: vec2), centre of mass, L
    body_q: wp.array  # quat (xyzw), principal frame -> world (2D: float angle, rad)
    body_v: wp.array  # vec3 (2D: vec2), L/T
    body_w: wp.array  # vec3, world-frame angular velocity, 1/T (2D: float); = I(q)^-1 L, written by the step
    body_L: wp.array  # vec3, world-frame angular momentum about the centre of mass, M L^2/T (2D: float):
    #                   the rotational state a step starts from (set it with `set_velocities`)
    time: wp.array  # (1,) float, T

    def numpy(self) -> dict:
        """A host snapshot (copies: on the CPU device `.numpy()` would alias the live state)."""
        return {
            "x": self.body_x.numpy().copy(),
            "q": self.body_q.numpy().copy(),
            "v": self.body_v.numpy().copy(),
            "w": self.body_w.numpy().copy(),
            "L": self.body_L.numpy().copy(),
            "time": float(self.time.numpy()[0]),
        }

    def copy_from(self, other: "State"):
        for name in ("body_x", "body_q", "body_v", "body_w", "body_L", "time"):
            wp.copy(getattr(self, name), getattr(other, name))

    def set_velocities(self, model: "Model", v=None, w=None):
        """Set body velocities between steps: v (n_bodies, dim) and/or the world angular
        velocities w ((n_bodies, 3); 2D: (n_bodies,)), from which the angular momentum
        the next step starts from is computed at the current orientations. (Writing
        body_w alone does not change the motion: the step starts from body_L.)"""
        if v is not None:
            self.body_v.assign(np.asarray(v, dtype=np.float32))
        if w is not None:
            w = np.asarray(w, dtype=np.float64)
            self.body_w.assign(w.astype(np.float32))
            self.body_L.assign(model.angular_momentum(self.body_q.numpy(), w).astype(np.float32))


@dataclass
class Contacts:
    """Contact buffers of fixed capacity C. Contact c is valid for c < count[0].

    Contact c pairs sphere `sphere_a[c]` (side a, body body_a) with `partner[c]`: another
    sphere (partner < n_spheres, side b, body body_b) or wall w (partner = n_spheres + w,
    body_b = -1). The frame (n, t, s) has n from a to b; the impulse P acts on b as
    +[n t s] P and on a as its opposite. In 2D the frame is (n, t = perp(n)): vectors are
    vec2, blocks mat22 (see the module docstring).
    """

    capacity: int
    count: wp.array  # (1,) int, contacts written this step (<= capacity)
    needed: wp.array  # (1,) int, the largest count asked for since the last regrowth

    sphere_count: wp.array  # (n_spheres,) int, contacts owned by each sphere
    sphere_start: wp.array  # (n_spheres,) int, exclusive scan of sphere_count

    sphere_a: wp.array  # (C,) int
    partner: wp.array  # (C,) int
    body_a: wp.array  # (C,) int
    body_b: wp.array  # (C,) int, -1 for a wall
    normal: wp.array  # (C,) vec3
    tangent: wp.array  # (C,) vec3, s = n x t
    gap: wp.array  # (C,) float, L (negative: overlap)
    point: wp.array  # (C,) vec3, contact point (mid-gap), L
    r_a: wp.array  # (C,) vec3, lever arm from body a's centre of mass, L
    r_b: wp.array  # (C,) vec3
    W: wp.array  # (C,) Delassus block in (n, t, s), 1/M, symmetric, stored once: vec6 (2D: vec3), `blocks()`
    Ws: wp.array  # (C,) the block the sweep solves with (mass-split or W), 1/M, stored as W
    mu: wp.array  # (C,) float
    bias: wp.array  # (C,) float, normal velocity term of the law (q_n = U_n + bias), L/T
    P: wp.array  # (C,) vec3, impulse in (n, t, s), M L/T
    code: wp.array  # (C,) int, local-solver code of the last sweep
    P_accepted: wp.array  # (C,) vec3, the iterate X of method="nesterov" (P holds the extrapolated Y); else (0,)

    # rolling resistance (model.rolling); else (0,) arrays
    roll: wp.array  # (C,) vec2: (mu_r R, R), R the effective radius r_i r_j / (r_i + r_j) (wall: r_i), L
    M: wp.array  # (C,) vec3 (2D: float), rolling moment impulse on side b (world, in the tangent plane), M L^2/T
    MX: wp.array  # (C,) the moments of the iterate X of method="nesterov" (M holds Y's); else (0,)
    prev_M_world: wp.array  # (C,) the previous step's M (warm start)

    scene: wp.array  # (C,) int, the contact's scene (an ensemble, Model.n_scenes > 1); else (0,)

    # colouring of method="gauss_seidel" (kernels/coloring.py); else (0,) arrays
    color: wp.array  # (C,) int, each contact's colour
    color_proposal: wp.array  # (C,) int, a round's proposed colours (scratch)
    color_keep: wp.array  # (C,) int, which proposals a round keeps (scratch)
    color_order: wp.array  # (C,) int, contact indices, colour by colour
    color_count: wp.array  # (MAX_COLORS,) int, contacts of each colour
    color_start: wp.array  # (MAX_COLORS,) int, exclusive scan of color_count
    color_fill: wp.array  # (MAX_COLORS,) int, scratch fill counters
    color_state: wp.array  # (4,) int: colours, waiting flag, contacts past MAX_COLORS, sweep cursor
    color_cond: wp.array  # (1,) int, loop flag of the colouring rounds

    # warm start: the previous step's contacts
    prev_sphere_start: wp.array  # (n_spheres,) int
    prev_sphere_count: wp.array  # (n_spheres,) int
    prev_partner: wp.array  # (C,) int
    prev_P_world: wp.array  # (C,) vec3, world-frame impulse

    # body -> contacts list (deterministic gather)
    body_count: wp.array  # (n_bodies,) int
    body_start: wp.array  # (n_bodies,) int
    body_fill: wp.array  # (n_bodies,) int, scratch fill counters
    body_list: wp.array  # (2C,) int, entries 2 c (side a) or 2 c + 1 (side b)
    slot_a: wp.array  # (C,) int, position of contact c's side a in body_list
    slot_b: wp.array  # (C,) int, position of side b (walls: unused)
    entry_f: wp.array  # (2C,) vec3, each list entry's signed world impulse, M L/T
    entry_tau: wp.array  # (2C,) vec3, its angular impulse r x P about the body's centre (2D: float)

    def blocks(self, name: str = "W") -> np.ndarray:
        """The symmetric blocks `name` ("W" or "Ws") of the contacts written (count[0] of
        them) as full (n, 3, 3) (2D: (n, 2, 2)) float32 matrices."""
        if name not in ("W", "Ws"):
            raise ValueError(f"name must be 'W' or 'Ws', got {name!r}")
        n = min(int(self.count.numpy()[0]), self.capacity)
        a = getattr(self, name).numpy()[:n]  # the order of kernels.dim.sym_pack
        i = np.array([[0, 1, 2], [1, 3, 4], [2, 4, 5]]) if a.shape[-1] == 6 else np.array([[0, 1], [1, 2]])
        return a[..., i]

    @staticmethod
    def allocate(capacity: int, n_spheres: int, n_bodies: int, device, dim: int = 3,
                 method: str = "jacobi", rolling: bool = False, scenes: bool = False) -> "Contacts":
        """Buffers for `capacity` contacts; `method` (SolverSettings.method) adds what it
        needs: nesterov the iterate X, gauss_seidel the colouring; rolling (Model.rolling)
        the moment impulses; scenes (an ensemble) each contact's scene."""
        from .kernels.coloring import MAX_COLORS

        C = int(capacity)
        accelerated = method == "nesterov"
        K = int(MAX_COLORS) if method == "gauss_seidel" else 0
        Cc = C if K else 0
        Cr = C if rolling else 0
        ang = wp.vec3 if dim == 3 else float
        from .kernels.dim import TYPES

        vec, sym = TYPES[dim]["vec"], TYPES[dim]["sym"]
        with wp.ScopedDevice(device):
            return Contacts(
                capacity=C,
                count=wp.zeros(1, dtype=int),
                needed=wp.zeros(1, dtype=int),
                sphere_count=wp.zeros(n_spheres, dtype=int),
                sphere_start=wp.zeros(n_spheres, dtype=int),
                sphere_a=wp.zeros(C, dtype=int),
                partner=wp.zeros(C, dtype=int),
                body_a=wp.zeros(C, dtype=int),
                body_b=wp.zeros(C, dtype=int),
                normal=wp.zeros(C, dtype=vec),
                tangent=wp.zeros(C, dtype=vec),
                gap=wp.zeros(C, dtype=float),
                point=wp.zeros(C, dtype=vec),
                r_a=wp.zeros(C, dtype=vec),
                r_b=wp.zeros(C, dtype=vec),
                W=wp.zeros(C, dtype=sym),
                Ws=wp.zeros(C, dtype=sym),
                mu=wp.zeros(C, dtype=float),
                bias=wp.zeros(C, dtype=float),
                P=wp.zeros(C, dtype=vec),
                code=wp.zeros(C, dtype=int),
                P_accepted=wp.zeros(C if accelerated else 0, dtype=vec),
                roll=wp.zeros(Cr, dtype=wp.vec2),
                M=wp.zeros(Cr, dtype=ang),
                MX=wp.zeros(Cr if accelerated else 0, dtype=ang),
                prev_M_world=wp.zeros(Cr, dtype=ang),
                scene=wp.zeros(C if scenes else 0, dtype=int),
                color=wp.zeros(Cc, dtype=int),
                color_proposal=wp.zeros(Cc, dtype=int),
                color_keep=wp.zeros(Cc, dtype=int),
                color_order=wp.zeros(Cc, dtype=int),
                color_count=wp.zeros(K, dtype=int),
                color_start=wp.zeros(K, dtype=int),
                color_fill=wp.zeros(K, dtype=int),
                color_state=wp.zeros(4 if K else 0, dtype=int),
                color_cond=wp.zeros(1 if K else 0, dtype=int),
                prev_sphere_start=wp.zeros(n_spheres, dtype=int),
                prev_sphere_count=wp.zeros(n_spheres, dtype=int),
                prev_partner=wp.zeros(C, dtype=int),
                prev_P_world=wp.zeros(C, dtype=vec),
                body_count=wp.zeros(n_bodies, dtype=int),
                body_start=wp.zeros(n_bodies, dtype=int),
                body_fill=wp.zeros(n_bodies, dtype=int),
                body_list=wp.zeros(2 * C, dtype=int),
                slot_a=wp.zeros(C, dtype=int),
                slot_b=wp.zeros(C, dtype=int),
                entry_f=wp.zeros(2 * C, dtype=vec),
                entry_tau=wp.zeros(2 * C, dtype=wp.vec3 if dim == 3 else float),
            )


def skew_np(r: np.ndarray) -> np.ndarray:
    """Rows of r (n, 3) to cross-product matrices [r]x (n, 3, 3): [r]x v = r x v."""
    r = np.asarray(r, dtype=np.float64)
    z = np.zeros((len(r), 3, 3))
    z[:, 0, 1], z[:, 0, 2], z[:, 1, 2] = -r[:, 2], r[:, 1], -r[:, 0]
    z[:, 1, 0], z[:, 2, 0], z[:, 2, 1] = r[:, 2], -r[:, 1], r[:, 0]
    return z


def rotate_2d_np(theta: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate rows of v (n, 2) by angles theta (n,) (counter-clockwise), float64."""
    theta = np.asarray(theta, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], -1)


def quat_rotate_np(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate rows of v by unit quaternions q (xyzw), float64."""
    q = np.asarray(q, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    u = q[..., :3]
    w = q[..., 3:4]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def quat_mul_np(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of xyzw quaternions."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    av, aw = a[..., :3], a[..., 3:4]
    bv, bw = b[..., :3], b[..., 3:4]
    v = aw * bv + bw * av + np.cross(av, bv)
    w = aw * bw - np.sum(av * bv, axis=-1, keepdims=True)
    return np.concatenate([v, w], axis=-1)


def matrix_to_quat_np(R: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) to an xyzw quaternion."""
    R = np.asarray(R, dtype=np.float64)
    tr = np.trace(R)
    if tr > 0:
        s = np.sqrt(tr + 1.0) * 2
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2]) * 2
        q = [0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s]
    elif R[1, 1] > R[2, 2]:
        s = np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2]) * 2
        q = [(R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s]
    else:
        s = np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1]) * 2
        q = [(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s, (R[1, 0] - R[0, 1]) / s]
    q = np.array(q)
    return q / np.linalg.norm(q)
