"""The stages of one Moreau-Jean step, as public functions.

Every stage has the signature `stage(model, state, contacts, scratch, settings)` and
launches kernels only: it allocates nothing and reads nothing back, so a whole step can be
captured as a CUDA graph (`solve` with capturing=True keeps the Jacobi loop on the device).
One step is

    clear_step_stats -> detect (sphere_positions, build_grid, find_contacts)
    -> free_velocities -> prepare_contacts -> solve (gather, then iteration until
    converged: sweep + gather or scatter_iteration, check) -> finish (contact_stats,
    integrate, save_warm_start, body_stats, advance the clock)

`Simulation` orchestrates them (batches, buffer regrowth, snapshots, graph capture);
benchmarks, the assembled-problem code and tests call them directly, e.g.
`stages.free_velocities(*sim.stage_args)`. The same functions serve 2D and 3D: the
kernels are generic and the element types come from the arrays (kernels/dim.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import warp as wp

from .checks import InputError, choice, count, flag, real
from .kernels import bodies as kb
from .kernels import body_contacts as kbc
from .kernels import cells as kcells
from .kernels import coloring as kcol
from .kernels import contact_frame as kcf
from .kernels import detection as kd
from .kernels import gauss_seidel as kgs
from .kernels import jacobi as kj
from .kernels import reference as kref
from .kernels import scatter as ksc
from .kernels import scenes as kscn
from .kernels.dim import TYPES
from .kernels.enums import EngineMethod, FStat, Law, Stat, Stop
from .model import Contacts, Model, State

ACCUMULATE = ("gather", "atomic")
REFERENCES = ("gravity", "flow")
ORDERS = ("color", "symmetric")  # SolverSettings.order: the Gauss-Seidel sweep order


@dataclass
class SolverSettings:
    """Jacobi solver settings.

    tol: what a step converges to (see stop), default 1e-3: with stop="law" the contact
      law's residual of the step's result is at most 1e-3 |g| dt at every contact;
      tol = 0 runs exactly max_iter sweeps every step (a fixed cost per step).
    max_iter: cap on sweeps per step (a step that reaches it is counted as unconverged).
    relaxation: omega in (0, 1], P^{k+1} = P^k + omega (P_hat - P^k).
    mass_split: solve each contact with the mass-split block W_s (bodies' mobility scaled
      by their contact counts) instead of W; the plain sweep (False) diverges in piles
      where bodies carry many contacts unless omega is small.
    warm_start: start from the previous step's impulses of persisting contacts.
    stop: "law" (default) stops when the contact law's residual of the iterate, max over
      contacts of W_nn |P - proj_K(P - u_hat / W_nn)| (a velocity), is at most
      tol * reference_velocity: each sweep takes that residual of the iterate it starts
      from with the sweep's own block (about 19 % more time per sweep on the CPU), and
      when it meets tol the next iterate's exact residual is taken, which is what the
      step stops on. "change" stops when max |P^{k+1} - P^k| <= tol max |P^{k+1}|, which
      says little about the error: a 40-sphere tower ends 5 % off at tol 1e-4
      (BENCHMARKS.md, towers). Either way the law residual of each step's result is
      reported (`sim.stats.law_residual`, in reference velocities).
    reference: what the law residual is measured in, v_ref of each step and scene:
      "gravity" (default): v0 = |g| dt, the velocity gravity adds in one step (1 when there
      is no gravity); "flow": v0 plus the mean speed |v| of the scene's bodies at the start
      of the step, so that a flowing column is solved to a fraction tol of its own
      velocities and a pile at rest still to tol |g| dt. Each step's v_ref is reported
      (`sim.stats.v_ref`, L/T).
    reference_velocity: v0 in place of |g| dt (L/T).
    method: "jacobi" (default), "nesterov" or "gauss_seidel". nesterov: the same Jacobi step (exact local solves,
      relaxation, mass splitting) taken from the extrapolated point
      Y^k = X^k + beta_k (X^k - X^{k-1}), beta_k from Nesterov's sequence, and restarted
      (beta = 0) whenever the stopping measure rises; the step returns the iterate X, which
      lies in the friction cones. Needs accumulate="gather". "gauss_seidel": the contacts
      coloured on the device every step (no two of one colour share a body) and swept
      colour by colour, each contact at the velocities the ones before it left (true
      block W, mass_split unused); relaxation is where it starts, and a step whose
      stopping measure has not improved for 10 sweeps goes on with 0.7 times it (down to
      0.2): `sim.stats.relaxation`. Needs accumulate="gather".
    order (method="gauss_seidel"): "color" (default) sweeps colour by colour, the same
      numbers on the CPU and CUDA; "symmetric" (the CPU only) skips the colouring and
      sweeps the contacts one after another, forward on even sweeps and backward on odd
      ones: about the coloured sweep's number of sweeps per step without the colouring's
      cost (BENCHMARKS.md, against MigFlow), numbers of its own.
    accumulate: "gather" (default) rebuilds each body's velocity from its own contact list
      in a fixed order: bit-identical runs on every device. "atomic" scatters each
      contact's impulse change into the bodies with float atomics instead: the order of
      the additions, and so the last bits, vary run to run on a GPU.
    """

    tol: float = 1e-3
    max_iter: int = 200
    relaxation: float = 1.0
    mass_split: bool = True
    warm_start: bool = True
    accumulate: str = "gather"
    stop: str = "law"
    reference_velocity: float | None = None
    method: str = "jacobi"
    reference: str = "gravity"
    order: str = "color"

    def check(self):
        """Refuse bad values (InputError naming the field, its value and the range);
        integral floats (max_iter=200.0) become ints, 2.7 is refused."""
        self.tol = real("SolverSettings.tol", self.tol, lo=0.0)
        self.max_iter = count("SolverSettings.max_iter", self.max_iter, 1, 10**7)
        self.relaxation = real("SolverSettings.relaxation", self.relaxation, 0.0, 1.0, lo_open=True)
        self.mass_split = flag("SolverSettings.mass_split", self.mass_split)
        self.warm_start = flag("SolverSettings.warm_start", self.warm_start)
        choice("SolverSettings.accumulate", self.accumulate, ACCUMULATE)
        choice("SolverSettings.method", self.method, [m.name.lower() for m in EngineMethod])
        if self.method != "jacobi" and self.accumulate != "gather":
            raise InputError(f"SolverSettings: method={self.method!r} needs accumulate='gather', "
                             f"got {self.accumulate!r}")
        choice("SolverSettings.stop", self.stop, [x.name.lower() for x in Stop])
        choice("SolverSettings.reference", self.reference, REFERENCES)
        choice("SolverSettings.order", self.order, ORDERS)
        if self.order != "color" and self.method != "gauss_seidel":
            raise InputError(f"SolverSettings.order={self.order!r} is a Gauss-Seidel sweep order: it needs "
                             f"method='gauss_seidel', got {self.method!r}")
        if self.reference_velocity is not None:
            self.reference_velocity = real("SolverSettings.reference_velocity", self.reference_velocity, lo=0.0,
                                           lo_open=True)


@dataclass
class StepSettings:
    """What a step needs besides arrays. gravity: the model's vector type (wp.vec3 or
    wp.vec2); query_radius: hash-grid query radius 2 r_max + alert; cell_order: detection
    threads in hash-grid cell order (1) or in sphere order (0, for benchmarks); v_ref: v0 of
    the law residual's reference velocity (|g| dt or SolverSettings.reference_velocity); per_color:
    method="gauss_seidel" launches its sweep once per colour (True; None: on CUDA) or the
    whole sweep in one launch, in colour order (the same numbers on the CPU); t0: the
    time of step 0; history: per-step statistics slots between host reads."""

    dt: float
    gravity: object
    law: Law
    restitution: float
    alert: float
    overlap_recovery: float
    query_radius: float
    solver: SolverSettings
    v_ref: float = 1.0
    per_color: bool | None = None
    cell_order: int = 1
    t0: float = 0.0
    history: int = 256


class Launcher:
    """Launches through a cache of pre-packed launches (Warp's record_cmd): packing the
    arguments dominates the cost of small launches on the CPU. The key holds the ids of
    the array arguments: `clear()` whenever buffers are replaced."""

    def __init__(self, device):
        self.device = device
        self._cmds = {}

    def __call__(self, kernel, dim, inputs):
        key = (kernel.key, dim, tuple(x if isinstance(x, (int, float)) else id(x) for x in inputs))
        cmd = self._cmds.get(key)
        if cmd is None:
            cmd = wp.launch(kernel, dim=dim, inputs=inputs, device=self.device, record_cmd=True)
            self._cmds[key] = cmd
        cmd.launch()

    def clear(self):
        self._cmds.clear()


@dataclass
class Scratch:
    """Per-step work arrays that are neither State nor Contacts (N bodies, S spheres).

    sphere_x (S,) vec3: sphere centres (2D: at z = grid_z); grid_x (S,) vec3: the hash grid's
    points (sphere_x itself for one scene; an ensemble's scenes shifted apart by
    scene_shift (n_scenes,) vec3, `grainwarp.ensemble.grid_shifts`);
    v_free, w_free (N,): free velocities; inv_I_world (N,): world inverse inertia (mat33;
    2D float); body_dv, body_dw (N,): atomic-scatter increments (accumulate="atomic" only,
    else None); the neighbour search, cells cell_width wide, of grid_shape cells
    (`grid_dims`): on CUDA grid, the wp.HashGrid (grid_id its typed id; cells None), on the
    CPU cells, the `CellList` (grid None, grid_id 0; `CELL_LIST_ON_CPU`); step_counter (1,): steps
    since the start (device clock); wall_remove_at (n_walls,): this run's removal times;
    per scene s, from 4 s (`kernels/scenes.py`): iter_state (4 n_scenes,) int: sweeps done,
    done flag, exact law check armed, whole sweep done; iter_max (4 n_scenes,): max |dP|
    and max |P| of the sweep, the sweep's law residual (of the iterate it started from) and
    the exact one of the current iterate (stop="law"); cond (1,): the capture_while flag (scenes
    still iterating); accel (4 n_scenes,): theta, beta, the
    best stopping measure since the last restart and the sweeps since it (method="nesterov";
    gauss_seidel: [relaxation, -, best, sweeps since]); no_stop (4,) int: zeros, the iter_state
    of the gather after the loop; stats_int (history, n_scenes, Stat.COUNT),
    stats_float (history, n_scenes, FStat.COUNT): per-step statistics ring; launch: the Launcher.
    """

    sphere_x: wp.array
    grid_x: wp.array
    scene_shift: wp.array
    v_free: wp.array
    w_free: wp.array
    inv_I_world: wp.array
    body_dv: wp.array | None
    body_dw: wp.array | None
    grid: wp.HashGrid | None
    grid_id: object  # wp.uint64(grid.id), made once: a generic launch needs the typed value
    cell_width: float
    grid_shape: tuple
    grid_z: float
    step_counter: wp.array
    wall_remove_at: wp.array
    iter_state: wp.array
    iter_max: wp.array
    cond: wp.array
    accel: wp.array
    no_stop: wp.array
    stats_int: wp.array
    stats_float: wp.array
    scene_bodies: wp.array
    speed_sum: wp.array
    v_ref: wp.array
    launch: Launcher = field(repr=False)
    cells: CellList | None = None
    no_cells: wp.array | None = None  # (0,) int: the hash-grid kernel's unread cell-list arrays
    fluid: object = None  # grainwarp.fluid.FluidRun of an immersed model (else None)

    @staticmethod
    def allocate(model: Model, settings: StepSettings) -> "Scratch":
        m, t = model, TYPES[model.dim]
        # Hash-grid cells are h = 2.002 R wide (R: the query radius), not R: a query's
        # range [x - R, x + R] then spans at most 2 cells per axis, 2 x 2 x 2 cells in 3D
        # instead of 3 x 3 x 3. Cell visits, not candidate pairs, dominate a query
        # (`grainwarp study grid_cells`). The grid's dimensions follow the start's box
        # (`grid_dims`: Warp's grid is periodic, and an axis shorter than the box aliases
        # far cells onto near ones). 2D: one layer deep, the disks at z = h / 2: a query's
        # z range [h/2 - R, h/2 + R] stays inside layer 0, so it visits at most 2 x 2 cells.
        # An ensemble's scenes are shifted apart in the grid (2D: one layer each).
        from .ensemble import grid_shifts

        cell_width = 2.002 * settings.query_radius
        k = m.n_scenes
        shifts = grid_shifts(m, cell_width) if k > 1 else np.zeros((1, 3))
        shape = grid_dims(m.n_spheres, m.dim, k, grid_bounds(m, shifts, settings.query_radius), cell_width)
        with wp.ScopedDevice(m.device):
            grid, cells = neighbour_search(shape, m.n_spheres, cell_width, m.device)
            atomic = settings.solver.accumulate == "atomic"
            sphere_x = wp.zeros(m.n_spheres, dtype=wp.vec3)
            return Scratch(
                sphere_x=sphere_x,
                grid_x=wp.zeros(m.n_spheres, dtype=wp.vec3) if k > 1 else sphere_x,
                scene_shift=wp.array(shifts.astype(np.float32) if k > 1 else np.zeros((0, 3), np.float32),
                                     dtype=wp.vec3),
                v_free=wp.zeros(m.n_bodies, dtype=t["vec"]),
                w_free=wp.zeros(m.n_bodies, dtype=t["ang"]),
                inv_I_world=wp.zeros(m.n_bodies, dtype=t["inv_I"]),
                body_dv=wp.zeros(m.n_bodies, dtype=t["vec"]) if atomic else None,
                body_dw=wp.zeros(m.n_bodies, dtype=t["ang"]) if atomic else None,
                grid=grid,
                grid_id=wp.uint64(grid.id if grid is not None else 0),
                cells=cells,
                no_cells=wp.zeros(0, dtype=int),
                cell_width=cell_width,
                grid_shape=shape,
                grid_z=0.5 * cell_width if m.dim == 2 else 0.0,
                step_counter=wp.zeros(1, dtype=int),
                wall_remove_at=wp.clone(m.wall_remove_at),
                iter_state=wp.zeros(int(kscn.ITER) * k, dtype=int),
                iter_max=wp.zeros(int(kscn.ITER) * k, dtype=float),
                cond=wp.zeros(1, dtype=int),
                accel=wp.zeros(int(kscn.ITER) * k, dtype=float),
                no_stop=wp.zeros(int(kscn.ITER) * k, dtype=int),
                stats_int=wp.zeros((settings.history, k, Stat.COUNT), dtype=int),
                stats_float=wp.zeros((settings.history, k, FStat.COUNT), dtype=float),
                scene_bodies=wp.array(np.diff(m.scene_body_start).astype(np.int32), dtype=int),
                speed_sum=wp.zeros(k, dtype=wp.int64),
                v_ref=wp.full(k, settings.v_ref, dtype=float),
                launch=Launcher(m.device),
            )

    def set_grid_shape(self, shape: tuple, device):
        """A neighbour search of another shape (the same kind): `Simulation.fit_grid`,
        tests. The caller clears the launch cache and drops captured graphs."""
        with wp.ScopedDevice(device):
            self.grid, self.cells = neighbour_search(shape, self.sphere_x.shape[0], self.cell_width, device,
                                                     cells=self.cells is not None)
        self.grid_id = wp.uint64(self.grid.id if self.grid is not None else 0)
        self.grid_shape = tuple(shape)

    def scatter_buffers(self, model: Model):
        """Make the atomic-scatter increments if they are missing (a benchmark of a
        gather run times the scatter iteration too)."""
        if self.body_dv is None:
            t = TYPES[model.dim]
            with wp.ScopedDevice(model.device):
                self.body_dv = wp.zeros(model.n_bodies, dtype=t["vec"])
                self.body_dw = wp.zeros(model.n_bodies, dtype=t["ang"])


# ---------------------------------------------------------------------- detection
CELL_LIST_ON_CPU = True  # the CPU's neighbour search: the CellList (True) or Warp's HashGrid


@dataclass
class CellList:
    """The CPU's neighbour search (`kernels/cells.py`): the hash grid's cells, built by one
    counting sort without the fixed cost of Warp's CPU HashGrid build (two radix passes
    over 65,536 buckets a build). dims (3,) int: the grid's cells per axis (2D: its layers
    last); inv_width: 1 / cell width; cell_start (cells + 1,), cell_points (spheres,):
    cell c's spheres, in index order; cell_fill (cells,), point_cell (spheres,): the
    build's work arrays."""

    dims: object
    inv_width: float
    cell_start: wp.array
    cell_points: wp.array
    cell_fill: wp.array
    point_cell: wp.array

    @staticmethod
    def allocate(shape: tuple, n_points: int, cell_width: float) -> "CellList":
        cells = int(np.prod(shape))
        return CellList(dims=wp.vec3i(*(int(d) for d in shape)), inv_width=1.0 / cell_width,
                        cell_start=wp.zeros(cells + 1, dtype=int), cell_points=wp.zeros(max(n_points, 1), dtype=int),
                        cell_fill=wp.zeros(cells, dtype=int), point_cell=wp.zeros(max(n_points, 1), dtype=int))

    def nbytes(self) -> int:
        return int(sum(a.capacity for a in (self.cell_start, self.cell_points, self.cell_fill, self.point_cell)))


