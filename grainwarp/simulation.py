"""Simulation: Moreau-Jean time stepping with the Jacobi nonsmooth contact solver.

`Simulation` owns a step's containers (Model, State, Contacts, Scratch, StepSettings) and
orchestrates the public stages of `grainwarp.stages`: batches of steps, contact-buffer
regrowth with a redo of the batch, snapshots, CUDA-graph capture, statistics.
"""

from __future__ import annotations


import warnings

import numpy as np
import warp as wp

from . import stages
from .checks import F32_TINY, InputError, choice, count as _count, flag, real, vector
from .energy import EnergySums
from .ensemble import first_scene, merge_scenes
from .guards import RunChecks
from .kernels.coloring import MAX_COLORS
from .kernels.enums import Code, FStat, Law, Stat
from .model import Contacts, Model
from . import reorder as ro
from .stages import Scratch, SolverSettings, StepSettings
from .stats import StepStats

__all__ = ["Simulation", "SolverSettings", "StepStats"]

WARM_FIELDS = ("prev_sphere_start", "prev_sphere_count", "prev_partner", "prev_P_world", "prev_M_world")
# what detection alone computes, and what a step adds
DETECTION_FIELDS = ("sphere_a", "partner", "body_a", "body_b", "normal", "point", "gap", "mu")
STEP_FIELDS = DETECTION_FIELDS + ("tangent", "W", "P")


def _copy(dst, src, count=0):
    """wp.copy (count 0: all) that accepts arrays without entries (a feature the model does
    not use)."""
    if dst.shape[0] and src.shape[0]:
        wp.copy(dst, src, count=count)


