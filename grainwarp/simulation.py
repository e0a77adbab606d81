"""Simulation: Moreau-Jean time stepping with the Jacobi nonsmooth contact solver."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

from .kernels import bodies as kb
from .kernels import body_contacts as kbc
from .kernels import contact_frame as kcf
from .kernels import detection as kd
from .kernels import jacobi as kj
from .kernels import scatter as ksc
from .local import PATH_NAMES
from .model import Contacts, Model, State, quat_rotate_np

LAWS = {"quasi_inelastic": 0, "restitution": 1}
WARM_FIELDS = ("prev_sphere_start", "prev_sphere_count", "prev_partner", "prev_P_world")


@dataclass(frozen=True)
class StageKernels:
    """The kernels of one dimension. 2D and 3D kernels take the same arguments in the same
    order (element types differ), so every stage below serves both modes."""

    positions: object
    free: object
    contacts: object
    prepare: object
    sweep: object
    gather: object
    contact_stats: object
    integrate: object
    save_warm: object
    body_stats: object
    entries: object


KERNELS = {
    3: StageKernels(kb.sphere_world_positions, kb.free_velocities, kd.sphere_contacts, kcf.prepare_contacts,
                    kj.contact_sweep, kj.body_gather, kj.contact_stats, kb.integrate_positions, kcf.save_warm_start,
                    kj.body_stats, kj.contact_entries),
    2: StageKernels(kb.sphere_world_positions_2d, kb.free_velocities_2d, kd.sphere_contacts_2d, kcf.prepare_contacts_2d,
                    kj.contact_sweep_2d, kj.body_gather_2d, kj.contact_stats_2d, kb.integrate_positions_2d,
                    kcf.save_warm_start_2d, kj.body_stats_2d, kj.contact_entries_2d),
}


@dataclass
class SolverSettings:
    """Jacobi solver settings.

    tol: convergence when max |P^{k+1} - P^k| <= tol * max |P^{k+1}| (over contacts);
      tol = 0 runs exactly max_iter sweeps every step (a fixed cost per step).
    max_iter: cap on sweeps per step (a step that reaches it is counted as unconverged).
    relaxation: omega in (0, 1], P^{k+1} = P^k + omega (P_hat - P^k).
    mass_split: solve each contact with the mass-split block W_s (bodies' mobility scaled
      by their contact counts) instead of W; the plain sweep (False) diverges in piles
      where bodies carry many contacts unless omega is small.
    warm_start: start from the previous step's impulses of persisting contacts.
    accumulate: "gather" (default) rebuilds each body's velocity from its own contact list
      in a fixed order: bit-identical runs on every device. "atomic" (3D) scatters each
      contact's impulse change into the bodies with float atomics instead: the order of
      the additions, and so the last bits, vary run to run on a GPU.
    """

    tol: float = 1e-4
    max_iter: int = 200
    relaxation: float = 1.0
    mass_split: bool = True
    warm_start: bool = True
    accumulate: str = "gather"


class StepStats:
    """Per-step statistics gathered on the host after each `Simulation.step(n)`.

    Arrays (one entry per step): time, iterations, residual, contacts, one count per
    local-solver path (separate, stick, newton, fallback, unresolved), ill_posed (contacts
    with mu |W_nT| >= W_nn) and max_overlap (deepest overlap among pushing contacts, L).
    """

    INT_FIELDS = ("iterations", "contacts") + PATH_NAMES + ("ill_posed",)
    FLOAT_FIELDS = ("residual", "max_overlap", "time")

    def __init__(self):
        self._chunks_i = []
        self._chunks_f = []
        self._cache = None

    def append(self, si: np.ndarray, sf: np.ndarray):
        self._chunks_i.append(si[:, : kj.S_NONFINITE].copy())
        self._chunks_f.append(sf.copy())
        self._cache = None

    def __len__(self):
        return int(sum(len(c) for c in self._chunks_i))

    def arrays(self) -> dict:
        if self._cache is None:
            self._cache = self._concatenate()
        return self._cache

    def _concatenate(self) -> dict:
        si = np.concatenate(self._chunks_i) if self._chunks_i else np.zeros((0, kj.S_NONFINITE), np.int32)
        sf = np.concatenate(self._chunks_f) if self._chunks_f else np.zeros((0, kj.N_STATS_FLOAT), np.float32)
        out = {name: si[:, k] for k, name in enumerate(self.INT_FIELDS)}
        out.update({name: sf[:, k] for k, name in enumerate(self.FLOAT_FIELDS)})
        return out

    def __getattr__(self, name):
        if name in self.INT_FIELDS or name in self.FLOAT_FIELDS:
            return self.arrays()[name]
        raise AttributeError(name)

    def summary(self, last: int | None = None) -> dict:
        a = self.arrays()
        sl = slice(-last, None) if last else slice(None)
        it = a["iterations"][sl]
        out = {
            "steps": int(len(it)),
            "iterations_mean": float(it.mean()) if len(it) else 0.0,
            "iterations_max": int(it.max()) if len(it) else 0,
            "residual_max": float(a["residual"][sl].max()) if len(it) else 0.0,
            "contacts_mean": float(a["contacts"][sl].mean()) if len(it) else 0.0,
            "ill_posed_total": int(a["ill_posed"][sl].sum()),
        }
        for p in PATH_NAMES:
            out[f"path_{p}"] = int(a[p][sl].sum())
        return out


class Simulation:
    """Moreau-Jean NSCD of a Model.

    Simulation(model, dt, gravity=None, law='quasi_inelastic', restitution=0.0,
               alert=None, solver=SolverSettings(), capacity=None, use_graph=None)

    gravity: (dim,) acceleration, default (0, 0, -9.81) in 3D and (0, -9.81) in 2D.
    alert: gap below which a pair becomes a contact (default 0.1 r_min). capacity: initial
    contact capacity (grows automatically). use_graph: capture each step as a CUDA graph
    (default: on for CUDA devices).
    """

    HISTORY = 256  # device-side per-step statistics slots between host reads

    def __init__(self, model: Model, dt: float, gravity=None, law: str = "quasi_inelastic",
                 restitution: float = 0.0, alert: float | None = None, solver: SolverSettings | None = None,
                 capacity: int | None = None, use_graph: bool | None = None):
        dt = float(dt)
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be > 0, got {dt}")
        dim = model.dim
        if gravity is None:
            gravity = (0.0, 0.0, -9.81) if dim == 3 else (0.0, -9.81)
        g = np.asarray(gravity, dtype=np.float64)
        if g.shape != (dim,):
            raise ValueError(f"gravity must have {dim} components for a {dim}D model, got shape {g.shape}")
        if not np.all(np.isfinite(g)):
            raise ValueError("gravity must be finite")
        if law not in LAWS:
            raise ValueError(f"law must be one of {sorted(LAWS)}, got {law!r}")
        if not (0.0 <= restitution <= 1.0):
            raise ValueError(f"restitution must be in [0, 1], got {restitution}")
        self.solver = solver or SolverSettings()
        s = self.solver
        if not (0.0 < s.relaxation <= 1.0):
            raise ValueError(f"relaxation must be in (0, 1], got {s.relaxation}")
        if not (s.tol >= 0):
            raise ValueError(f"tol must be >= 0 (0: a fixed max_iter sweeps per step), got {s.tol}")
        if not (int(s.max_iter) >= 1):
            raise ValueError(f"max_iter must be >= 1, got {s.max_iter}")
        if s.accumulate not in ("gather", "atomic"):
            raise ValueError(f"accumulate must be 'gather' or 'atomic', got {s.accumulate!r}")
        if s.accumulate == "atomic" and model.dim != 3:
            raise ValueError("accumulate='atomic' is implemented for 3D models only")
        self.alert = 0.1 * model.r_min if alert is None else float(alert)
        if not (np.isfinite(self.alert) and self.alert >= 0):
            raise ValueError(f"alert must be >= 0, got {alert}")
        self.model = model
        self.device = model.device
        self.dt = dt
        self.k = KERNELS[dim]
        self.gravity = (wp.vec3 if dim == 3 else wp.vec2)(*g.astype(np.float32))
        self.law = LAWS[law]
        self.restitution = float(restitution)
        self.use_graph = self.device.is_cuda if use_graph is None else bool(use_graph and self.device.is_cuda)
        self.stats = StepStats()
        self.steps_done = 0
        self.query_radius = 2.0 * model.r_max + self.alert
        self.cell_order = 1  # detection threads in hash-grid cell order (0: sphere order, for benchmarks)

        m = model
        self.t0 = 0.0
        with wp.ScopedDevice(self.device):
            self.state = m.state()
            self._backup = m.state()
            vec, ang, inv_I = (wp.vec3, wp.vec3, wp.mat33) if dim == 3 else (wp.vec2, float, float)
            self.sphere_x = wp.zeros(m.n_spheres, dtype=wp.vec3)  # 2D: at z = grid_z, for the hash grid
            self.v_free = wp.zeros(m.n_bodies, dtype=vec)
            self.w_free = wp.zeros(m.n_bodies, dtype=ang)
            self.inv_I_world = wp.zeros(m.n_bodies, dtype=inv_I)
            self.body_dv = self.body_dw = None  # atomic-scatter increments
            if self.solver.accumulate == "atomic":
                self._scatter_iteration_buffers()
            self.step_counter = wp.zeros(1, dtype=int)
            self.wall_remove_at = wp.clone(m.wall_remove_at)  # per-simulation: remove_wall() edits it
            self._backup_counter = wp.zeros(1, dtype=int)
            self.iter_state = wp.zeros(2, dtype=int)
            self.iter_max = wp.zeros(2, dtype=float)
            self.cond = wp.zeros(1, dtype=int)
            self.stats_int = wp.zeros((self.HISTORY, kj.N_STATS_INT), dtype=int)
            self.stats_float = wp.zeros((self.HISTORY, kj.N_STATS_FLOAT), dtype=float)
            # Hash-grid cells are h = 2.002 R wide (R: the query radius), not R: a query's
            # range [x - R, x + R] then spans at most 2 cells per axis, 2 x 2 x 2 cells in 3D
            # instead of 3 x 3 x 3. Cell visits, not candidate pairs, dominate a query, so
            # the larger cells make detection 1.45x (3D) and 1.57x (2D) faster on settled
            # columns (CPU, examples/grid_cells.py). 3D: about 8 cells per sphere, at most
            # 256^3 (a hashed grid: more cells than that only shortens the bucket chains).
            # 2D: one layer deep, the disks at z = h / 2: a query's z range [h/2 - R, h/2 + R]
            # stays inside layer 0, so it visits at most 2 x 2 cells.
            if dim == 3:
                g = int(np.clip(np.ceil(2.0 * m.n_spheres ** (1.0 / 3.0)), 8, 256))
                self.grid = wp.HashGrid(g, g, g)
                self.cell_width = 2.002 * self.query_radius
            else:
                g = int(np.clip(np.ceil(np.sqrt(m.n_spheres)), 8, 2048))
                self.grid = wp.HashGrid(g, g, 1)
                self.cell_width = 2.002 * self.query_radius
                self.grid_z = 0.5 * self.cell_width
        cap = capacity if capacity is not None else max(64, 8 * m.n_spheres)
        self._allocate_contacts(int(cap))
        self._graph = None
        self._eager_done = False

    # ------------------------------------------------------------------ buffers
    def _allocate_contacts(self, capacity: int, keep: Contacts | None = None):
        m = self.model
        c = Contacts.allocate(capacity, m.n_spheres, m.n_bodies, self.device, m.dim)
        if keep is not None:  # carry the warm-start data into the larger buffers
            n = keep.capacity
            for name in ("prev_partner", "prev_P_world"):
                wp.copy(getattr(c, name), getattr(keep, name), count=n)
            wp.copy(c.prev_sphere_start, keep.prev_sphere_start)
            wp.copy(c.prev_sphere_count, keep.prev_sphere_count)
        else:
            c.prev_partner.fill_(-1)
        self.contacts = c
        self._cmds = {}
        # the batch snapshot keeps only the warm-start data (not a second full Contacts)
        with wp.ScopedDevice(self.device):
            self._backup_warm = {name: wp.empty_like(getattr(c, name)) for name in WARM_FIELDS}
        self._graph = None

    def _snapshot(self):
        self._backup.copy_from(self.state)
        c, b = self.contacts, self._backup_warm
        for name in WARM_FIELDS:
            wp.copy(b[name], getattr(c, name))
        wp.copy(self._backup_counter, self.step_counter)

    def _restore(self):
        self.state.copy_from(self._backup)
        c, b = self.contacts, self._backup_warm
        for name in WARM_FIELDS:
            wp.copy(getattr(c, name), b[name])
        wp.copy(self.step_counter, self._backup_counter)

    # ------------------------------------------------------------------ stages
    def _launch(self, kernel, dim, inputs):
        """Launch through a cache of pre-packed launches (Warp's record_cmd): packing the
        arguments dominates the cost of small launches on the CPU."""
        key = (kernel.key, dim, tuple(x if isinstance(x, (int, float)) else id(x) for x in inputs))
        cmd = self._cmds.get(key)
        if cmd is None:
            cmd = wp.launch(kernel, dim=dim, inputs=inputs, device=self.device, record_cmd=True)
            self._cmds[key] = cmd
        cmd.launch()

    def _detect(self):
        self._positions()
        self._build_grid()
        self._find_contacts()

    def _positions(self):
        m, st = self.model, self.state
        pos = [m.sphere_body, m.sphere_offset, st.body_x, st.body_q, self.sphere_x]
        self._launch(self.k.positions, m.n_spheres, pos if m.dim == 3 else [self.grid_z] + pos)

    def _build_grid(self):
        self.grid.build(self.sphere_x, self.cell_width)

    def _find_contacts(self):
        m, c, st = self.model, self.contacts, self.state
        walls = [m.wall_kind, m.wall_normal, m.wall_offset, m.wall_lo, m.wall_hi]
        out = [c.sphere_a, c.partner, c.body_a, c.body_b, c.normal, c.gap, c.point, c.mu]

        def pairs(write):
            self._launch(self.k.contacts, m.n_spheres, [self.grid.id, self.cell_order, self.query_radius, self.alert, write,
                         c.capacity, m.n_spheres, m.mu, m.sphere_body, m.sphere_radius, *walls, m.wall_mu,
                         self.wall_remove_at, m.n_walls, self.sphere_x, c.sphere_start, st.time, c.sphere_count, *out])

        pairs(0)
        wp.utils.array_scan(c.sphere_count, c.sphere_start, inclusive=False)
        self._launch(kd.total_contacts, 1, [c.sphere_count, c.sphere_start, c.capacity, c.count, c.needed])
        pairs(1)

    def _free_velocities(self):
        m, st = self.model, self.state
        self._launch(self.k.free, m.n_bodies, [m.body_inertia, m.body_inv_inertia, self.gravity, self.dt, st.body_q,
                     st.body_v, st.body_w, self.v_free, self.w_free, self.inv_I_world])

    def _prepare_contacts(self):
        m, c, st = self.model, self.contacts, self.state
        C = c.capacity
        c.body_count.zero_()
        c.body_fill.zero_()
        self._launch(kbc.count_body_contacts, C, [c.count, c.body_a, c.body_b, c.body_count])
        wp.utils.array_scan(c.body_count, c.body_start, inclusive=False)
        self._launch(kbc.fill_body_contacts, C, [c.count, c.body_a, c.body_b, c.body_start, c.body_fill, c.body_list])
        self._launch(kbc.sort_body_contacts, m.n_bodies, [c.body_start, c.body_count, c.body_list])
        self._launch(kbc.entry_slots, m.n_bodies, [c.body_start, c.body_count, c.body_list, c.slot_a, c.slot_b])
        self._launch(self.k.prepare, C, [self.dt, self.law, self.restitution, m.body_inv_mass, c.count, st.body_x, st.body_v,
                     st.body_w, self.inv_I_world, c.sphere_a, c.partner, c.body_a, c.body_b, c.normal, c.gap, c.point,
                     c.prev_sphere_start, c.prev_sphere_count, c.prev_partner, c.prev_P_world, int(self.solver.warm_start),
                     int(self.solver.mass_split), c.body_count, c.tangent, c.r_a, c.r_b, c.W, c.Ws, c.bias, c.P])
        self._launch(self.k.entries, C, [c.count, c.body_b, c.normal, c.tangent, c.r_a, c.r_b, c.P, c.slot_a, c.slot_b,
                     c.entry_f, c.entry_tau])

    def _gather(self):
        m, c, st = self.model, self.contacts, self.state
        self._launch(self.k.gather, m.n_bodies, [self.iter_state, m.body_inv_mass, self.inv_I_world, c.body_start, c.body_count,
                     c.entry_f, c.entry_tau, self.v_free, self.w_free, st.body_v, st.body_w])

    def _sweep(self):
        c, st, s = self.contacts, self.state, self.solver
        self._launch(self.k.sweep, c.capacity, [s.relaxation, self.iter_state, c.count, c.body_a, c.body_b, c.normal,
                     c.tangent, c.r_a, c.r_b, c.Ws, c.mu, c.bias, st.body_v, st.body_w, c.P, c.code, self.iter_max,
                     c.slot_a, c.slot_b, c.entry_f, c.entry_tau])

    def _scatter_iteration_buffers(self):
        """The per-body increments of the atomic scatter (made in __init__ for
        accumulate="atomic"; a benchmark of a gather run calls it before timing)."""
        if self.body_dv is None:
            with wp.ScopedDevice(self.device):
                self.body_dv = wp.zeros(self.model.n_bodies, dtype=wp.vec3)
                self.body_dw = wp.zeros(self.model.n_bodies, dtype=wp.vec3)

    def _scatter_iteration(self):
        """Sweep with atomic scatter of the impulse changes, then apply them (3D)."""
        c, st, s, m = self.contacts, self.state, self.solver, self.model
        self._launch(ksc.contact_sweep_scatter, c.capacity, [s.relaxation, self.iter_state, c.count, m.body_inv_mass,
                     self.inv_I_world, c.body_a, c.body_b, c.normal, c.tangent, c.r_a, c.r_b, c.Ws, c.mu, c.bias,
                     st.body_v, st.body_w, c.P, c.code, self.iter_max, self.body_dv, self.body_dw])
        self._launch(ksc.apply_increments, m.n_bodies, [self.iter_state, self.body_dv, self.body_dw, st.body_v, st.body_w])

    def _iteration(self):
        s = self.solver
        if s.accumulate == "atomic":
            self._scatter_iteration()
        else:
            self._sweep()
            self._gather()
        self._launch(kj.check_convergence, 1, [s.tol, int(s.max_iter), self.step_counter, self.HISTORY, self.iter_state,
                     self.iter_max, self.cond, self.stats_int, self.stats_float])

    def _solve(self, capturing: bool = False):
        self._launch(kj.begin_iterations, 1, [self.iter_state, self.iter_max, self.cond])
        self._gather()  # u^0 = u_free + M^-1 H^T P_warm
        if capturing:
            wp.capture_while(self.cond, self._iteration)
        else:
            # on the CPU reading the done flag is a plain memory read, not a device sync
            for _ in range(int(self.solver.max_iter)):
                self._iteration()
                if self.iter_state.numpy()[1]:
                    break

    def _finish(self):
        m, c, st = self.model, self.contacts, self.state
        self._launch(self.k.contact_stats, c.capacity, [c.count, c.needed, self.step_counter, self.HISTORY, c.gap, c.code, c.P, c.W, c.mu,
                     self.stats_int, self.stats_float])
        self._integrate()
        self._launch(self.k.save_warm, max(c.capacity, m.n_spheres), [c.capacity, c.count, c.sphere_start, c.sphere_count,
                     c.partner, c.normal, c.tangent, c.P, c.prev_sphere_start, c.prev_sphere_count, c.prev_partner, c.prev_P_world])
        self._launch(self.k.body_stats, m.n_bodies, [self.step_counter, self.HISTORY, self.t0, self.dt, st.body_v, st.body_w,
                     self.stats_int, self.stats_float])
        self._launch(kb.advance_clock, 1, [self.t0, self.dt, st.time, self.step_counter])

    def _integrate(self):
        st = self.state
        self._launch(self.k.integrate, self.model.n_bodies, [self.dt, st.body_v, st.body_w, st.body_x, st.body_q])

    def _step_once(self, capturing: bool = False):
        """One Moreau-Jean step: the list of stages. Allocates nothing; when capturing, reads
        nothing back (the iteration loop is a device-side `wp.capture_while`)."""
        self._launch(kj.clear_step_stats, max(kj.N_STATS_INT, kj.N_STATS_FLOAT), [self.step_counter, self.HISTORY,
                     self.stats_int, self.stats_float])
        self._detect()
        self._free_velocities()
        self._prepare_contacts()
        self._solve(capturing)
        self._finish()

    # ------------------------------------------------------------------ public
    def step(self, n: int = 1, progress=None):
        """Advance n steps. Contact-capacity overflow is detected after the batch: the
        buffers grow and the batch is redone from its start, so no contact is dropped.
        Raises FloatingPointError if a velocity or impulse becomes NaN/inf."""
        n = int(n)
        if n < 1:
            raise ValueError(f"n must be >= 1, got {n}")
        done = 0
        while done < n:
            k = min(self.HISTORY, n - done)
            self._run_batch(k)
            done += k
            if progress is not None:
                progress(k)

    def _run_batch(self, k: int):
        while True:
            self._snapshot()
            for _ in range(k):
                if self.use_graph and self._graph is None and self._eager_done:
                    # capture after one eager step, once every buffer has its size
                    with wp.ScopedCapture(device=self.device) as cap:
                        self._step_once(capturing=True)
                    self._graph = cap.graph
                if self._graph is not None:
                    wp.capture_launch(self._graph)
                else:
                    self._step_once()
                    self._eager_done = True
            needed = int(self.contacts.needed.numpy()[0])
            if needed <= self.contacts.capacity:
                break
            self._restore()
            self._allocate_contacts(int(needed * 1.5) + 16, keep=self.contacts)
            self.contacts.needed.zero_()
        si = self.stats_int.numpy()
        sf = self.stats_float.numpy()
        slots = (self.steps_done + np.arange(k)) % self.HISTORY
        bad = si[slots, kj.S_NONFINITE]
        if np.any(bad):
            first = int(np.argmax(bad > 0))
            raise FloatingPointError(
                f"non-finite velocity or impulse at step {self.steps_done + first} (t = {sf[slots[first], kj.F_TIME]:.6g}): "
                "the solver diverged; reduce dt, raise max_iter or lower relaxation"
            )
        self.stats.append(si[slots], sf[slots])
        self.steps_done += k

    def contact_arrays(self) -> dict:
        """The contacts of the last step (or of the last `detect()`) as NumPy arrays:
        sphere_a, partner (sphere index, or n_spheres + wall id), body_a, body_b (-1: wall),
        normal, tangent, point, gap, W, mu, P (impulse in (n, t, s)), path."""
        c = self.contacts
        n = min(int(c.count.numpy()[0]), c.capacity)
        # copies: on the CPU device .numpy() aliases the live buffers
        out = {name: getattr(c, name).numpy()[:n].copy() for name in
               ("sphere_a", "partner", "body_a", "body_b", "normal", "tangent", "point", "gap", "W", "mu", "P")}
        out["path"] = c.code.numpy()[:n] & 7
        return out

    def detect(self) -> dict:
        """Run contact detection alone on the current state (regrowing the buffers if
        needed) and return `contact_arrays()`. Leaves the state untouched."""
        while True:
            self._detect()
            needed = int(self.contacts.needed.numpy()[0])
            if needed <= self.contacts.capacity:
                return self.contact_arrays()
            self._allocate_contacts(int(needed * 1.5) + 16, keep=self.contacts)

    def remove_wall(self, wall: int):
        """Remove a wall from now on (e.g. open the gate of a column). Takes effect at the
        next step; works with a captured graph (the removal time is device data). Only this
        Simulation sees it: the Model's planned removal times are left as they were."""
        if not 0 <= wall < len(self.model.wall_host):
            raise ValueError(f"wall must be in [0, {len(self.model.wall_host)}), got {wall}")
        t = self.wall_remove_at.numpy()
        t[wall] = min(t[wall], self.time)
        self.wall_remove_at.assign(t)

    @property
    def time(self) -> float:
        return float(self.state.time.numpy()[0])

    def kinetic_energy(self) -> float:
        """Translational + rotational kinetic energy (float64 on the host)."""
        s = self.state.numpy()
        m = self.model.body_mass_host
        inertia = self.model.body_inertia.numpy().astype(np.float64)
        if self.model.dim == 2:
            return float(0.5 * np.sum(m * np.sum(s["v"] ** 2, 1)) + 0.5 * np.sum(inertia * s["w"] ** 2))
        qi = s["q"] * np.array([-1, -1, -1, 1.0])
        wb = quat_rotate_np(qi, s["w"])
        return float(0.5 * np.sum(m * np.sum(s["v"] ** 2, 1)) + 0.5 * np.sum(inertia * wb**2))