def neighbour_search(shape: tuple, n_points: int, cell_width: float, device, cells: bool | None = None) -> tuple:
    """(grid, cells) of the given shape for the device (the current Warp device's scope):
    (wp.HashGrid, None) on CUDA, (None, CellList) on the CPU (`CELL_LIST_ON_CPU`); cells
    forces one kind (True: the cell list, CPU only)."""
    cpu = wp.get_device(device).is_cpu
    if cells is None:
        cells = cpu and CELL_LIST_ON_CPU
    if cells:
        if not cpu:
            raise ValueError(f"the cell list is the CPU's neighbour search (its build is one thread); device {device}")
        return None, CellList.allocate(shape, n_points, cell_width)
    return wp.HashGrid(*shape), None


GRID_CELLS_PER_SPHERE = 4  # the hash grid's cells at most, per sphere (8 bytes each: cell start and end);
# a packed column needs about 0.1 cell a sphere, so 4 leave room for a flow to spread 40-fold
# in volume before its cells alias (and `Simulation.fit_grid` re-fits the grid to the flow)
GRID_MAX_CELLS = 1 << 27  # 1 GiB of cell table


def grid_bounds(model: Model, shifts: np.ndarray, reach: float) -> tuple:
    """(lo, hi) of the hash grid's points at the start (the model's initial spheres, each
    scene moved by its grid shift), widened by `reach`. 2D: the plane's two axes."""
    if model.n_spheres == 0:
        return np.zeros(3), np.zeros(3)
    x = model.sphere_world(model.x0, model.q0)
    if model.dim == 2:
        x = np.concatenate([x, np.zeros((len(x), 1))], axis=1)
    else:
        x = x + shifts[np.repeat(np.arange(model.n_scenes), np.diff(model.scene_sphere_start))] if model.n_scenes > 1 else x
    return x.min(0) - reach, x.max(0) + reach