class Simulation(RunChecks):
    """Moreau-Jean NSCD of a Model.

    Simulation(model, dt, gravity=None, law='quasi_inelastic', restitution=0.0,
               alert=None, solver=SolverSettings(), capacity=None, use_graph=None,
               overlap_recovery=0.0)

    gravity: (dim,) acceleration, default (0, 0, -9.81) in 3D and (0, -9.81) in 2D.
    overlap_recovery: in [0, 1], the fraction of each contact's overlap pushed apart within
    a step (the normal law's bias gains overlap_recovery min(d, 0) / dt,
    `contact_frame.normal_bias`). 0 (default): the laws as they are, an overlap left by an
    impact stays (it is not pushed apart, so no energy comes from it); 1: the gap after
    every step is >= 0 (positions' Signorini condition, as codes with a position-based law
    have it), at the price of a separation velocity |d| / dt per overlap.
    alert: gap below which a pair becomes a contact (default 0.1 r_min). capacity: initial
    contact capacity (grows automatically). use_graph (default on): after one eager step,
    capture the step as a graph and replay it (a CUDA graph on a GPU; on the CPU Warp's
    recorded graph, which replays the launches without Python: 4 to 6 times faster per
    step on small scenes, BENCHMARKS.md); the same bits as the eager step (tests).

    Public containers: model, state, contacts, scratch (stages.Scratch), settings
    (stages.StepSettings); `stage_args` is the tuple every stage function takes.
    """

    HISTORY = 256  # device-side per-step statistics slots between host reads

    def __init__(self, model: Model, dt: float, gravity=None, law: str = "quasi_inelastic",
                 restitution: float = 0.0, alert: float | None = None, solver: SolverSettings | None = None,
                 capacity: int | None = None, use_graph: bool | None = None, overlap_recovery: float = 0.0):
        if not isinstance(model, Model):
            raise InputError(f"model must be a grainwarp Model (ModelBuilder.finalize), got {type(model).__name__}")
        dt = real("dt", dt, lo=0.0, lo_open=True)
        if float(np.float32(dt)) < F32_TINY:
            raise InputError(f"dt = {dt:g} underflows float32 (the device clock's precision; dt >= {F32_TINY:.3g}): "
                             "choose a time unit that keeps dt within range")
        dim = model.dim
        if gravity is None:
            gravity = (0.0, 0.0, -9.81) if dim == 3 else (0.0, -9.81)
        g = vector("gravity", gravity, dim)
        law_code = Law.from_name(choice("law", law, [x.name.lower() for x in Law]))
        restitution = real("restitution", restitution, 0.0, 1.0)
        overlap_recovery = real("overlap_recovery", overlap_recovery, 0.0, 1.0)
        if restitution != 0.0 and law_code != Law.RESTITUTION:
            raise InputError(f"restitution = {restitution:g} is used only with law='restitution' (law={law!r} "
                             "ignores it): pass law='restitution' or leave restitution at 0")
        if solver is None:
            solver = SolverSettings()
        elif not isinstance(solver, SolverSettings):
            raise InputError(f"solver must be a SolverSettings, got {type(solver).__name__} ({solver!r:.60})")
        solver.check()
        self.rolling = model.rolling
        if self.rolling and solver.accumulate != "gather":
            raise InputError(f"rolling resistance (mu_r > 0 in the model) is solved with accumulate='gather'; got "
                             f"accumulate={solver.accumulate!r}")
        if model.n_scenes > 1 and (solver.method == "gauss_seidel" or solver.accumulate != "gather"):
            raise InputError(f"an ensemble ({model.n_scenes} scenes) is solved by method='jacobi' or 'nesterov' with "
                             f"accumulate='gather' (each scene converging on its own, as it would alone); got "
                             f"method={solver.method!r}, accumulate={solver.accumulate!r}")
        if solver.order == "symmetric" and model.device.is_cuda:
            raise InputError(f"SolverSettings.order='symmetric' sweeps the contacts one after another: the CPU only "
                             f"(device {model.device}); on a GPU use order='color'")
        alert = 0.1 * model.r_min if alert is None else real("alert", alert, lo=0.0)
        if capacity is not None:
            capacity = _count("capacity", capacity, 1)
        if use_graph is not None:
            use_graph = flag("use_graph", use_graph)
        self.model = model
        self.device = model.device
        self.use_graph = True if use_graph is None else bool(use_graph)
        self.stats = StepStats()
        self._warned = set()
        self.settings = StepSettings(
            dt=dt, gravity=(wp.vec3 if dim == 3 else wp.vec2)(*g.astype(np.float32)), law=law_code,
            restitution=float(restitution), alert=alert, overlap_recovery=float(overlap_recovery),
            query_radius=2.0 * model.r_max + alert, solver=solver,
            v_ref=self._reference_velocity(solver, g, dt), history=self.HISTORY)
        with wp.ScopedDevice(self.device):
            self.state = model.state()
            self._backup = model.state()
            self._backup_counter = wp.zeros(1, dtype=int)
        self.reach = max(float(np.max(np.linalg.norm(t.offsets, axis=1) + t.radii)) for t in model.templates)
        self.stats.guards = dict(overlap=self.OVERLAP_WARN * 2.0 * model.r_min, dt=dt, alert=alert, reach=self.reach)
        self._check_scales()
        self.scratch = Scratch.allocate(model, self.settings)
        if model.fluid is not None:
            from .fluid import FluidRun

            self.scratch.fluid = FluidRun(model, model.fluid, dt, g)
            if self.scratch.fluid.blocking:  # the walls' cells from the start (fields() before a step)
                self.scratch.fluid.block(self.state.time, self.scratch.wall_remove_at)
            self.stats.fluid = dict(max_cfl=0.0, max_solid=0.0, max_continuity=0.0, max_cg_iterations=0,
                                    unconverged_solves=0, max_stiffness=0.0, max_coupling=0.0)
            # the run's own model: its body_inv_mass holds each step's mobility 1 / (m + dt B)
            # (the drag taken implicitly in the contact solve, `grainwarp.fluid.couple`)
            import dataclasses

            self.model = model = dataclasses.replace(model, body_inv_mass=wp.clone(model.body_inv_mass))
            if not self.device.is_cuda:  # the CPU's pressure solve checks its residual on the host
                self.use_graph = False
        cap = capacity if capacity is not None else max(64, 8 * model.n_spheres)
        self._allocate_contacts(int(cap))
        self._graph = None
        self._fluid_graphs, self._fluid_eager = {}, set()
        self._overlap_warned = 0.0  # the deepest overlap warned about (`_check_overlap`)
        self._ill_posed_warned = False
        self._energy_warned = False
        self._energy_min = None
        self._energy_last = None
        self._energy_scale = 0.0
        self._energy_device = EnergySums(model, self.device)  # the energies' device sums (`grainwarp.energy`)
        self._eager_done = False
        self.checkpoint_extra = {}  # the caller's data of the checkpoint this run was loaded from
        # (n_bodies,) int64: body k of self.model is body body_id[k] of the model the run was
        # built with (`reorder`; the identity until then)
        self.body_id = np.arange(model.n_bodies, dtype=np.int64)

    @staticmethod
    def _reference_velocity(solver: SolverSettings, g: np.ndarray, dt: float) -> float:
        if solver.reference_velocity is not None:
            return float(solver.reference_velocity)
        v = float(np.linalg.norm(g)) * dt
        return v if v > 0 else 1.0

    # ------------------------------------------------------------------ views
    @property
    def stage_args(self) -> tuple:
        """(model, state, contacts, scratch, settings): the arguments of every stage."""
        return self.model, self.state, self.contacts, self.scratch, self.settings

    @property
    def graph_captured(self) -> bool:
        """Whether the steps now replay a captured graph (use_graph, after the first step)."""
        return self._graph is not None

    @property
    def dt(self) -> float:
        return self.settings.dt

    @property
    def solver(self) -> SolverSettings:
        return self.settings.solver

    @property
    def alert(self) -> float:
        return self.settings.alert

    @property
    def law_name(self) -> str:
        return Law(self.settings.law).name.lower()

    @property
    def time(self) -> float:
        return float(self.state.time.numpy()[0])

    def scene_state(self, scene: int) -> dict:
        """Scene `scene`'s bodies of `state.numpy()` (x, q, v, w, L: its rows; time)."""
        sl = self.model.scene_bodies(scene)
        st = self.state.numpy()
        return {k: (v[sl] if k != "time" else v) for k, v in st.items()}

    # ------------------------------------------------------------------ buffers
    def _allocate_contacts(self, capacity: int, keep: Contacts | None = None):
        m = self.model
        c = Contacts.allocate(capacity, m.n_spheres, m.n_bodies, self.device, m.dim,
                              method=self.settings.solver.method, rolling=self.rolling, scenes=m.n_scenes > 1)
        if keep is not None:  # carry every array into the new buffers: the warm start, and the
            n = min(keep.capacity, c.capacity)  # last step's contacts that measures read (a
            for name, new in vars(c).items():  # resize keeps capacity >= the count)
                old = getattr(keep, name)
                if not isinstance(new, wp.array):
                    continue
                if new.shape == old.shape:  # per sphere, per body, counters
                    _copy(new, old)
                elif old.shape[0] == keep.capacity:  # per contact
                    _copy(new, old, count=n)
                elif old.shape[0] == 2 * keep.capacity:  # per body-list entry
                    _copy(new, old, count=2 * n)
        else:
            c.prev_partner.fill_(-1)
        self.contacts = c
        self.scratch.launch.clear()
        # the batch snapshot keeps only the warm-start data (not a second full Contacts), in
        # host memory (pinned) on a GPU: it is read back only to redo a batch
        cuda = self.device.is_cuda
        self._backup_warm = {name: wp.empty(getattr(c, name).shape, dtype=getattr(c, name).dtype, device="cpu",
                                            pinned=cuda) for name in WARM_FIELDS}
        self._graph = None
        self._fluid_graphs, self._fluid_eager = {}, set()

    def _snapshot(self):
        self._backup.copy_from(self.state)
        c, b = self.contacts, self._backup_warm
        for name in WARM_FIELDS:
            _copy(b[name], getattr(c, name))
        wp.copy(self._backup_counter, self.scratch.step_counter)
        fr = self.scratch.fluid
        if fr is not None:
            self._backup_fluid = {k: wp.clone(getattr(fr, k)) for k in fr.FIELDS}
            self._backup_fluid_first = fr._first

    def _restore(self):
        self.state.copy_from(self._backup)
        c, b = self.contacts, self._backup_warm
        for name in WARM_FIELDS:
            _copy(getattr(c, name), b[name])
        wp.copy(self.scratch.step_counter, self._backup_counter)
        fr = self.scratch.fluid
        if fr is not None:
            for k in fr.FIELDS:
                wp.copy(getattr(fr, k), self._backup_fluid[k])
            fr._first = self._backup_fluid_first
            # the batch's fluid statistics start again with it: an abandoned pass (contacts
            # over capacity, grains through each other) must not leave its counts behind
            fr.reset_stats()

    def allocated_bytes(self) -> int:
        """Bytes of every Warp array the model, state, contacts, scratch and snapshots hold,
        and the neighbour search's cell table (CUDA's hash grid: a start and an end, 4 bytes
        each, per cell, its per-point sort buffers excluded; the CPU's cell list: all of its
        arrays): what the run needs, independent of the memory
        pool. `memory_bytes()` splits it."""
        return int(sum(self.memory_bytes().values()))

    def memory_bytes(self, host: bool = False) -> dict:
        """`allocated_bytes` by holder: model, state, contacts, scratch, grid (the hash grid's
        cell table) and snapshot (the batch's copy of the state, for a redo). The batch's
        copy of the warm start lives in host memory on a GPU: `host=True` gives it
        (snapshot_warm), on the CPU device it is counted too."""
        out = {}
        for key, n in self.memory_by_array(host).items():
            holder = key.split(".")[0]
            out[holder] = out.get(holder, 0) + n
        return out

    def memory_by_array(self, host: bool = False) -> dict:
        """`memory_bytes` array by array: "holder.name" -> bytes (each array counted once)."""
        seen, out = set(), {}
        objs = (("model", self.model), ("state", self.state), ("contacts", self.contacts), ("scratch", self.scratch),
                ("snapshot", self._backup), ("snapshot_warm", self._backup_warm),
                ("snapshot", {"counter": self._backup_counter}), ("energy", self._energy_device.arrays()))
        for holder, obj in objs:
            items = obj.items() if isinstance(obj, dict) else vars(obj).items()
            for name, x in items:
                if isinstance(x, wp.array) and id(x) not in seen and (x.device == self.device) != host:
                    seen.add(id(x))
                    out[f"{holder}.{name}"] = int(x.capacity)
        if not host:  # the cell list's arrays are the scratch's CellList, not Scratch fields
            cl = self.scratch.cells
            out["grid.cells"] = cl.nbytes() if cl is not None else int(8 * np.prod(self.scratch.grid_shape))
        return out

    def fit_capacity(self, headroom: float = 1.25) -> int:
        """Size the contact buffers from the contacts measured: headroom x the largest count
        asked for since the buffers were last sized (at least 64 + 16), e.g. once a column
        has settled; the default capacity, 8 per sphere, is a guess made before any contact
        is known (40 per rod of 5 spheres, where a packed column holds under 9). Keeps the
        warm start; the next step recaptures the graph; a later excess still regrows the
        buffers (x 1.5, the batch redone), so no contact is lost. Returns the capacity."""
        cap = self.fitted_capacity(headroom)
        if cap != self.contacts.capacity:
            self._allocate_contacts(cap, keep=self.contacts)
        return cap

    def fitted_capacity(self, headroom: float = 1.25) -> int:
        """The capacity `fit_capacity(headroom)` would size the buffers to (nothing changed)."""
        h = real("headroom", headroom, lo=1.0)
        used = max(int(self.contacts.needed.numpy()[0]), int(self.contacts.count.numpy()[0]))
        return max(64, int(h * used)) + 16

    # ------------------------------------------------------------------ public
    @property
    def steps_done(self) -> int:
        """Steps completed (those in `stats`: a batch counts once it is committed)."""
        return len(self.stats)

    def step(self, n: int = 1, progress=None):
        """Advance n steps, in batches of at most HISTORY steps. Contact-capacity overflow
        is detected after a batch: the buffers grow and the batch is redone from its start,
        so no contact is dropped. Raises FloatingPointError if a velocity or impulse
        becomes NaN/inf. Whatever a batch raises (that, KeyboardInterrupt, a device error),
        the simulation is left as it was before that batch: state, clock, warm start, step
        counters and statistics agree, the earlier batches of this call stay done, and the
        run can go on (with a smaller dt, say)."""
        n = _count("n", n, 1)
        self._energy_baseline()
        done = 0
        while done < n:
            k = min(self.HISTORY, n - done)
            self._run_batch(k)
            done += k
            if progress is not None:
                progress(k)

    def _run_batch(self, k: int):
        committed = len(self.stats)
        self._snapshot()
        fr = self.scratch.fluid
        if fr is not None:
            fr.reset_stats()
        try:
            self._launch_batch(k)
            slots = (committed + np.arange(k)) % self.HISTORY
            si3 = self.scratch.stats_int.numpy()[slots]  # (k, scenes, columns)
            sf3 = self.scratch.stats_float.numpy()[slots]
            si, sf = merge_scenes(si3, sf3) if self.model.n_scenes > 1 else (si3[:, 0], sf3[:, 0])
            self._check_batch(si, sf, committed, si3, sf3)
            if fr is not None:
                self._check_fluid(committed, k)
            self.stats.append(si3, sf3)  # the commit: steps_done follows from it
        except BaseException:
            if len(self.stats) == committed:
                self._rollback()
            raise
        travel = self.travel(sf)
        self._check_overlap(sf[:, FStat.MAX_OVERLAP], committed, travel)
        self._check_ill_posed(si[:, Stat.ILL_POSED], committed)
        self._check_guards(si, sf, committed)
        self._check_energy()

    def _launch_batch(self, k: int):
        """k steps from the snapshot; redone from it with larger buffers on overflow."""
        while True:
            fr = self.scratch.fluid
            first = len(self.stats)
            for i in range(k):
                if fr is not None and fr.spec.every > 1:  # the fluid steps after every every-th grain step
                    self._step_once(fluid_step=(first + i + 1) % fr.spec.every == 0)
                    continue
                if self.use_graph and self._graph is None and self._eager_done:
                    # capture after one eager step, once every buffer has its size
                    with wp.ScopedCapture(device=self.device) as cap:
                        stages.step(*self.stage_args, capturing=True)
                    self._graph = cap.graph
                if self._graph is not None:
                    wp.capture_launch(self._graph)
                else:
                    stages.step(*self.stage_args)
                    self._eager_done = True
            needed = int(self.contacts.needed.numpy()[0])
            if needed <= self.contacts.capacity:
                return
            self._restore()
            self._allocate_contacts(int(needed * 1.5) + 16, keep=self.contacts)
            self.contacts.needed.zero_()
            self._snapshot()

    def _check_fluid(self, start: int, k: int):
        """An immersed batch: non-finite fluid cells or a fluid CFL number above 1 raise
        (the batch is rolled back); unconverged pressure solves are counted
        (`stats.fluid`) and warned about once."""
        fr = self.scratch.fluid
        st = fr.stats.numpy()
        iters = max(int(st[5]), fr.host_iters)
        unconverged = int(st[4]) + fr.host_unconverged
        rec = self.stats.fluid
        rec["max_stiffness"] = max(rec["max_stiffness"], float(st[6]))
        rec["max_coupling"] = max(rec.get("max_coupling", 0.0), float(st[8]))
        if st[3] > 0:
            raise FloatingPointError(f"steps {start}..{start + k - 1}: {int(st[3])} fluid cells hold non-finite "
                                     f"velocities: the fluid diverged; lower dt (now {self.dt:g}) or Fluid.every "
                                     f"(the simulation is back at step {start})")
        if st[7] > 0:
            box = " .. ".join("(" + ", ".join(f"{float(v):.6g}" for v in c) + ")" for c in (fr.spec.lo, fr.spec.hi))
            raise FloatingPointError(f"steps {start}..{start + k - 1}: {int(st[7])} sphere centres left the fluid's "
                                     f"box {box} m (the porosity and drag would be "
                                     f"wrong): make the box larger (the simulation is back at step {start})")
        if st[0] > 1.0:
            raise FloatingPointError(f"steps {start}..{start + k - 1}: the fluid's CFL number |u| dt_f / h reached "
                                     f"{st[0]:.3g} (> 1): the explicit advection is unstable; lower dt (now "
                                     f"{self.dt:g}) or Fluid.every, or use wider cells (the simulation is back at "
                                     f"step {start})")
        rec["max_cfl"] = max(rec["max_cfl"], float(st[0]))
        rec["max_solid"] = max(rec["max_solid"], float(st[1]))
        rec["max_continuity"] = max(rec["max_continuity"], float(st[2]))
        rec["max_cg_iterations"] = max(rec["max_cg_iterations"], iters)
        rec["unconverged_solves"] += unconverged
        if unconverged and "fluid_cg" not in self._warned:
            self._warned.add("fluid_cg")
            warnings.warn(f"steps {start}..{start + k - 1}: {unconverged} pressure solves stopped at "
                          f"Fluid.max_iter = {fr.spec.max_iter} above Fluid.tol = {fr.spec.tol:g}: raise max_iter "
                          "(sim.stats.fluid counts them)", RuntimeWarning, stacklevel=3)
        if st[9] > 0 and "fluid_blocked" not in self._warned:
            self._warned.add("fluid_blocked")
            warnings.warn(f"steps {start}..{start + k - 1}: {int(st[9])} sphere centres lay in fluid cells wholly "
                          "inside a wall's solid (a grain through a wall): their porosity and drag fold onto the "
                          "nearest fluid cells", RuntimeWarning, stacklevel=3)
        from .fluid import COUPLING_LIMIT

        if fr.spec.coupling == "set_i" and st[8] > COUPLING_LIMIT and "fluid_coupling" not in self._warned:
            self._warned.add("fluid_coupling")
            warnings.warn(f"steps {start}..{start + k - 1}: dt B / m reached {st[8]:.3g} (> {COUPLING_LIMIT:g}): the "
                          f"step is longer than a grain's drag response time m / B, and the grains' explicit pressure "
                          f"force can set off a growing oscillation in a dense bed (measured: stable up to 1.48 from one packed "
                          f"state, diverged at 0.96 in a denser one; docs/immersed.md, section 4); lower dt below "
                          f"{self.dt * COUPLING_LIMIT / st[8]:.3g} (now {self.dt:g}) or use Fluid.coupling='mixture'",
                          RuntimeWarning, stacklevel=3)

    def _step_once(self, fluid_step: bool):
        """One step of an immersed run whose fluid steps every few grain steps: one graph
        with the fluid's step and one without (each captured after its eager step)."""
        graphs = self._fluid_graphs
        key = bool(fluid_step)
        if self.use_graph and key not in graphs and key in self._fluid_eager:
            with wp.ScopedCapture(device=self.device) as cap:
                stages.step(*self.stage_args, capturing=True, fluid_step=key)
            graphs[key] = cap.graph
        if key in graphs:
            wp.capture_launch(graphs[key])
        else:
            stages.step(*self.stage_args, fluid_step=key)
            self._fluid_eager.add(key)

    def _rollback(self):
        """Back to the batch's snapshot after an exception, once the device is idle (a
        KeyboardInterrupt can leave launches in flight)."""
        try:
            wp.synchronize_device(self.device)
        finally:
            self._restore()
            self.contacts.needed.zero_()
            wp.synchronize_device(self.device)

    def _scene_note(self, a: np.ndarray, step: int) -> str:
        """' in scene s' (the first scene where a (steps, scenes) array is non-zero at step)
        for an ensemble's messages; '' for one scene."""
        return f" in scene {first_scene(a, step)}" if self.model.n_scenes > 1 else ""

    def _check_batch(self, si: np.ndarray, sf: np.ndarray, start: int, si3: np.ndarray, sf3: np.ndarray):
        bad = si[:, Stat.NONFINITE]
        if np.any(bad):
            first = int(np.argmax(bad > 0))
            raise FloatingPointError(
                f"non-finite velocity or impulse at step {start + first}{self._scene_note(si3[:, :, Stat.NONFINITE], first)} "
                f"(t = {sf[first, FStat.TIME]:.6g}): the solver diverged; reduce dt, raise max_iter or "
                f"lower relaxation (the simulation is back at the start of this batch: step {start}, "
                f"t = {float(self._backup.time.numpy()[0]):.6g})")
        deep = sf[:, FStat.MAX_OVERLAP] > self.OVERLAP_ERROR * 2.0 * self.model.r_min
        if np.any(deep):
            first = int(np.argmax(deep))
            limit = self.OVERLAP_ERROR * 2.0 * self.model.r_min
            raise FloatingPointError(
                f"step {start + first}{self._scene_note(sf3[:, :, FStat.MAX_OVERLAP] > limit, first)}: an overlap of "
                f"{sf[first, FStat.MAX_OVERLAP]:.3g} (more than "
                f"{self.OVERLAP_ERROR:.0%} of the smallest sphere diameter): grains pass through each other, the "
                f"results would be meaningless; lower dt (now {self.dt:g}) or raise max_iter (the simulation is back "
                f"at the start of this batch: step {start})")
        over = si[:, Stat.COLOR_OVERFLOW]
        if np.any(over):
            first = int(np.argmax(over > 0))
            raise RuntimeError(
                f"step {start + first}: {int(over[first])} contacts need more than {int(MAX_COLORS)} colours "
                "(a body pair with that many contacts); method='gauss_seidel' cannot sweep them, use 'jacobi'")

    def contact_arrays(self, fields=STEP_FIELDS, scene: int | None = None) -> dict:
        """The contacts of the last step as NumPy arrays: sphere_a, partner (sphere index,
        or n_spheres + wall id), body_a, body_b (-1: wall), normal, point, gap, mu (what
        detection computes), tangent, W, P (impulse in (n, t, s)) and path (LocalPath,
        added with P). `fields` picks a subset. scene: only that scene's contacts of an
        ensemble, with body, sphere and wall ids counted within the scene (as the scene
        alone numbers them)."""
        bad = sorted(set(fields) - set(STEP_FIELDS))
        if bad:
            raise ValueError(f"fields must be among {STEP_FIELDS}, got {bad}")
        m, c = self.model, self.contacts
        n = min(int(c.count.numpy()[0]), c.capacity)
        names = list(fields) if scene is None else sorted(set(fields) | {"body_a"})
        # copies: on the CPU device .numpy() aliases the live buffers
        out = {name: getattr(c, name).numpy()[:n].copy() for name in names if name != "W"}
        if "W" in names:  # stored once (symmetric): the full blocks (a new array)
            out["W"] = c.blocks("W")
        if "P" in fields:
            out["path"] = c.code.numpy()[:n] & Code.PATH_MASK
        if scene is None:
            return out
        bodies, spheres, walls = m.scene_bodies(scene), m.scene_spheres(scene), m.scene_walls(scene)
        keep = (out["body_a"] >= bodies.start) & (out["body_a"] < bodies.stop)
        out = {k: v[keep] for k, v in out.items() if k in fields or k == "path"}
        for k in ("body_a", "body_b"):
            if k in out:
                out[k] = np.where(out[k] >= 0, out[k] - bodies.start, out[k])
        if "sphere_a" in out:
            out["sphere_a"] = out["sphere_a"] - spheres.start
        if "partner" in out:
            p, local_n = out["partner"], spheres.stop - spheres.start
            out["partner"] = np.where(p < m.n_spheres, p - spheres.start, local_n + (p - m.n_spheres - walls.start))
        return out

    def detect(self) -> dict:
        """Run contact detection alone on the current state (regrowing the buffers if
        needed) and return what it computed: the `DETECTION_FIELDS` of `contact_arrays()`
        (no frame tangent, blocks, impulses or paths: only a step computes those). Leaves
        the state untouched."""
        while True:
            stages.detect(*self.stage_args)
            needed = int(self.contacts.needed.numpy()[0])
            if needed <= self.contacts.capacity:
                return self.contact_arrays(DETECTION_FIELDS)
            self._allocate_contacts(int(needed * 1.5) + 16, keep=self.contacts)

    def prepare(self):
        """Detection, free velocities and contact preparation on the current state: the
        contact problem of the step that would start now (no solve, no time advance)."""
        self.detect()
        stages.free_velocities(*self.stage_args)
        stages.prepare_contacts(*self.stage_args)

    def fork(self, history: bool = False, **changes) -> "Simulation":
        """A new Simulation of the same model that starts where this one stands: the state,
        the clock, the warm-start impulses and the walls removed so far, with any of the
        constructor's arguments changed (solver=..., dt=..., law=..., capacity=... at least
        the current one).
        For comparing settings from one prepared packing; the two runs share nothing
        afterwards (the model is shared, and read only). history=True: the fork also keeps
        the statistics and the step count (a run that goes on with another dt or solver).
        An immersed run's fork carries the fluid's fields over (the fluid's step follows the
        new dt)."""
        fr = self.scratch.fluid
        st = self.settings
        kw = dict(dt=st.dt, gravity=tuple(float(x) for x in st.gravity), law=Law(st.law).name.lower(),
                  restitution=st.restitution, alert=st.alert, solver=st.solver, capacity=self.contacts.capacity,
                  use_graph=self.use_graph, overlap_recovery=st.overlap_recovery)
        unknown = sorted(set(changes) - set(kw))
        if unknown:
            raise ValueError(f"fork() takes {sorted(kw)}, got {unknown}")
        kw.update(changes)
        kw["capacity"] = max(int(kw["capacity"]), self.contacts.capacity)  # room for the warm start
        model = self.model
        if fr is not None:  # an immersed run's model holds the step's mobility: the fork gets the grains' own
            import dataclasses

            model = dataclasses.replace(model, body_inv_mass=wp.clone(fr.inv_mass0))
        new = Simulation(model, **kw)
        new.state.copy_from(self.state)
        if fr is not None:  # the fluid's fields go on (its step is Fluid.every times the new dt)
            for name in fr.FIELDS:
                wp.copy(getattr(new.scratch.fluid, name), getattr(fr, name))
            new.scratch.fluid._first = fr._first
        for name in WARM_FIELDS:
            src, dst = getattr(self.contacts, name), getattr(new.contacts, name)
            _copy(dst, src, count=min(src.shape[0], dst.shape[0]))
        wp.copy(new.scratch.wall_remove_at, self.scratch.wall_remove_at)
        new.settings.t0 = self.time  # the clock goes on from here (t = t0 + k dt)
        new.body_id = self.body_id.copy()
        if history:  # the same step count on the host and the device: t = t0 + k dt with k counted on
            n = self.steps_done
            new.stats.set_raw(*self.stats.raw())
            new.scratch.step_counter.assign(np.array([n], dtype=np.int32))
            new.settings.t0 = self.time - n * new.settings.dt
            new.set_warning_state(self.warning_state())
            if fr is not None:
                new.stats.fluid = dict(self.stats.fluid)
        return new

    def reorder(self, order=None) -> np.ndarray:
        """Renumber the bodies by the cell of their centre (`grainwarp.reorder`), between
        steps: a long mixed flow then reads memory as a freshly built column does. The run
        gets its own renumbered Model (`self.model`; the one it shared is left as it was),
        its state and warm start renumbered with it; `body_id` maps the new numbers to the
        bodies of the model the run was built with, and `state_in_build_order()` gives the
        state in those. The next step re-captures the graph. order: a given renumbering
        (new body -> current body, within scenes) instead of the cell order. Returns the
        order used. The same physics to float32 round-off (the sums over a body's
        contacts change order), not the same bits. An immersed run's fluid keeps its fields
        (they are cells) and renumbers its per-grain and per-sphere constants."""
        wp.synchronize_device(self.device)
        old = self.model
        if order is None:
            order = ro.cell_order(old, self.state.body_x.numpy(), self.scratch.cell_width)
        new = old.permuted(order)  # checks the order (InputError)
        order = np.asarray(order, dtype=np.int64)
        sph_new_of_old = ro.inverse(old._sphere_permutation(order))
        ro.permute_state(self.state, order)
        ro.remap_warm_start(self.contacts, sph_new_of_old, new.sphere_fixed)
        ro.relabel_contacts(self.contacts, ro.inverse(order), sph_new_of_old, old.n_spheres)
        if self.scratch.fluid is not None:  # the fluid's per-grain constants follow the grains
            self.scratch.fluid.permute(order, old._sphere_permutation(order))
        self.model = new
        self._energy_device = EnergySums(new, self.device)  # the masses in the new numbering
        self.body_id = self.body_id[order]
        self.scratch.launch.clear()
        self._graph = None
        self._fluid_graphs, self._fluid_eager = {}, set()
        self._eager_done = False
        self.fit_grid()
        wp.synchronize_device(self.device)
        return order

    @property
    def build_model(self) -> Model:
        """The model in the numbering the run was built with: `model` until a `reorder`,
        then the model the run was built with (rebuilt from the renumbered one once, for a
        run loaded from a checkpoint)."""
        if np.array_equal(self.body_id, np.arange(self.body_id.shape[0])):
            return self.model
        cached = getattr(self, "_build_model", None)
        if cached is None or cached[0] is not self.model:
            self._build_model = (self.model, self.model.permuted(ro.inverse(self.body_id)))
        return self._build_model[1]

    def current_index(self, ids) -> np.ndarray:
        """The current numbers of bodies given by their numbers in the build model."""
        return ro.inverse(self.body_id)[np.asarray(ids, dtype=np.int64)]

    def fit_grid(self) -> tuple:
        """Size the hash grid to where the spheres are now (`stages.grid_dims` of the
        current box, instead of the start's): a flow that has spread far beyond its start
        keeps its cells from aliasing. The contacts and their order do not depend on the
        grid's size, so the run keeps its bits (tests); the next step re-captures the
        graph if the size changed. `reorder` calls it. Returns the grid's dimensions."""
        m, sc = self.model, self.scratch
        if m.n_spheres == 0:
            return sc.grid_shape
        stages.sphere_positions(*self.stage_args)  # the grid's points now (the next step's first stage)
        x = sc.grid_x.numpy()
        reach = self.settings.query_radius
        bounds = (x.min(0) - reach, x.max(0) + reach)  # 2D: grid_dims reads the plane's two axes only
        if not (np.isfinite(bounds[0]).all() and np.isfinite(bounds[1]).all()):
            raise FloatingPointError("fit_grid: sphere positions are not finite")
        shape = stages.grid_dims(m.n_spheres, m.dim, m.n_scenes, bounds, sc.cell_width)
        if shape != sc.grid_shape:
            wp.synchronize_device(self.device)
            sc.set_grid_shape(shape, self.device)
            sc.launch.clear()
            self._graph = None
            self._fluid_graphs, self._fluid_eager = {}, set()
            self._eager_done = False
        return shape

    def state_in_build_order(self) -> dict:
        """`state.numpy()` with its rows in the numbering of the model the run was built
        with (the same as `state.numpy()` until a `reorder`)."""
        inv = ro.inverse(self.body_id)
        return {k: (v[inv] if k != "time" else v) for k, v in self.state.numpy().items()}

    # ------------------------------------------------------------------ checkpoints
    RUN_STATE = ("_overlap_warned", "_ill_posed_warned", "_energy_warned", "_energy_min", "_energy_last",
                 "_energy_scale")

    def warning_state(self) -> dict:
        """Which run-time warnings were given and the energy check's reference (what a
        checkpoint keeps, so that a resumed run warns as the uninterrupted one would)."""
        out = {k: getattr(self, k) for k in self.RUN_STATE}
        out["warned"] = sorted(self._warned)
        return out

    def set_warning_state(self, d: dict):
        for k in self.RUN_STATE:
            v = d[k]
            if k == "_overlap_warned" and isinstance(v, bool):  # older checkpoints: whether, not how deep
                v = self.OVERLAP_WARN * 2.0 * self.model.r_min if v else 0.0
            setattr(self, k, float(v) if isinstance(v, str) else v)
        self._warned = set(d.get("warned", ()))

    def save_checkpoint(self, path, extra: dict | None = None):
        """Write everything the next step needs (model, state, warm start, wall removal
        times, device step counter, clock, statistics, warning state) to an HDF5 file,
        atomically (`grainwarp.checkpoint`). extra: the caller's own data (scalars,
        strings, arrays, dicts of arrays), given back as `checkpoint_extra` on load."""
        from . import checkpoint

        checkpoint.save(self, path, extra)

    @classmethod
    def load_checkpoint(cls, path, device=None, model: Model | None = None) -> "Simulation":
        """The Simulation a checkpoint holds, on `device` (any: the arrays are stored bit
        for bit); its next steps are those the saved run would have taken. `model`: reuse
        an already built Model (checked to be the same). A truncated, damaged or foreign
        file raises `grainwarp.checkpoint.CheckpointError`."""
        from . import checkpoint

        return checkpoint.load(cls, path, device=device, model=model)

    def set_friction(self, mu: float):
        """Change the grain-grain Coulomb coefficient from the next step on (a packing
        prepared at one friction and run at another: low friction packs a column dense,
        high friction loose). The run gets its own copy of its Model with the new mu (a
        model it shares is left as it was); checkpoints store it; the next step re-captures
        the graph (the coefficient is a launch argument)."""
        import copy

        mu = real("mu", mu, 0.0, 10.0)
        self.model = copy.copy(self.model)
        self.model.mu = float(mu)
        self.scratch.launch.clear()
        self._graph = None
        self._fluid_graphs, self._fluid_eager = {}, set()
        self._eager_done = False

    def remove_wall(self, wall: int):
        """Remove a wall from now on (e.g. open the gate of a column). Takes effect at the
        next step; works with a captured graph (the removal time is device data). Only this
        Simulation sees it: the Model's planned removal times are left as they were."""
        n = len(self.model.wall_host)
        if n == 0:
            raise InputError("wall: the model has no walls to remove")
        wall = _count("wall", wall, 0, n - 1)
        t = self.scratch.wall_remove_at.numpy()
        t[wall] = min(t[wall], self.time)
        self.scratch.wall_remove_at.assign(t)
        fr = self.scratch.fluid
        if fr is not None and fr.blocking:  # its cells open now (the fluid's fields say so at once)
            fr.block(self.state.time, self.scratch.wall_remove_at)
