"""ModelBuilder: shapes, grains and walls on the host, then `finalize(device)`."""

from __future__ import annotations

import numpy as np
import warp as wp

from . import checks
from .checks import InputError
from .kernels.enums import Wall
from .model import Model, Template, matrix_to_quat_np, quat_mul_np, quat_rotate_np, rotate_2d_np
from .shapes import Shape
from .shapes2d import Shape2D


def _finite(name, a):
    """A real, finite array (any shape; the callers check it): complex, strings, NaN, inf
    and float32 overflow are refused by name."""
    return checks.points(name, a)


def _mu(name, mu):
    return checks.real(name, mu, 0.0, 100.0)


class ModelBuilder:
    """Collects templates, grains and walls.

    ModelBuilder(dim=3, mu=0.5, mu_r=0.0): mu is the grain-grain Coulomb coefficient
    (>= 0), mu_r the grain-grain rolling-resistance coefficient (>= 0; 0: none): a contact
    carries a rolling moment impulse of at most mu_r R P_n, R = r_i r_j / (r_i + r_j) the
    effective radius of its two spheres (a wall: the sphere's radius), opposing the
    relative rolling velocity (docs/method.md, section 4). Walls take their own mu, mu_r.
    Grains are placed by the position of their shape-frame origin (`pos`) and the
    orientation of their shape frame (`quat`, xyzw; in 2D `angle`, rad); the model stores
    centres of mass and principal-frame orientations.

    dim = 2: planar grains (`grainwarp.shapes2d`), 3 DOF each; vectors (positions,
    velocities, wall normals, box corners) have 2 components, angular velocities are
    scalars, densities are per unit area.
    """

    def __init__(self, dim: int = 3, mu: float = 0.5, mu_r: float = 0.0):
        self.dim = checks.count("dim", dim, 2, 3)
        self.mu = _mu("mu", mu)
        self.mu_r = _mu("mu_r", mu_r)
        self.templates: list[Template] = []
        self._grain_template: list[np.ndarray] = []
        self._x: list[np.ndarray] = []
        self._q: list[np.ndarray] = []
        self._v: list[np.ndarray] = []
        self._w: list[np.ndarray] = []
        self._fixed: list[np.ndarray] = []
        self.walls: list[dict] = []
        self.fluid = None
        self._scenes = None  # (bodies, walls) per scene of an ensemble (`combine`)

    @classmethod
    def combine(cls, builders) -> "ModelBuilder":
        """One builder of an ensemble: scene k holds the grains and walls of builders[k]
        (each its own; all of one dimension and one grain-grain mu and mu_r), in one model
        whose steps advance every scene at once. Grains of different scenes never touch,
        a wall acts on its own scene's grains only, each scene has its own convergence test
        and statistics, and scene k gives the bits it gives alone (docs/method.md). Scenes
        may overlap in space (the usual case: replicas of one description with other
        seeds, `grainwarp.scenes.column_ensemble`). Wall w of scene k is wall
        `walls_before(k) + w` of the ensemble (`Model.scene_walls`)."""
        try:
            builders = list(builders)
        except TypeError:
            raise InputError(f"builders must be a sequence of ModelBuilder, got {type(builders).__name__}") from None
        if not builders:
            raise InputError("builders: an ensemble needs at least one scene, got none")
        for k, b in enumerate(builders):
            if not isinstance(b, ModelBuilder):
                raise InputError(f"builders[{k}] must be a ModelBuilder, got {type(b).__name__}")
            if b._scenes is not None:
                raise InputError(f"builders[{k}] is itself an ensemble; combine the scenes' own builders")
            for name in ("dim", "mu", "mu_r"):
                if getattr(b, name) != getattr(builders[0], name):
                    raise InputError(f"builders[{k}].{name} = {getattr(b, name)!r} differs from builders[0].{name} = "
                                     f"{getattr(builders[0], name)!r}: the scenes of an ensemble share it")
            if b.n_bodies == 0:
                raise InputError(f"builders[{k}] has no grains: every scene needs at least one")
        out = cls(builders[0].dim, builders[0].mu, builders[0].mu_r)
        for b in builders:
            if b.fluid is not None:
                raise InputError("ModelBuilder.combine: an ensemble of immersed scenes is not supported (each scene "
                                 "would need its own fluid); run the immersed scenes one by one")
            first = len(out.templates)
            out.templates.extend(b.templates)
            out._grain_template.extend(t + first for t in b._grain_template)
            for name in ("_x", "_q", "_v", "_w", "_fixed"):
                getattr(out, name).extend(getattr(b, name))
            out.walls.extend(dict(w) for w in b.walls)
        out._scenes = ([b.n_bodies for b in builders], [len(b.walls) for b in builders])
        return out

    @classmethod
    def replicate(cls, scene, n: int | None = None, seeds=None) -> tuple:
        """n scenes of one description: scene(seed) returns a ModelBuilder, or a tuple whose
        first item is one (the rest, e.g. wall ids, is given back per scene); seeds
        defaults to 0 .. n-1 and must have n integers (n defaults to len(seeds)). Returns (the ensemble's builder,
        [what scene(seeds[k]) returned besides the builder, for each k], the first wall of
        each scene in the ensemble)."""
        from .checks import count

        if not callable(scene):
            raise InputError(f"scene must be a function seed -> ModelBuilder, got {type(scene).__name__}")
        if seeds is not None and (isinstance(seeds, (str, bytes)) or not hasattr(seeds, "__len__")):
            raise InputError(f"seeds must be a sequence of integers (one per scene), got {seeds!r:.60}")
        if n is None and seeds is None:
            raise InputError("replicate needs n or seeds")
        if seeds is not None and len(seeds) == 0:
            raise InputError("seeds: an ensemble needs at least one seed, got none")
        n = count("n", len(seeds) if n is None else n, 1)
        if seeds is None:
            seeds = list(range(n))
        if len(seeds) != n:
            raise InputError(f"seeds must hold n = {n} integers (one per scene), got {len(seeds)}")
        seeds = [count(f"seeds[{k}]", v, 0) for k, v in enumerate(seeds)]
        parts, extras = [], []
        for v in seeds:
            got = scene(v)
            b, rest = (got[0], got[1:]) if isinstance(got, tuple) else (got, ())
            parts.append(b)
            extras.append(rest[0] if len(rest) == 1 else rest)
        first = np.concatenate([[0], np.cumsum([len(b.walls) for b in parts])[:-1]]).astype(int).tolist()
        return cls.combine(parts), extras, first

    def _open(self, what: str):
        if self._scenes is not None:
            raise InputError(f"{what}: this builder is an ensemble (ModelBuilder.combine); add grains and walls to the "
                             "scenes' own builders before combining them")

    # ------------------------------------------------------------------ templates
    def add_shape(self, shape: Shape, density: float) -> int:
        """Register a shape with a density (M/L^3, > 0; in 2D M/L^2). Returns the template id."""
        want = Shape if self.dim == 3 else Shape2D
        if not isinstance(shape, want):
            raise TypeError(f"shape must be a grainwarp.{'shapes.Shape' if self.dim == 3 else 'shapes2d.Shape2D'} "
                            f"for a {self.dim}D builder, got {type(shape).__name__}")
        density = checks.real("density", density, 0.0, lo_open=True)
        if self.dim == 2:
            return self._add_shape_2d(shape, density)
        moments, R = shape.principal_frame()
        offsets = (shape.centers - shape.centroid) @ R  # rows: R^T (c - com)
        axis = shape.axis if shape.axis is not None else R[:, int(np.argmin(moments))]
        axis = np.asarray(axis, dtype=np.float64) @ R
        self.templates.append(
            Template(
                name=shape.name,
                density=density,
                mass=density * shape.volume,
                inertia=density * moments,
                offsets=offsets,
                radii=shape.radii.copy(),
                q_principal=matrix_to_quat_np(R),
                centroid=shape.centroid.copy(),
                axis=axis / np.linalg.norm(axis),
                mass_method=shape.mass_method,
            )
        )
        return len(self.templates) - 1

    def _add_shape_2d(self, shape: Shape2D, density: float) -> int:
        phi = shape.principal_angle()
        offsets = rotate_2d_np(np.full(len(shape.radii), -phi), shape.centers - shape.centroid)
        axis = shape.axis if shape.axis is not None else np.array([np.cos(phi), np.sin(phi)])
        axis = rotate_2d_np(np.array([-phi]), axis[None])[0]
        self.templates.append(
            Template(
                name=shape.name,
                density=density,
                mass=density * shape.area,
                inertia=np.array([density * shape.polar_moment]),
                offsets=offsets,
                radii=shape.radii.copy(),
                q_principal=np.array([phi]),
                centroid=shape.centroid.copy(),
                axis=axis / np.linalg.norm(axis),
                mass_method=shape.mass_method,
            )
        )
        return len(self.templates) - 1

    # ------------------------------------------------------------------ grains
    def add_grain(self, template: int, pos, quat=None, vel=None, omega=None, angle=None, fixed: bool = False) -> int:
        """Add one grain; returns its body index. 3D: pos (3,), quat (4,) xyzw, vel (3,),
        omega (3,). 2D: pos (2,), angle (rad), vel (2,), omega (scalar). fixed: see add_grains."""
        def row(name, a):
            return None if a is None else np.reshape(_finite(name, a), (1, -1))

        start = self.n_bodies
        self.add_grains(template, row("pos", pos), row("quat", quat), row("vel", vel), row("omega", omega),
                        None if angle is None else row("angle", angle)[0], fixed=fixed)
        return start

    def add_grains(self, template: int, pos, quat=None, vel=None, omega=None, angle=None,
                   fixed: bool = False) -> np.ndarray:
        """Add n grains of one template from arrays. 3D: pos (n, 3), quat (n, 4) xyzw,
        vel (n, 3), omega (n, 3) world frame. 2D: pos (n, 2), angle (n,) rad, vel (n, 2),
        omega (n,). fixed=True: grains that contacts and gravity do not move (a glued rough
        floor, an obstacle; with vel, or velocities set between steps, a kinematic body
        such as a lifted gate: it moves at its velocity): zero inverse mass and inertia, no
        contacts with walls or with other fixed grains; omega must be zero. Returns their
        body indices."""
        self._open("add_grains")
        if not isinstance(fixed, (bool, np.bool_)):
            raise InputError(f"fixed must be True or False, got {fixed!r}")
        if fixed and omega is not None and np.any(np.asarray(omega, dtype=float) != 0):
            raise InputError("omega: a fixed grain does not turn; give zeros or leave omega out")
        ids = self._add_grains(template, pos, quat, vel, omega, angle)
        self._fixed.append(np.full(len(ids), bool(fixed)))
        return ids

    def _add_grains(self, template, pos, quat, vel, omega, angle) -> np.ndarray:
        if not self.templates:
            raise InputError("template: no shapes yet; add_shape() first returns the id to use")
        if not isinstance(template, (int, np.integer)) or isinstance(template, (bool, np.bool_)):
            raise InputError(f"template must be an id from add_shape (an int in [0, {len(self.templates) - 1}]), "
                             f"got {template!r}")
        template = checks.count("template", template, 0, len(self.templates) - 1)
        if self.dim == 2:
            if quat is not None:
                raise ValueError("a 2D grain takes angle (rad), not quat")
            return self._add_grains_2d(template, pos, angle, vel, omega)
        if angle is not None:
            raise ValueError("a 3D grain takes quat (xyzw), not angle")
        pos = _finite("pos", pos)
        if pos.ndim > 2 or pos.shape[-1] != 3:
            raise ValueError(f"pos must have shape (n, 3) in 3D, got {pos.shape}")
        pos = pos.reshape(-1, 3)
        n = len(pos)
        quat = _finite("quat", np.tile([0, 0, 0, 1.0], (n, 1)) if quat is None else quat)
        if quat.shape[-1] != 4:
            raise ValueError(f"quat must have shape (n, 4) (xyzw), got {quat.shape}")
        quat = quat.reshape(-1, 4)
        vel = _finite("vel", np.zeros((n, 3)) if vel is None else vel)
        omega = _finite("omega", np.zeros((n, 3)) if omega is None else omega)
        for name, a in (("vel", vel), ("omega", omega)):
            if a.shape[-1] != 3:
                raise ValueError(f"{name} must have shape (n, 3) in 3D, got {a.shape}")
        vel, omega = vel.reshape(-1, 3), omega.reshape(-1, 3)
        for name, a in (("quat", quat), ("vel", vel), ("omega", omega)):
            if len(a) != n:
                raise ValueError(f"{name} has {len(a)} rows but pos has {n}")
        qn = np.linalg.norm(quat, axis=1)
        if np.any(qn < 1e-12):
            raise ValueError("quat must have non-zero norm")
        quat = quat / qn[:, None]
        t = self.templates[template]
        q_body = quat_mul_np(quat, np.broadcast_to(t.q_principal, quat.shape))
        x_body = pos + quat_rotate_np(quat, np.broadcast_to(t.centroid, pos.shape))
        first = self.n_bodies
        self._grain_template.append(np.full(n, template, dtype=np.int32))
        self._x.append(x_body)
        self._q.append(q_body)
        self._v.append(vel)
        self._w.append(omega)
        return np.arange(first, first + n)

    def _add_grains_2d(self, template, pos, angle, vel, omega):
        pos = _finite("pos", pos)
        if pos.ndim > 2 or pos.shape[-1] != 2:
            raise ValueError(f"pos must have shape (n, 2) in 2D, got {pos.shape}")
        pos = pos.reshape(-1, 2)
        n = len(pos)
        angle = _finite("angle", np.zeros(n) if angle is None else angle).reshape(-1)
        vel = _finite("vel", np.zeros((n, 2)) if vel is None else vel)
        if vel.shape[-1] != 2:
            raise ValueError(f"vel must have shape (n, 2) in 2D, got {vel.shape}")
        vel = vel.reshape(-1, 2)
        omega = _finite("omega", np.zeros(n) if omega is None else omega).reshape(-1)
        for name, a in (("angle", angle), ("vel", vel), ("omega", omega)):
            if len(a) != n:
                raise ValueError(f"{name} has {len(a)} rows but pos has {n}")
        t = self.templates[template]
        first = self.n_bodies
        self._grain_template.append(np.full(n, template, dtype=np.int32))
        self._x.append(pos + rotate_2d_np(angle, np.broadcast_to(t.centroid, pos.shape)))
        self._q.append(angle + t.q_principal[0])
        self._v.append(vel)
        self._w.append(omega)
        return np.arange(first, first + n)

    @property
    def grain_positions(self) -> np.ndarray:
        """(n_bodies, dim) the centres of mass of the grains added so far."""
        return np.concatenate(self._x) if self._x else np.zeros((0, self.dim))

    @property
    def n_bodies(self) -> int:
        return int(sum(len(a) for a in self._x))

    # ------------------------------------------------------------------ walls
    def add_plane(self, normal, point=None, mu: float = 0.5, remove_at: float = np.inf, name: str = "",
                  mu_r: float = 0.0) -> int:
        """An infinite plane (2D: a line) through `point` with `normal` pointing to the side
        grains live on. `remove_at`: time at which the wall disappears (a gate). Returns
        the wall id."""
        self._open("add_plane")
        d = self.dim
        n = self._vector("normal", normal)
        ln = np.linalg.norm(n)
        if ln < 1e-12:
            raise ValueError("normal must have non-zero length")
        n = n / ln
        p = self._vector("point", np.zeros(d) if point is None else point)
        self.walls.append(dict(kind=Wall.PLANE, normal=n, offset=float(n @ p), lo=np.zeros(d), hi=np.zeros(d),
                               mu=_mu("mu", mu), mu_r=_mu("mu_r", mu_r), remove_at=self._remove_at(remove_at),
                               name=name or f"plane{len(self.walls)}"))
        return len(self.walls) - 1

    def add_box(self, lo, hi, mu: float = 0.5, remove_at: float = np.inf, name: str = "", mu_r: float = 0.0) -> int:
        """A solid axis-aligned box [lo, hi] (2D: a rectangle) that grains stay out of.
        Returns the wall id."""
        self._open("add_box")
        lo = self._vector("lo", lo)
        hi = self._vector("hi", hi)
        if np.any(hi <= lo):
            raise ValueError(f"box needs hi > lo on every axis, got lo={lo}, hi={hi}")
        self.walls.append(dict(kind=Wall.BOX, normal=np.zeros(self.dim), offset=0.0, lo=lo, hi=hi, mu=_mu("mu", mu),
                                mu_r=_mu("mu_r", mu_r),
                               remove_at=self._remove_at(remove_at), name=name or f"box{len(self.walls)}"))
        return len(self.walls) - 1

    def add_line(self, normal, point=None, mu: float = 0.5, remove_at: float = np.inf, name: str = "",
                 mu_r: float = 0.0) -> int:
        """2D name of `add_plane`: the line through `point` with `normal` (2,)."""
        if self.dim != 2:
            raise ValueError("add_line is for 2D builders; use add_plane in 3D")
        return self.add_plane(normal, point, mu=mu, remove_at=remove_at, name=name, mu_r=mu_r)

    # ------------------------------------------------------------------ fluid
    def add_fluid(self, density: float, viscosity: float, spacing: float, lo, hi, sides: dict | None = None,
                  inflow: dict | None = None, drag: str = "di_felice", every: int = 1, tol: float = 1e-6,
                  max_iter: int | None = None, coupling: str = "mixture", walls: bool = True,
                  solver: str = "auto"):
        """Immerse the scene in a fluid filling the box [lo, hi] (3D only): `grainwarp.fluid.Fluid`
        says what each argument is. The grains must lie inside the box (checked by
        `Simulation`, with the cells' width against the grains' size). Returns the Fluid."""
        from .fluid import Fluid

        if self.dim != 3:
            raise InputError("add_fluid: immersed grains are 3D only (the drag laws are those of spheres); this "
                             "builder is 2D")
        if self.fluid is not None:
            raise InputError("add_fluid: the scene already has a fluid")
        self.fluid = Fluid(density=density, viscosity=viscosity, spacing=spacing, lo=lo, hi=hi, sides=dict(sides or {}),
                           inflow=dict(inflow or {}), drag=drag, every=every, tol=tol, max_iter=max_iter,
                           coupling=coupling, walls=walls, solver=solver).check()
        return self.fluid

    def _vector(self, name, a):
        a = _finite(name, a)
        if a.shape != (self.dim,):
            raise ValueError(f"{name} must have {self.dim} components in a {self.dim}D scene, got shape {a.shape}")
        return a

    @staticmethod
    def _remove_at(t):
        return checks.real("remove_at", t, allow_inf=True)

    # ------------------------------------------------------------------ finalize
    def finalize(self, device=None, overlap_tol: float = 0.05) -> Model:
        """Build the Model on `device` ('cpu', 'cuda:0', ...). Raises ValueError when
        there are no grains, or when two grains (or a grain and a wall) overlap by more
        than overlap_tol times the smaller sphere radius."""
        if self.n_bodies == 0:
            raise ValueError("the scene is empty: add at least one grain before finalize()")
        overlap_tol = checks.real("overlap_tol", overlap_tol, lo=0.0, allow_inf=True)
        device = wp.get_device(device)
        tmpl = np.concatenate(self._grain_template)
        x = np.concatenate(self._x)
        q = np.concatenate(self._q)
        # per-template tables indexed by arrays: no per-grain Python (a million grains in ~1 s)
        T = self.templates
        t_count = np.array([len(t.radii) for t in T], dtype=np.int32)
        t_first = np.concatenate([[0], np.cumsum(t_count)[:-1]])
        t_off = np.concatenate([t.offsets for t in T])
        t_rad = np.concatenate([t.radii for t in T])
        counts = t_count[tmpl]
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int32)
        sph_body = np.repeat(np.arange(len(tmpl), dtype=np.int32), counts)
        local = np.arange(len(sph_body)) - np.repeat(starts, counts)
        src = np.repeat(t_first[tmpl], counts) + local
        offsets, radii = t_off[src], t_rad[src]
        for t in T:  # float32 on the device: masses, moments and their inverses must fit
            for what, v in (("mass", t.mass), ("principal moments", np.min(t.inertia)), ("principal moments", np.max(t.inertia))):
                if not (checks.F32_TINY * 1e3 < v < checks.F32_MAX * 1e-3 and checks.F32_TINY * 1e3 < 1.0 / v):
                    raise InputError(f"template {t.name!r} (density {t.density:g}): its {what} {v:.3g} or the "
                                     f"inverse leaves float32's range ({checks.F32_TINY:.2g} .. {checks.F32_MAX:.2g}, "
                                     "with a margin of 1e3); choose units that keep masses near 1")
        mass = np.array([t.mass for t in T])[tmpl]
        inertia = np.stack([t.inertia for t in T])[tmpl]
        d = self.dim
        if d == 2:
            inertia = inertia[:, 0]
        fixed = np.concatenate(self._fixed) if self._fixed else np.zeros(len(tmpl), bool)
        inv_mass, inv_inertia = 1.0 / mass, 1.0 / inertia
        inv_mass[fixed] = 0.0
        inv_inertia[fixed] = 0.0
        bodies, n_walls = self._scenes or ([len(tmpl)], [len(self.walls)])
        body_start = np.concatenate([[0], np.cumsum(bodies)])
        wall_start = np.concatenate([[0], np.cumsum(n_walls)])
        if np.isfinite(overlap_tol):
            rot = rotate_2d_np if d == 2 else quat_rotate_np
            sph_x = x[sph_body] + rot(q[sph_body], offsets)
            for k in range(len(bodies)):  # scene by scene: scenes may overlap in space
                sl = slice(starts[body_start[k]], starts[body_start[k + 1]] if k + 1 < len(bodies) else len(radii))
                _check_overlaps(sph_x[sl], radii[sl], sph_body[sl], self.walls[wall_start[k]:wall_start[k + 1]],
                                overlap_tol, fixed[sph_body[sl]])

        walls = self.walls or [dict(kind=Wall.PLANE, normal=np.eye(d)[-1], offset=0.0, lo=np.zeros(d),
                                    hi=np.zeros(d), mu=0.0, mu_r=0.0, remove_at=-np.inf, name="none")]
        # a placeholder wall (already removed) keeps arrays non-empty when there are no walls
        vec, ivec = (wp.vec3, wp.vec3) if d == 3 else (wp.vec2, float)
        with wp.ScopedDevice(device):
            f32 = np.float32
            model = Model(
                device=device,
                dim=self.dim,
                n_bodies=len(tmpl),
                n_spheres=len(radii),
                n_walls=len(walls),
                mu=self.mu,
                mu_r=self.mu_r,
                templates=list(self.templates),
                r_max=float(radii.max()),
                r_min=float(radii.min()),
                body_inv_mass=wp.array(inv_mass.astype(f32), dtype=float),
                body_inertia=wp.array(inertia.astype(f32), dtype=ivec),
                body_inv_inertia=wp.array(inv_inertia.astype(f32), dtype=ivec),
                body_sphere_start=wp.array(starts, dtype=int),
                body_sphere_count=wp.array(counts, dtype=int),
                body_template=tmpl,
                body_mass_host=mass,
                sphere_body=wp.array(sph_body, dtype=int),
                sphere_offset=wp.array(offsets.astype(f32), dtype=vec),
                sphere_radius=wp.array(radii.astype(f32), dtype=float),
                wall_kind=wp.array(np.array([w["kind"] for w in walls], dtype=np.int32), dtype=int),
                wall_normal=wp.array(np.array([w["normal"] for w in walls], dtype=f32), dtype=vec),
                wall_offset=wp.array(np.array([w["offset"] for w in walls], dtype=f32), dtype=float),
                wall_lo=wp.array(np.array([w["lo"] for w in walls], dtype=f32), dtype=vec),
                wall_hi=wp.array(np.array([w["hi"] for w in walls], dtype=f32), dtype=vec),
                wall_mu=wp.array(np.array([w["mu"] for w in walls], dtype=f32), dtype=float),
                wall_mu_r=wp.array(np.array([w["mu_r"] for w in walls], dtype=f32), dtype=float),
                wall_remove_at=wp.array(np.array([w["remove_at"] for w in walls], dtype=f32), dtype=float),
                wall_host=[dict(w) for w in self.walls],
                x0=x,
                q0=q,
                v0=np.concatenate(self._v),
                w0=np.concatenate(self._w),
                scene_body_start=body_start,
                scene_wall_start=wall_start,
                fluid=self.fluid,
            )
        return model