def grid_dims(n_spheres: int, dim: int, n_scenes: int, bounds: tuple, cell_width: float) -> tuple:
    """The hash grid's (dim_x, dim_y, dim_z). Warp's grid is periodic: cells dim_x apart
    along x share a bucket (likewise y, z), and a query reads every point of the cells
    aliased onto those it visits, so a grid narrower than the points' box along an axis
    costs time (never a wrong contact). Each axis gets at least the cells the start's box
    spans (`grid_bounds`, plus two, at least 8); the rest of the budget (GRID_CELLS_PER_SPHERE
    cells per sphere, at most GRID_MAX_CELLS) raises the shortest axes to a common length
    (water-filling: a column's flow spreads along its short axes, and a tall column's
    height is already covered); a box larger than the budget is shrunk by one factor
    (never below 8 a side). 2D: the plane's two axes, dim_z = the scenes (one layer each,
    at most 256), the budget shared among the layers."""
    lo, hi = np.asarray(bounds[0], dtype=np.float64), np.asarray(bounds[1], dtype=np.float64)
    axes = 3 if dim == 3 else 2
    layers = 1 if dim == 3 else int(min(max(n_scenes, 1), 256))
    budget = float(np.clip(GRID_CELLS_PER_SPHERE * n_spheres, 512, GRID_MAX_CELLS)) / layers
    ext = np.maximum(np.ceil((hi[:axes] - lo[:axes]) / cell_width) + 2.0, 8.0)
    if np.prod(ext) > budget:  # shrink: one factor for the axes above 8 cells
        dims, free = np.full(axes, 8.0), np.ones(axes, bool)
        while free.any():
            f = (budget / np.prod(dims[~free]) / np.prod(ext[free])) ** (1.0 / free.sum())
            low = free & (ext * f < 8.0)
            if not low.any():
                dims[free] = np.floor(ext[free] * f)
                break
            free &= ~low
    else:  # grow: raise the k shortest axes to one level L, L^k x (the others) = budget
        order = np.argsort(ext, kind="stable")
        v = ext[order]
        dims_sorted = v.copy()
        for k in range(1, axes + 1):
            level = (budget / np.prod(v[k:])) ** (1.0 / k)
            if k == axes or level <= v[k]:
                dims_sorted[:k] = np.maximum(np.floor(level), v[:k])
                break
        dims = np.empty(axes)
        dims[order] = dims_sorted
    return tuple(int(d) for d in dims) + ((layers,) if dim == 2 else ())


