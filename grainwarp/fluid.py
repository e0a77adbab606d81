"""Immersed grains: a volume-averaged fluid on a regular grid, two-way coupled to the grains.

`Fluid` declares the fluid (`ModelBuilder.add_fluid`); a Simulation of a model that has one
allocates a `FluidRun` (its fields and work arrays) and runs two more stages each step:

    detect -> couple (porosity, the fluid's force on each sphere, the grains' velocity and
    angular momentum kicked by it, its opposite deposited for the fluid) -> the grain step
    (free velocities, contacts, solve, integrate) -> advance (the fluid's predictor with the
    exchanged momentum, the pressure solve, the projection)

Formulation (docs/immersed.md): the mixture coupling (set II of Zhou et al. 2010, the
grains' drag implicit against the mixture's flux) or set I ("model A": the fluid carries
-eps grad p, each grain feels -V grad p and the drag law), on a MAC grid, explicit
upwind advection and viscosity, a projection onto div(eps u) = -d eps / dt whose
variable-coefficient Poisson problem is solved matrix-free by Warp's conjugate gradient
(`warp.optim.linear.cg`, Jacobi preconditioner) inside the step's graph; the scene's walls
inside the box block the cells wholly in their solid (`Fluid.walls`). 3D only.

Field shapes (n = (nx, ny, nz) cells of `spacing` h, C = nx ny nz):
    vel (3, nx + 1, ny + 1, nz + 1) float: face velocities (component a on the a-faces)
    p, eps, eps_prev (C,) float: pressure (Pa, gauge: 0 on open sides), porosity now and a step ago
    cells are ordered (i ny + j) nz + k.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import warp as wp
import warp.optim.linear as wpl

from .checks import InputError, choice, count, real
from .kernels import fluid_coupling as kc
from .kernels import fluid_grid as kg
from .kernels import fluid_step as ks

SIDES = ("x_lo", "x_hi", "y_lo", "y_hi", "z_lo", "z_hi")
KINDS = {"wall": 0, "slip": 1, "open": 2, "inflow": 3}
DRAGS = {"di_felice": 0, "gidaspow": 1, "stokes": 2, "holzer_sommerfeld": 3}
COUPLINGS = {"set_i": 0, "mixture": 1}  # kernels/fluid_grid SET_I, MIXTURE
SOLVERS = ("auto", "warp", "scipy")  # the pressure solve's conjugate gradient (Fluid.solver)
MIN_CELL_DIAMETERS = 2.0  # a cell at least this many grain diameters wide (unresolved coupling)

# the largest dt B / m (the grain step over the drag response time of the most strongly
# dragged grain) a set I run is warned below: its grains' pressure force is explicit, and
# past about 1 it sets off a step-to-step oscillation of the pressure in a packed bed (a
# column of 1,918 spheres in a 0.1 Pa s liquid: stable to 1.48 for 0.1 s from one packed
# state, diverged at 0.96 in a denser one; the mixture coupling ran the denser one at 27;
# docs/immersed.md, section 4)
COUPLING_LIMIT = 1.0


@dataclass
class Fluid:
    """A Newtonian fluid filling the box [lo, hi] (3D), on cells `spacing` wide.

    density (M/L^3) and viscosity (dynamic, M/(L T)) > 0; spacing: the cell width h; the
    box must hold a whole number of cells along each axis (to 1e-6 h) and contain every
    grain; sides: the condition of each side, {"x_lo": "wall", ...}, from "wall" (no slip,
    the default), "slip", "open" (pressure 0: a free top; the fluid may leave or enter)
    and "inflow" (a given superficial velocity into the domain, `inflow`, and no slip along
    the side: a distributor plate); drag: "di_felice" (default), "gidaspow" (Ergun below
    eps = 0.8, Wen and Yu above), "stokes" (3 pi mu d U, the creeping-flow limit) or
    "holzer_sommerfeld" (a whole grain's drag by its shape and orientation, Holzer and
    Sommerfeld 2008, through its equivalent ellipsoid, `grain_shape_factors`, in Di Felice's
    voidage function; shared among its spheres by volume, each at its own slip); every:
    the fluid steps once every `every` grain steps (its time step every * dt); tol and
    max_iter: the pressure solve's relative residual and cap (max_iter None, the default:
    max(400, 10 x the grid's longest side), since the Jacobi-preconditioned CG needs
    iterations in proportion to the grid's side: 62, 135 and 306 for 9^3, 19^3 and 41^3
    cells to 1e-6, and more than 400 for 61^3, on an H100, docs/immersed.md section 4); coupling: "mixture" (the
    default: set II, the fluid's momentum carries -grad p, each grain its buoyancy
    -rho_f V g and the drag beta / eps^2 (u_mix - v) toward the mixture's volume flux,
    implicit in its velocity: a packed column held at dt B / m = 27) or "set_i" (the fluid
    carries -eps grad p, each grain -V grad p and beta (u_f - v): unstable in a packed bed
    once dt B / m passes about 1; docs/immersed.md, sections 2 and 4); walls: the scene's
    walls are fluid boundaries too (the default): a cell wholly behind an active plane or
    inside an active box is solid, its faces closed, until the wall is removed (a gate
    holds the fluid as it holds the grains; walls on the box's sides block nothing);
    solver: the pressure solve's conjugate gradient, "auto" (the default: Warp's
    `warp.optim.linear.cg` on a CUDA device, looping inside the step's graph; SciPy's on the
    CPU, where its iterations are about 50 times faster: docs/immersed.md, section 4),
    "warp" (Warp's on any device: on the CPU it runs the GPU's code path, to check it, at
    its CPU cost) or "scipy" (CPU devices only).
    """

    density: float
    viscosity: float
    spacing: float
    lo: tuple
    hi: tuple
    sides: dict = field(default_factory=dict)
    inflow: dict = field(default_factory=dict)
    drag: str = "di_felice"
    every: int = 1
    tol: float = 1e-6
    max_iter: int | None = None
    coupling: str = "mixture"
    walls: bool = True
    solver: str = "auto"

    def check(self):
        self.density = real("Fluid.density", self.density, lo=0.0, lo_open=True)
        self.viscosity = real("Fluid.viscosity", self.viscosity, lo=0.0, lo_open=True)
        self.spacing = real("Fluid.spacing", self.spacing, lo=0.0, lo_open=True)
        lo = np.asarray(self.lo, dtype=np.float64)
        hi = np.asarray(self.hi, dtype=np.float64)
        if lo.shape != (3,) or hi.shape != (3,) or not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise InputError(f"Fluid.lo and Fluid.hi must be 3 finite numbers each, got {self.lo!r} and {self.hi!r}")
        cells = (hi - lo) / self.spacing
        n = np.rint(cells)
        if np.any(n < 1) or np.any(np.abs(cells - n) > 1e-6 * np.maximum(n, 1)):
            raise InputError(f"Fluid: the box {lo.tolist()} .. {hi.tolist()} must hold a whole number (>= 1) of "
                             f"cells of spacing {self.spacing:g} along each axis; it holds {cells.tolist()}")
        self.lo, self.hi = tuple(lo), tuple(hi)
        self.shape = tuple(int(x) for x in n)
        bad = set(self.sides) - set(SIDES)
        if bad:
            raise InputError(f"Fluid.sides: unknown side {sorted(bad)[0]!r}; the sides are {list(SIDES)}")
        for s in SIDES:
            choice(f"Fluid.sides[{s!r}]", self.sides.get(s, "wall"), list(KINDS))
        bad = set(self.inflow) - {s for s in SIDES if self.sides.get(s) == "inflow"}
        if bad:
            raise InputError(f"Fluid.inflow: side {sorted(bad)[0]!r} is not an inflow side (Fluid.sides)")
        for s, v in self.inflow.items():
            real(f"Fluid.inflow[{s!r}]", v)
        choice("Fluid.drag", self.drag, list(DRAGS))
        choice("Fluid.coupling", self.coupling, list(COUPLINGS))
        choice("Fluid.solver", self.solver, list(SOLVERS))
        if not isinstance(self.walls, (bool, np.bool_)):
            raise InputError(f"Fluid.walls must be True or False, got {self.walls!r}")
        self.walls = bool(self.walls)
        self.every = count("Fluid.every", self.every, 1, 10**6)
        self.tol = real("Fluid.tol", self.tol, lo=0.0, lo_open=True, hi=1.0)
        if self.max_iter is None:
            self.max_iter = max(400, 10 * max(self.shape))
        self.max_iter = count("Fluid.max_iter", self.max_iter, 1, 10**6)
        return self

    @property
    def bc(self) -> np.ndarray:
        return np.array([KINDS[self.sides.get(s, "wall")] for s in SIDES], dtype=np.int32)

    def check_model(self, model, sphere_x: np.ndarray, sphere_r: np.ndarray, grain_d: np.ndarray):
        """Refuse a fluid the grains do not fit: 2D models, grains outside the box, and
        cells narrower than MIN_CELL_DIAMETERS grain diameters (the unresolved drag and
        porosity need several grains in a cell)."""
        if model.dim != 3:
            raise InputError("Fluid: immersed grains are 3D only (the drag laws are those of spheres); this model "
                             "is 2D")
        lo, hi = np.asarray(self.lo), np.asarray(self.hi)
        slack = 0.1 * sphere_r[:, None]  # a grain resting on a wall at the box's face sinks into it a little
        out = np.any((sphere_x - sphere_r[:, None] < lo - slack) | (sphere_x + sphere_r[:, None] > hi + slack), axis=1)
        if out.any():
            k = int(np.argmax(out))
            raise InputError(f"Fluid: the fluid box {lo.tolist()} .. {hi.tolist()} must contain the grains; sphere "
                             f"{k} (centre {np.round(sphere_x[k], 6).tolist()}, radius {sphere_r[k]:g}) is not inside")
        d = float(np.max(grain_d))
        if self.spacing < MIN_CELL_DIAMETERS * d * (1 - 1e-5):  # (d from float32 volumes)
            raise InputError(f"Fluid.spacing = {self.spacing:g} is below {MIN_CELL_DIAMETERS:g} grain diameters "
                             f"({MIN_CELL_DIAMETERS * d:.4g}, volume-equivalent diameter {d:.4g}): the unresolved "
                             "coupling averages over several grains a cell; use cells at least that wide")


def grain_shape_factors(template) -> tuple:
    """(semi-axes (3,) in the principal frame, sphericity, volume-equivalent diameter) of a
    template's equivalent ellipsoid: the solid ellipsoid with the template's principal
    moments per unit mass (I_1 = m (b^2 + c^2) / 5, ...), scaled to the grain's union
    volume; its surface by Thomsen's formula (p = 1.6075, within 1.1 %). A sphere gives
    (r, r, r), 1, 2 r; a rod of aspect 3, a prolate ellipsoid of axis ratio about 2.4."""
    m = float(template.mass)
    I = np.asarray(template.inertia, dtype=np.float64)
    sq = 2.5 / m * (I.sum() - 2.0 * I)  # a^2 = 5 (I_2 + I_3 - I_1) / (2 m), ...
    ax = np.sqrt(np.maximum(sq, 1e-30))
    V = m / float(template.density)
    ax = ax * (V / (4.0 / 3.0 * np.pi * np.prod(ax))) ** (1.0 / 3.0)
    p = 1.6075
    a, b, c = ax
    S = 4.0 * np.pi * (((a * b) ** p + (a * c) ** p + (b * c) ** p) / 3.0) ** (1.0 / p)
    d = (6.0 * V / np.pi) ** (1.0 / 3.0)
    return ax, float(min(1.0, np.pi * d * d / S)), float(d)


def drag_force(law: str, density: float, viscosity: float, d: float, u: float) -> float:
    """The drag (N) of one sphere of diameter d at slip speed u >= 0 in the clear fluid
    (eps = 1), float64, as `kernels/fluid_coupling.drag_coefficient` gives it there:
    di_felice, gidaspow (Wen and Yu at eps = 1), stokes; holzer_sommerfeld with the
    sphericities of a sphere (1, 1)."""
    choice("law", law, DRAGS)
    if law == "stokes":
        return 3.0 * np.pi * viscosity * d * u
    re = max(density * u * d / viscosity, 1e-12)
    if law == "di_felice":
        cd = (0.63 + 4.8 / np.sqrt(re)) ** 2
    elif law == "gidaspow":
        cd = 24.0 / re * (1.0 + 0.15 * re**0.687) if re < 1000.0 else 0.44
    else:
        cd = 24.0 / re + 3.0 / np.sqrt(re) + 0.42
    return 0.5 * cd * density * 0.25 * np.pi * d * d * u * u


def terminal_velocity(law: str, density: float, viscosity: float, d: float, grain_density: float,
                      g: float = 9.81) -> float:
    """The terminal settling speed (m/s) of a sphere of diameter d and density grain_density
    alone in the fluid by the drag law `law` (the root of drag_force(u) = (rho_s - rho_f)
    (pi d^3 / 6) g); 0 for a grain no denser than the fluid."""
    from scipy.optimize import brentq

    real("d", d, 0.0, lo_open=True)
    weight = (grain_density - density) * np.pi * d**3 / 6.0 * g
    if weight <= 0.0:
        return 0.0
    hi = 1.0
    while drag_force(law, density, viscosity, d, hi) < weight:
        hi *= 10.0
    return float(brentq(lambda u: drag_force(law, density, viscosity, d, u) - weight, 0.0, hi, xtol=1e-15,
                        rtol=1e-13))


def sphere_volumes(model) -> np.ndarray:
    """(n_spheres,) each sphere's share of its grain's union volume (the template's
    mass / density, shared in proportion to r^3): the porosity counts overlaps once."""
    r = model.sphere_radius.numpy().astype(np.float64)
    body = model.sphere_body_host
    vol = np.array([t.mass / t.density for t in model.templates])[model.body_template]
    r3 = r**3
    tot = np.bincount(body, weights=r3, minlength=model.n_bodies)
    return vol[body] * r3 / tot[body]


class FluidRun:
    """The fluid's fields (`vel`, `p`, `eps`, `eps_prev`, `phi`) and work arrays for one
    Simulation; `stats` (4,) the last fluid step's [max CFL, max solid fraction, max
    continuity residual, non-finite cells] (`kernels/fluid_step.fluid_stats`)."""

    # what a run's snapshot and a checkpoint keep of the fluid
    FIELDS = ("vel", "p", "phi", "eps", "eps_prev", "exchange", "exchange_sum")

    def __init__(self, model, spec: Fluid, dt: float, gravity):
        spec.check()
        self.spec = spec
        self.model = model
        sv = sphere_volumes(model)
        x = model.sphere_world(model.x0, model.q0)
        spec.check_model(model, x, model.sphere_radius.numpy(), (6.0 * np.bincount(model.sphere_body_host, sv)
                                                               / np.pi) ** (1.0 / 3.0))
        self.dt_grain = float(dt)
        self.dt = float(dt) * spec.every
        h = spec.spacing
        nu = spec.viscosity / spec.density
        if nu * self.dt / h**2 > 1.0 / 6.0:
            raise InputError(f"Fluid: the explicit viscous step needs nu dt_f / h^2 <= 1/6; nu = {nu:g}, dt_f = "
                             f"{self.dt:g} (every {spec.every} grain steps), h = {h:g} give {nu * self.dt / h**2:.3g}: "
                             "lower Fluid.every or dt, or use wider cells")
        self.n = wp.vec3i(*spec.shape)
        self.cells = int(np.prod(spec.shape))
        nx, ny, nz = spec.shape
        self.lo = wp.vec3(*np.asarray(spec.lo, np.float32))
        self.h = float(h)
        self.rho = float(spec.density)
        self.mu = float(spec.viscosity)
        self.nu = float(nu)
        self.gravity = wp.vec3(*np.asarray(gravity, np.float32))
        self.law = DRAGS[spec.drag]
        self.form = COUPLINGS[spec.coupling]
        bc = spec.bc
        self.pin = 0.0 if np.any(bc == KINDS["open"]) else 1.0
        inflow = np.zeros(6, np.float32)
        for s, v in spec.inflow.items():
            inflow[SIDES.index(s)] = v
        C, S, N = self.cells, model.n_spheres, model.n_bodies
        with wp.ScopedDevice(model.device):
            self.bc = wp.array(bc, dtype=int)
            self.inflow = wp.array(inflow, dtype=float)
            self.vel = wp.zeros((3, nx + 1, ny + 1, nz + 1), dtype=float)
            self.vel_star = wp.zeros_like(self.vel)
            self.p = wp.zeros(C, dtype=float)
            self.phi = wp.zeros(C, dtype=float)
            self.rhs = wp.zeros(C, dtype=float)
            self.inv_diag = wp.zeros(C, dtype=float)
            self.eps = wp.ones(C, dtype=float)
            self.eps_prev = wp.ones(C, dtype=float)
            self.solid = wp.zeros(C, dtype=wp.int64)
            self.solid_flux = wp.zeros((3, C), dtype=wp.int64)
            self.sphere_eps = wp.zeros(S, dtype=float)
            factors = [grain_shape_factors(t) for t in model.templates]
            bt = np.asarray(model.body_template)
            self.grain_axes = wp.array(np.array([f[0] for f in factors], np.float32)[bt], dtype=wp.vec3)
            self.grain_sphericity = wp.array(np.array([f[1] for f in factors], np.float32)[bt], dtype=float)
            self.grain_d = wp.array(np.array([f[2] for f in factors], np.float32)[bt], dtype=float)
            self.exchange = wp.zeros((3, C), dtype=wp.int64)
            self.stiff = wp.zeros(C, dtype=wp.int64)
            self.exchange_sum = wp.zeros(1, dtype=wp.vec3d)
            self.cell_u = wp.zeros(C, dtype=wp.vec3)
            self.cell_grad_p = wp.zeros(C, dtype=wp.vec3)
            self.sphere_volume = wp.array(sv.astype(np.float32), dtype=float)
            self.sphere_beta = wp.zeros(S, dtype=float)
            self.sphere_target = wp.zeros(S, dtype=wp.vec3)
            self.sphere_pressure = wp.zeros(S, dtype=wp.vec3)
            # the grains' own inverse masses; the run's model holds 1 / (m + dt B) instead
            self.inv_mass0 = wp.clone(model.body_inv_mass)
            self.stats = wp.zeros(10, dtype=float)
            self.blocked = wp.zeros(C, dtype=int)
            self.pin_cell = wp.zeros(1, dtype=int)
            self._t_all_walls = wp.array([-np.inf], dtype=float)  # a time before every removal
        dev = model.device
        # walls that can block a cell: only then is the mask made every step
        self.blocking = False
        if spec.walls and len(model.wall_host) > 0:
            self.block(self._t_all_walls, model.wall_remove_at)
            self.blocking = bool(self.blocked.numpy().any())  # (a Simulation then sets the cells of its start)
        if spec.solver == "scipy" and dev.is_cuda:
            raise InputError(f"Fluid.solver = 'scipy' runs on the CPU only; the model is on {dev} (use 'auto' or "
                             "'warp': Warp's conjugate gradient, inside the step's graph)")
        self.device_solve = dev.is_cuda or spec.solver == "warp"
        if self.device_solve:
            A = wpl.LinearOperator((C, C), float, dev, self._matvec)
            M = wpl.LinearOperator((C, C), float, dev, self._precondition)
            # the solve loops on the device (check_every=0: a conditional node in the step's
            # graph); atol: Warp takes max(tol |b|, atol), atol = tol when not given, and tol
            # is relative here
            self.cg = wpl.cg(A, self.rhs, self.phi, tol=spec.tol, atol=1e-30, maxiter=spec.max_iter, M=M,
                             check_every=0, use_cuda_graph=True, run=False)
        else:
            self.cg = self._host_cg
            with wp.ScopedDevice(dev):
                self._trip = (wp.zeros(7 * C, dtype=int), wp.zeros(7 * C, dtype=int), wp.zeros(7 * C, dtype=float))
            self._host_asm = wp.launch(ks.poisson_triplets, dim=spec.shape, inputs=[
                self.form, self.n, self.bc, self.pin, self.pin_cell, self.blocked, self.eps, self.stiff, *self._trip],
                device=dev, record_cmd=True)
            self._host_ops = self._host_operators()
        self.host_iters = 0
        self.host_unconverged = 0
        self._first = True

    def reset_stats(self):
        """Start a batch's fluid statistics (`stats`, and the host solve's counts) afresh."""
        self.stats.zero_()
        self.host_iters, self.host_unconverged = 0, 0

    def block(self, time, wall_remove_at):
        """The cells blocked by the walls active at time[0] (`kernels/fluid_grid.block_cells`)."""
        m = self.model
        self.pin_cell.fill_(self.cells)
        wp.launch(kg.block_cells, dim=self.spec.shape, inputs=[self.lo, self.h, self.n, int(self.spec.walls),
                  m.wall_kind, m.wall_normal, m.wall_offset, m.wall_lo, m.wall_hi, wall_remove_at, time,
                  len(m.wall_host), self.blocked, self.pin_cell], device=m.device)

    def permute(self, body_order: np.ndarray, sphere_order: np.ndarray):
        """Renumber the per-grain and per-sphere constants (new -> old orders, in place: a
        graph keeps its pointers); what `couple` recomputes every step is left alone."""
        for name, order in (("sphere_volume", sphere_order), ("inv_mass0", body_order), ("grain_axes", body_order),
                            ("grain_sphericity", body_order), ("grain_d", body_order)):
            a = getattr(self, name)
            a.assign(a.numpy()[order].copy())

    def _host_operators(self):
        """The CPU's pressure problem, made once: A, a CSR matrix over the assembled triplets
        (7 entries a row, `kernels/fluid_step.poisson_triplets`) whose data and column arrays are
        Warp's own, refilled in place each fluid step, and M (the Jacobi preconditioner)."""
        from scipy.sparse import csr_matrix
        from scipy.sparse.linalg import LinearOperator

        C = self.cells
        inv_diag = self.inv_diag.numpy()
        vals, cols = self._trip[2].numpy(), self._trip[1].numpy()
        A = csr_matrix((vals, cols, np.arange(0, 7 * C + 1, 7, dtype=np.int32)), shape=(C, C), copy=False)
        if not (np.shares_memory(A.data, vals) and np.shares_memory(A.indices, cols)):
            raise RuntimeError("FluidRun: SciPy copied the pressure matrix's arrays; its refills would not reach it")
        return A, LinearOperator((C, C), matvec=lambda v: inv_diag * v.ravel(), dtype=np.float32)

    def _host_cg(self):
        """The CPU's pressure solve: SciPy's preconditioned conjugate gradients on the step's
        matrix, assembled by a Warp kernel into arrays SciPy reads without copies (a CSR
        matrix with the coefficients of the GPU's matrix-free operator), and the Jacobi
        preconditioner; the same stopping test (|r| <= tol |b|) and warm start (the last
        step's phi). Warp's own CG reduces its dot products with tile kernels, which on the
        CPU cost 2.8 ms each at 2,304 cells (BENCHMARKS "Immersed grains on the CPU"); and a
        Warp launch per matrix-vector product costs more than SciPy's CSR product: at 22,736
        cells the solve took 20 s with Warp's CG, 0.44 s with SciPy's on the matrix-free
        operator and 0.09 s on the CSR matrix (plus 0.007 s to assemble it;
        docs/bench/pressure_solve_choice.py). Returns (iterations, |r|, tol |b|)."""
        from scipy.sparse.linalg import cg

        A, M = self._host_ops
        self._host_asm.launch()  # refills A's arrays
        b, phi = self.rhs.numpy(), self.phi.numpy()
        iters = [0]

        def count(_):
            iters[0] += 1

        sol, _ = cg(A, b, x0=phi.copy(), rtol=self.spec.tol, atol=0.0, maxiter=self.spec.max_iter, M=M, callback=count)
        phi[:] = sol
        return iters[0], float(np.linalg.norm(b - A @ sol)), float(self.spec.tol * np.linalg.norm(b))

    def assemble(self, to: str = "scipy"):
        """The pressure problem's matrix A as assembled now (`kernels/fluid_step.poisson_triplets`,
        the same coefficients as the matrix-free `poisson_matvec` that the step uses):
        to="scipy" a host `scipy.sparse.csr_matrix`, "warp" a `warp.sparse` BSR matrix on the
        run's device (for tests and the matrix-free-against-assembled benchmark)."""
        C, dev = self.cells, self.model.device
        with wp.ScopedDevice(dev):
            rows, cols = wp.zeros(7 * C, dtype=int), wp.zeros(7 * C, dtype=int)
            vals = wp.zeros(7 * C, dtype=float)
        wp.launch(ks.poisson_triplets, dim=self.spec.shape, inputs=[self.form, self.n, self.bc, self.pin, self.pin_cell,
                  self.blocked, self.eps, self.stiff, rows, cols, vals], device=dev)
        if to == "warp":
            import warp.sparse as wps

            A = wps.bsr_zeros(C, C, block_type=float, device=dev)
            wps.bsr_set_from_triplets(A, rows, cols, vals)
            return A
        if to != "scipy":
            raise InputError(f"FluidRun.assemble: to must be 'scipy' or 'warp', got {to!r}")
        from scipy.sparse import coo_matrix

        return coo_matrix((vals.numpy(), (rows.numpy(), cols.numpy())), shape=(C, C)).tocsr()

    def _matvec(self, x, y, z, alpha, beta):
        wp.launch(ks.poisson_matvec, dim=self.spec.shape, inputs=[self.form, self.n, self.bc, self.pin, self.pin_cell,
                  self.blocked, self.eps, self.stiff, x, y, float(alpha), float(beta), z], device=self.model.device)

    def _precondition(self, x, y, z, alpha, beta):
        wp.launch(ks.jacobi_precondition, dim=self.cells, inputs=[self.inv_diag, x, y, float(alpha), float(beta), z],
                  device=self.model.device)

    # ------------------------------------------------------------------ fields on the host
    def fields(self) -> dict:
        """Host copies: eps, p (nx, ny, nz); u (nx, ny, nz, 3) cell-centred velocity;
        vel (3, nx + 1, ny + 1, nz + 1) face velocities; blocked (nx, ny, nz) bool: the
        cells inside a wall's solid (`Fluid.walls`)."""
        shape = self.spec.shape
        vel = self.vel.numpy()
        nx, ny, nz = shape
        u = np.stack([0.5 * (vel[0, :-1, :ny, :nz] + vel[0, 1:, :ny, :nz]),
                      0.5 * (vel[1, :nx, :-1, :nz] + vel[1, :nx, 1:, :nz]),
                      0.5 * (vel[2, :nx, :ny, :-1] + vel[2, :nx, :ny, 1:])], axis=-1)
        return dict(eps=self.eps.numpy().reshape(shape), p=self.p.numpy().reshape(shape), u=u, vel=vel,
                    blocked=self.blocked.numpy().reshape(shape).astype(bool))

    def cell_centres(self) -> np.ndarray:
        """(nx, ny, nz, 3) the cells' centres."""
        h, lo = self.h, np.asarray(self.spec.lo)
        ax = [lo[a] + h * (np.arange(n) + 0.5) for a, n in enumerate(self.spec.shape)]
        return np.stack(np.meshgrid(*ax, indexing="ij"), axis=-1)