def _check_overlaps(sph_x, radii, sph_body, walls, tol, fixed=None):
    """Raise if spheres of different grains, or a sphere and an active wall, overlap by
    more than tol * (smaller radius); fixed (per sphere): glued grains may overlap each
    other and the walls (they never touch them)."""
    from scipy.spatial import cKDTree

    tree = cKDTree(sph_x)
    pairs = tree.query_pairs(r=2.0 * float(radii.max()), output_type="ndarray")
    if len(pairs):
        i, j = pairs[:, 0], pairs[:, 1]
        keep = sph_body[i] != sph_body[j]
        if fixed is not None:
            keep &= ~(fixed[i] & fixed[j])
        i, j = i[keep], j[keep]
        depth = radii[i] + radii[j] - np.linalg.norm(sph_x[i] - sph_x[j], axis=1)
        lim = tol * np.minimum(radii[i], radii[j])
        bad = np.nonzero(depth > lim)[0]
        if len(bad):
            k = bad[np.argmax(depth[bad] / lim[bad])]
            raise ValueError(
                f"grains {sph_body[i[k]]} and {sph_body[j[k]]} overlap by {depth[k]:.3g} at the start, more than "
                f"overlap_tol={tol} x radius ({lim[k]:.3g}); move them apart or raise overlap_tol"
            )
    for w in walls:
        if not w["remove_at"] > 0:
            continue
        if w["kind"] == Wall.PLANE:
            depth = radii - (sph_x @ w["normal"] - w["offset"])
        else:
            inside = np.all((sph_x > w["lo"] - radii[:, None]) & (sph_x < w["hi"] + radii[:, None]), axis=1)
            closest = np.clip(sph_x, w["lo"], w["hi"])
            depth = np.where(inside, radii - np.linalg.norm(sph_x - closest, axis=1), -np.inf)
        if fixed is not None:
            depth = np.where(fixed, -np.inf, depth)
        bad = np.nonzero(depth > tol * radii)[0]
        if len(bad):
            k = bad[np.argmax(depth[bad])]
            raise ValueError(
                f"grain {sph_body[k]} overlaps wall {w['name']!r} by {depth[k]:.3g} at the start, more than "
                f"overlap_tol={tol} x radius; move it or raise overlap_tol"
            )