def sphere_positions(model: Model, state: State, contacts: Contacts, scratch: Scratch, settings: StepSettings):
    """Sphere centres in the world (hash-grid points) from the bodies' poses."""
    m = model
    scratch.launch(kb.sphere_world_positions, m.n_spheres,
                   [scratch.grid_z, m.sphere_body, m.sphere_offset, state.body_x, state.body_q, scratch.sphere_x])
    if scratch.grid_x is not scratch.sphere_x:  # an ensemble: the scenes apart in the grid
        scratch.launch(kscn.grid_points, m.n_spheres, [m.sphere_scene, scratch.scene_shift, scratch.sphere_x,
                       scratch.grid_x])


def build_grid(model, state, contacts, scratch, settings):
    """The neighbour search's cells from the grid points: the CPU's cell list, or the
    hash grid."""
    cl = scratch.cells
    if cl is not None:
        scratch.launch(kcells.build_cells, 1, [scratch.grid_x, cl.inv_width, cl.dims, cl.cell_fill, cl.point_cell,
                                               cl.cell_start, cl.cell_points])
    else:
        scratch.grid.build(scratch.grid_x, scratch.cell_width)


def _neighbour_inputs(scratch) -> tuple:
    """(kernel, its first inputs) of the contact search over the scratch's neighbour search."""
    cl = scratch.cells
    if cl is not None:
        return kd.sphere_contacts_cells, [scratch.grid_id, cl.cell_start, cl.cell_points, cl.dims, cl.inv_width]
    return kd.sphere_contacts, [scratch.grid_id, scratch.no_cells, scratch.no_cells, _NO_DIMS, 0.0]