# ---------------------------------------------------------------------- stages
def porosity(fr: FluidRun, sphere_x):
    fr.solid.zero_()
    wp.launch(kg.deposit_volume, dim=fr.model.n_spheres, inputs=[fr.lo, fr.h, fr.n, sphere_x, fr.sphere_volume,
              fr.blocked, fr.solid, fr.stats], device=fr.model.device)
    wp.launch(kg.porosity, dim=fr.cells, inputs=[fr.solid, fr.eps], device=fr.model.device)


def couple(model, state, contacts, scratch, settings):
    """After the free velocities: the porosity, each sphere's fluid (velocity, pressure
    gradient, drag coefficient; the cells' sum of them, for the fluid's implicit drag),
    then each grain's free velocity, angular momentum and
    mobility for the contact solve (`kernels/fluid_coupling.body_fluid_impulse`)."""
    fr = scratch.fluid
    m, dev = model, model.device
    if fr.blocking:
        fr.block(state.time, scratch.wall_remove_at)
    porosity(fr, scratch.sphere_x)
    if fr._first:  # the first step: no history of eps (d eps / dt = 0)
        wp.copy(fr.eps_prev, fr.eps)
        fr._first = False
    if fr.form == kg.MIXTURE:
        fr.solid_flux.zero_()
        wp.launch(kg.deposit_solid_flux, dim=m.n_spheres, inputs=[fr.lo, fr.h, fr.n, scratch.sphere_x, fr.sphere_volume,
                  m.sphere_body, state.body_x, state.body_v, state.body_w, fr.blocked, fr.solid_flux], device=dev)
    wp.launch(kc.cell_fields, dim=fr.spec.shape, inputs=[fr.form, fr.n, fr.h, fr.rho, fr.gravity, fr.bc, fr.vel, fr.p,
              fr.eps, fr.solid_flux, fr.blocked, fr.cell_u, fr.cell_grad_p], device=dev)
    wp.launch(kc.sphere_drag, dim=m.n_spheres, inputs=[fr.form, fr.law, fr.gravity, fr.rho, fr.mu, fr.lo, fr.h, fr.n,
              m.sphere_body, fr.sphere_volume, scratch.sphere_x, state.body_x, state.body_v, state.body_w, fr.eps,
              fr.cell_u, fr.cell_grad_p, fr.blocked, fr.sphere_beta, fr.sphere_target, fr.sphere_pressure, fr.sphere_eps,
              state.body_q, fr.grain_axes, fr.grain_sphericity, fr.grain_d], device=dev)
    fr.stiff.zero_()
    wp.launch(kc.deposit_stiffness, dim=m.n_spheres, inputs=[fr.dt, fr.rho, fr.lo, fr.h, fr.n, scratch.sphere_x,
              fr.sphere_beta, fr.sphere_eps, fr.form, fr.blocked, fr.stiff], device=dev)
    wp.launch(kc.body_fluid_impulse, dim=m.n_bodies, inputs=[settings.dt, fr.inv_mass0, m.body_sphere_start,
              m.body_sphere_count, scratch.sphere_x, fr.sphere_beta, fr.sphere_target, fr.sphere_pressure,
              state.body_x, state.body_v, scratch.inv_I_world, scratch.v_free, scratch.w_free, state.body_L,
              m.body_inv_mass, fr.stats], device=dev)