_NO_DIMS = wp.vec3i(0, 0, 0)  # the hash-grid kernel's unread cell-list dimensions (one object: the launch cache's key)


def find_contacts(model, state, contacts, scratch, settings):
    """Count, scan, write: the contact list of the current positions (sphere pairs, then
    walls, per sphere, each sphere's pairs in partner order), `contacts.needed` raised when
    the capacity is too small."""
    m, c, s = model, contacts, scratch
    walls = [m.wall_kind, m.wall_normal, m.wall_offset, m.wall_lo, m.wall_hi]
    out = [c.sphere_a, c.partner, c.body_a, c.body_b, c.normal, c.gap, c.point, c.mu, c.roll, c.scene]

    kernel, search = _neighbour_inputs(s)

    def pairs(write):
        s.launch(kernel, m.n_spheres,
                 [*search, settings.cell_order, settings.query_radius, settings.alert, write, c.capacity, m.n_spheres,
                  m.mu, m.mu_r, m.sphere_body, m.sphere_radius, m.body_inv_mass, *walls, m.wall_mu, m.wall_mu_r, s.wall_remove_at, m.n_walls,
                  m.sphere_scene, m.scene_wall_start_dev, s.grid_x, s.sphere_x, c.sphere_start, state.time,
                  c.sphere_count, *out])

    pairs(0)
    wp.utils.array_scan(c.sphere_count, c.sphere_start, inclusive=False)
    s.launch(kd.total_contacts, 1, [c.sphere_count, c.sphere_start, c.capacity, c.count, c.needed])
    pairs(1)
    s.launch(kd.order_sphere_contacts, m.n_spheres, [c.capacity, m.n_spheres, c.sphere_start, c.sphere_count,
             c.partner, c.body_b, c.normal, c.gap, c.point, c.roll])


def detect(model, state, contacts, scratch, settings):
    for stage in (sphere_positions, build_grid, find_contacts):
        stage(model, state, contacts, scratch, settings)


# ---------------------------------------------------------------------- assembly
def free_velocities(model, state, contacts, scratch, settings):
    """v_free = v + dt g (v for fixed grains), w_free = I(q)^-1 L, and the world inverse inertia."""
    m, s = model, scratch
    s.launch(kb.free_velocities, m.n_bodies, [m.body_inv_mass, m.body_inertia, m.body_inv_inertia, settings.gravity, settings.dt,
             state.body_q, state.body_v, state.body_L, s.v_free, s.w_free, s.inv_I_world])


def prepare_contacts(model, state, contacts, scratch, settings):
    """Body -> contact lists, then each contact's frame, lever arms, W and W_s, law bias and
    warm-start impulse, and the warm-start entries of the body lists."""
    m, c, s, sv = model, contacts, scratch, settings.solver
    C = c.capacity
    c.body_count.zero_()
    c.body_fill.zero_()
    s.launch(kbc.count_body_contacts, C, [c.count, c.body_a, c.body_b, c.body_count])
    wp.utils.array_scan(c.body_count, c.body_start, inclusive=False)
    s.launch(kbc.fill_body_contacts, C, [c.count, c.body_a, c.body_b, c.body_start, c.body_fill, c.body_list])
    s.launch(kbc.sort_body_contacts, m.n_bodies, [c.body_start, c.body_count, c.body_list])
    s.launch(kbc.entry_slots, m.n_bodies, [c.body_start, c.body_count, c.body_list, c.slot_a, c.slot_b])
    s.launch(kcf.prepare_contacts, C, [settings.dt, int(settings.law), settings.restitution,
             settings.overlap_recovery, m.body_inv_mass, c.count,
             state.body_x, state.body_v, state.body_w, s.inv_I_world, c.sphere_a, c.partner, c.body_a, c.body_b,
             c.normal, c.gap, c.point, c.prev_sphere_start, c.prev_sphere_count, c.prev_partner, c.prev_P_world,
             int(sv.warm_start), int(sv.mass_split), c.body_count, c.tangent, c.r_a, c.r_b, c.W, c.Ws, c.bias, c.P,
             c.prev_M_world, c.M])
    s.launch(kj.contact_entries, C, [c.count, c.body_b, c.normal, c.tangent, c.r_a, c.r_b, c.P, c.slot_a, c.slot_b,
             c.entry_f, c.entry_tau, c.M])


# ---------------------------------------------------------------------- solve
def begin_solve(model, state, contacts, scratch, settings):
    """Reset the sweep counter, the done flag and the residual maxima."""
    s, c, sv = scratch, contacts, settings.solver
    s.launch(kj.begin_iterations, model.n_scenes, [int(EngineMethod.from_name(sv.method)), sv.relaxation, s.iter_state,
             s.iter_max, s.cond, s.accel])
    if settings.solver.method == "nesterov":
        s.launch(kj.begin_accelerated, c.capacity, [c.count, c.P, c.M, c.P_accepted, c.MX, s.accel])


def gather(model, state, contacts, scratch, settings, final: bool = False, every: int = 0):
    """u = u_free + M^-1 H^T P from each body's entries (fixed order); final: also once the
    iterations are done; every > 0: only at the start of every every-th sweep."""
    m, c, s = model, contacts, scratch
    n = m.solve_bodies.shape[0] or m.n_bodies
    s.launch(kj.body_gather, n, [every, s.no_stop if final else s.iter_state, m.solve_bodies, m.body_inv_mass,
             s.inv_I_world, c.body_start, c.body_count, c.entry_f, c.entry_tau, s.v_free, s.w_free, state.body_v,
             state.body_w, m.body_scene])


def sweep(model, state, contacts, scratch, settings):
    """One Jacobi sweep over the contacts against the current iterate."""
    c, s, sv = contacts, scratch, settings.solver
    law = int(sv.stop == "law")
    if sv.method == "nesterov":
        kernel = kj.contact_sweep_accelerated_rolling if c.roll.shape[0] else kj.contact_sweep_accelerated
        s.launch(kernel, c.capacity, [sv.relaxation, law, s.iter_state, c.count, s.accel, c.body_a,
                 c.body_b, c.normal, c.tangent, c.r_a, c.r_b, c.Ws, c.mu, c.bias, state.body_v, state.body_w, c.P,
                 c.P_accepted, c.code, s.iter_max, c.slot_a, c.slot_b, c.entry_f, c.entry_tau, int(sv.mass_split),
                 c.body_count, s.inv_I_world, c.roll, c.M, c.MX, c.scene])
        return
    kernel = kj.contact_sweep_rolling if c.roll.shape[0] else kj.contact_sweep
    s.launch(kernel, c.capacity, [sv.relaxation, law, s.iter_state, c.count, c.body_a, c.body_b, c.normal,
             c.tangent, c.r_a, c.r_b, c.Ws, c.mu, c.bias, state.body_v, state.body_w, c.P, c.code, s.iter_max,
             c.slot_a, c.slot_b, c.entry_f, c.entry_tau, int(sv.mass_split), c.body_count, s.inv_I_world, c.roll, c.M,
             c.scene])


def per_color(model, settings) -> int:
    """Whether the Gauss-Seidel sweep is launched once per colour (StepSettings.per_color)."""
    return int(model.device.is_cuda if settings.per_color is None else settings.per_color)