def exchange(model, state, contacts, scratch, settings):
    """After the step: each sphere's drag impulse at the end velocities, opposite, into the
    fluid's exchange buffer (every grain step; the fluid takes it at its next step)."""
    fr = scratch.fluid
    m = model
    wp.launch(kc.deposit_momentum, dim=m.n_spheres, inputs=[settings.dt, fr.rho, fr.lo, fr.h, fr.n, m.sphere_body,
              scratch.sphere_x, fr.sphere_beta, fr.sphere_target, state.body_v, fr.blocked, fr.exchange, fr.exchange_sum],
              device=m.device)


def advance(model, state, contacts, scratch, settings):
    """The fluid's step: u* (advection, viscosity, gravity, the exchanged momentum), the
    pressure solve A phi = b by conjugate gradients, u = u* - grad phi, p = rho phi / dt,
    the step's statistics; the exchange buffer is cleared for the next step."""
    fr = scratch.fluid
    dev = model.device
    shape = fr.spec.shape
    faces = (3, shape[0] + 1, shape[1] + 1, shape[2] + 1)
    wp.launch(ks.predict, dim=faces, inputs=[fr.form, fr.dt, fr.h, fr.nu, fr.n, fr.gravity, fr.bc, fr.inflow, fr.eps,
              fr.stiff, fr.vel, fr.exchange, fr.blocked, fr.vel_star], device=dev)
    wp.launch(ks.divergence_rhs, dim=shape, inputs=[fr.dt, fr.h, fr.n, fr.eps, fr.eps_prev, fr.vel_star, fr.blocked, fr.rhs],
              device=dev)
    wp.launch(ks.poisson_diagonal, dim=shape, inputs=[fr.form, fr.n, fr.bc, fr.pin, fr.pin_cell, fr.blocked, fr.eps,
              fr.stiff, fr.inv_diag], device=dev)
    res = fr.cg()
    if isinstance(res[0], wp.array):  # device-side loop: counted on the device
        wp.launch(ks.solve_check, dim=1, inputs=[res[0], res[1], res[2], fr.spec.max_iter, fr.stats], device=dev)
    else:  # the CPU's host-checked loop
        fr.host_iters = max(fr.host_iters, int(res[0]))
        if res[1] > res[2] and int(res[0]) >= fr.spec.max_iter:
            fr.host_unconverged += 1
    wp.launch(ks.project, dim=faces, inputs=[fr.form, fr.h, fr.n, fr.bc, fr.eps, fr.stiff, fr.phi, fr.vel_star,
              fr.blocked, fr.vel],
              device=dev)
    wp.launch(ks.pressure_from_phi, dim=fr.cells, inputs=[fr.dt, fr.rho, fr.phi, fr.p], device=dev)
    wp.launch(ks.fluid_stats, dim=shape, inputs=[fr.dt, fr.h, fr.n, fr.eps, fr.eps_prev, fr.vel, fr.stiff,
              fr.stats], device=dev)
    wp.copy(fr.eps_prev, fr.eps)
    fr.exchange.zero_()