def color_contacts(model, state, contacts, scratch, settings, capturing: bool = False):
    """method="gauss_seidel": colour the step's contacts from the body -> contact lists
    (rounds of propose / resolve / apply until none is left uncoloured, `coloring.py`: a
    device loop when capturing), then order them colour by colour."""
    c, s = contacts, scratch
    C = c.capacity
    s.launch(kcol.begin_coloring, max(C, int(kcol.MAX_COLORS)), [c.count, c.color, c.color_count, c.color_fill,
             c.color_state, c.color_cond])
    lists = [c.body_a, c.body_b, c.body_start, c.body_count, c.body_list]

    def round_():
        s.launch(kcol.propose, C, [c.count, c.color_cond, *lists, c.color, c.color_proposal])
        s.launch(kcol.resolve, C, [c.count, c.color_cond, *lists, c.color_proposal, c.color_keep])
        s.launch(kcol.apply, C, [c.count, c.color_cond, c.color_proposal, c.color_keep, c.color, c.color_count,
                 c.color_state])
        s.launch(kcol.end_round, 1, [c.color_state, c.color_cond])

    if capturing:
        wp.capture_while(c.color_cond, round_)
    else:
        for _ in range(C + 1):  # each round colours at least the top-ranked uncoloured contact
            round_()
            if not c.color_cond.numpy()[0]:
                break
    wp.utils.array_scan(c.color_count, c.color_start, inclusive=False)
    s.launch(kcol.order_by_color, C, [c.count, c.color, c.color_start, c.color_fill, c.color_order])
    s.launch(kcol.coloring_stats, 1, [s.step_counter, settings.history, c.color_state, s.stats_int])


def sweep_colored(model, state, contacts, scratch, settings):
    """One colour (per_color) or one whole Gauss-Seidel sweep, then the colour cursor; every
    REGATHER-th sweep starts from velocities rebuilt from the impulses (the in-place float32
    sums drift: a settled 80-tower's error stalls at 6.6e-6 without, 2.3e-7 with)."""
    m, c, s, sv = model, contacts, scratch, settings.solver
    pc = per_color(model, settings)
    gather(model, state, contacts, scratch, settings, every=kj.REGATHER)
    lists = [m.body_inv_mass, s.inv_I_world, c.body_a, c.body_b, c.normal, c.tangent, c.r_a, c.r_b, c.W, c.mu, c.bias,
             state.body_v, state.body_w, c.P, c.code, s.iter_max, c.slot_a, c.slot_b, c.entry_f, c.entry_tau, c.roll,
             c.M]
    law = int(sv.stop == "law")
    if sv.order == "symmetric":
        s.launch(kgs.sweep_symmetric, c.capacity, [law, s.iter_state, c.count, s.accel, c.color_order, *lists])
    elif pc:
        s.launch(kgs.sweep_one_color, c.capacity, [law, s.iter_state, s.accel, c.color_state, c.color_start,
                 c.color_count, c.color_order, *lists])
    else:
        s.launch(kgs.sweep_in_color_order, c.capacity, [law, s.iter_state, c.count, s.accel, c.color_order, *lists])
    s.launch(kgs.advance_color, 1, [pc, s.iter_state, c.color_state])


def scatter_iteration(model, state, contacts, scratch, settings):
    """Sweep with atomic scatter of the impulse changes, then apply them (needs
    scratch.body_dv / body_dw: accumulate="atomic" or `Scratch.scatter_buffers`)."""
    m, c, s, sv = model, contacts, scratch, settings.solver
    s.launch(ksc.contact_sweep_scatter, c.capacity, [sv.relaxation, int(sv.stop == "law"), s.iter_state, c.count, m.body_inv_mass,
             s.inv_I_world, c.body_a, c.body_b, c.normal, c.tangent, c.r_a, c.r_b, c.Ws, c.mu, c.bias,
             state.body_v, state.body_w, c.P, c.code, s.iter_max, s.body_dv, s.body_dw])
    s.launch(ksc.apply_increments, m.n_bodies, [s.iter_state, s.body_dv, s.body_dw, state.body_v, state.body_w])


def law_residual(model, state, contacts, scratch, settings):
    """stop="law": the exact law residual of the current iterate into scratch.iter_max[3],
    when the check has armed it (else the launch returns at once)."""
    c, s = contacts, scratch
    s.launch(kj.contact_law_residual, c.capacity, [s.iter_state, c.count, c.body_a, c.body_b, c.normal, c.tangent,
             c.r_a, c.r_b, c.W, c.mu, c.bias, c.P, state.body_v, state.body_w, s.inv_I_world, c.roll, c.M, c.scene,
             s.iter_max])


def check_convergence(model, state, contacts, scratch, settings):
    s, sv = scratch, settings.solver
    s.launch(kj.check_convergence, model.n_scenes, [int(Stop[sv.stop.upper()]), int(EngineMethod.from_name(sv.method)),
             sv.relaxation, sv.tol, s.v_ref, int(sv.max_iter),
             s.step_counter, settings.history, s.iter_state, s.iter_max, s.cond, s.accel, s.stats_int, s.stats_float])


def iteration(model, state, contacts, scratch, settings):
    """One solver iteration: sweep and accumulation, then the convergence check. With
    stop="law" the sweep takes the law residual of the iterate it starts from (free: it has
    read everything it needs); when that meets tol, the next iteration also takes the
    exact residual of its own iterate (`law_residual`), which is what the step stops on."""
    args = (model, state, contacts, scratch, settings)
    if settings.solver.method == "gauss_seidel":
        sweep_colored(*args)
    elif settings.solver.accumulate == "atomic":
        scatter_iteration(*args)
    else:
        sweep(*args)
        gather(*args)
    if settings.solver.stop == "law":
        law_residual(*args)
    check_convergence(*args)


def solve(model, state, contacts, scratch, settings, capturing: bool = False):
    """Iterate to convergence or max_iter (gauss_seidel: after colouring the contacts).
    When capturing, the loop is a device-side
    `wp.capture_while` on the done flag; otherwise (eager) the flag is read each sweep,
    which on the CPU is a plain memory read."""
    args = (model, state, contacts, scratch, settings)
    method = settings.solver.method
    if method == "gauss_seidel" and settings.solver.order == "color":
        color_contacts(*args, capturing=capturing)
    begin_solve(*args)
    gather(*args)  # u^0 = u_free + M^-1 H^T P_warm
    if capturing:
        wp.capture_while(scratch.cond, lambda: iteration(*args))
    else:
        per_sweep = int(kcol.MAX_COLORS) if method == "gauss_seidel" and per_color(model, settings) else 1
        for _ in range(int(settings.solver.max_iter) * per_sweep):
            iteration(*args)
            if not scratch.cond.numpy()[0]:  # every scene done
                break
    if method == "gauss_seidel":  # the velocities rebuilt from the impulses (the sweep summed in place)
        gather(*args, final=True)
    elif method == "nesterov":  # the result is the iterate X, not the extrapolated Y
        c, s = contacts, scratch
        s.launch(kj.accept_accelerated, c.capacity, [c.count, c.body_b, c.normal, c.tangent, c.r_a, c.r_b,
                 c.P_accepted, c.MX, c.slot_a, c.slot_b, c.P, c.M, c.entry_f, c.entry_tau])
        gather(*args, final=True)



# ---------------------------------------------------------------------- finish
def reference_velocity(model, state, contacts, scratch, settings):
    """Each scene's v_ref for this step: v0, plus its bodies' mean speed at the start of
    the step with SolverSettings.reference="flow" (`kernels/reference.py`)."""
    m, s = model, scratch
    if settings.solver.reference == "flow":
        s.launch(kref.body_speed_sum, m.n_bodies, [settings.v_ref, state.body_v, m.body_scene, s.speed_sum])
    s.launch(kref.scene_reference, m.n_scenes, [settings.v_ref, s.scene_bodies, s.step_counter, settings.history,
             s.speed_sum, s.v_ref, s.stats_float])


def clear_step_stats(model, state, contacts, scratch, settings):
    s = scratch
    s.launch(kj.clear_step_stats, model.n_scenes * max(Stat.COUNT, FStat.COUNT), [s.step_counter, settings.history,
             s.stats_int, s.stats_float])


def contact_stats(model, state, contacts, scratch, settings):
    m, c, s = model, contacts, scratch
    s.launch(kj.contact_stats, max(c.capacity, m.n_scenes), [c.count, c.needed, s.step_counter, settings.history,
             s.v_ref, c.gap, c.code, c.body_a, c.body_b, c.normal, c.tangent, c.r_a, c.r_b, c.W, c.mu, c.bias, c.P,
             state.body_v, state.body_w, s.inv_I_world, c.roll, c.M, c.scene, m.scene_sphere_start_dev,
             c.sphere_start, c.sphere_count, s.stats_int, s.stats_float])


def integrate(model, state, contacts, scratch, settings):
    """x += dt v; L takes the step's angular impulses; q turns by the torque-free rotation
    at the new L; w = I(q)^-1 L."""
    m, s, st = model, scratch, state
    s.launch(kb.integrate_positions, m.n_bodies, [settings.dt, m.body_inertia, m.body_inv_inertia, s.w_free,
             st.body_v, st.body_x, st.body_q, st.body_L, st.body_w])


def save_warm_start(model, state, contacts, scratch, settings):
    m, c = model, contacts
    scratch.launch(kcf.save_warm_start, max(c.capacity, m.n_spheres), [c.capacity, c.count, c.sphere_start,
                   c.sphere_count, c.partner, c.normal, c.tangent, c.P, c.M, c.prev_sphere_start, c.prev_sphere_count,
                   c.prev_partner, c.prev_P_world, c.prev_M_world])


def body_stats(model, state, contacts, scratch, settings):
    s = scratch
    s.launch(kj.body_stats, model.n_bodies, [s.step_counter, settings.history, settings.t0,
             settings.dt, state.body_v, state.body_w, model.body_scene, s.stats_int, s.stats_float])


def advance_clock(model, state, contacts, scratch, settings):
    scratch.launch(kb.advance_clock, 1, [settings.t0, settings.dt, state.time, scratch.step_counter])


def finish(model, state, contacts, scratch, settings):
    for stage in (contact_stats, integrate, save_warm_start, body_stats, advance_clock):
        stage(model, state, contacts, scratch, settings)


def step(model, state, contacts, scratch, settings, capturing: bool = False, fluid_step: bool = True):
    """One Moreau-Jean step: the list of stages. Allocates nothing; when capturing, reads
    nothing back. An immersed model (scratch.fluid) adds the coupling after the free
    velocities, the drag's exchange after the step and, when fluid_step (every
    Fluid.every-th step), the fluid's own step at the end
    (`grainwarp.fluid`)."""
    args = (model, state, contacts, scratch, settings)
    clear_step_stats(*args)
    reference_velocity(*args)
    detect(*args)
    free_velocities(*args)
    if scratch.fluid is not None:
        from . import fluid

        fluid.couple(*args)
    prepare_contacts(*args)
    solve(*args, capturing=capturing)
    finish(*args)
    if scratch.fluid is not None:
        fluid.exchange(*args)
        if fluid_step:
            fluid.advance(*args)
