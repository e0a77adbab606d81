"""Run-time guards of a Simulation: what it checks after each batch of steps (and at
construction), the rule each applies, and the energies the energy check uses. A mixin:
`Simulation` inherits these methods; they read its model, settings, statistics and
state (docs/method.md, "Where the run says it fails")."""

from __future__ import annotations

import warnings

import numpy as np

from .checks import InputError
from .energy import kinetic_and_potential
from .kernels.enums import PATH_NAMES, FStat, Stat
from .model import quat_rotate_np
from .stats import travel


def body_kinetic_energies(model, s: dict, rows) -> np.ndarray:
    """(len(rows),) translational + rotational kinetic energy of each body of `rows` (a
    slice or an index array) of the snapshot s (float64; 3D: the spin in the body's frame)."""
    m = model.body_mass_host[rows]
    inertia = model.body_inertia.numpy()[rows].astype(np.float64)
    w = s["w"][rows].astype(np.float64)
    if model.dim == 2:
        rot = inertia * w**2
    else:
        rot = np.sum(inertia * quat_rotate_np(s["q"][rows] * np.array([-1, -1, -1, 1.0]), w) ** 2, axis=1)
    return 0.5 * m * np.sum(s["v"][rows].astype(np.float64) ** 2, axis=1) + 0.5 * rot


def kinetic_energy(model, s: dict, rows=slice(None)) -> float:
    """Translational + rotational kinetic energy (float64) of the bodies `rows` (a slice or
    an index array) of the state snapshot s, whose rows are in model's numbering: a
    scene's is what the same scene alone gives, bit for bit (the same sums over the same
    rows). The sum of `body_kinetic_energies`."""
    return float(np.sum(body_kinetic_energies(model, s, rows)))


OVERLAP_WARN = 0.01  # of the smallest sphere diameter


def overlap_warning(overlaps: np.ndarray, start: int, travel: np.ndarray, d_min: float, warned: float,
                    dt: float, alert: float, capped: int):
    """The overlap warning a batch of steps is due, as (its depth, its text), or None.

    Due when a pushing contact overlaps by more than OVERLAP_WARN of the smallest sphere
    diameter d_min (the time step is too large for the impacts, or the steps end
    unconverged: `grainwarp study failure_map`), and again each time the deepest overlap
    has doubled since the depth last warned about (`warned`, 0 for none), so that one that
    keeps growing is not silent: a million-rod collapse whose steps ended at the sweep cap
    grew from 1.5 % to 7.1 % of a diameter after its one warning. overlaps, travel: the
    batch's per-step deepest overlap and the time-step rule's measure (`RunChecks.travel`),
    whose breach the text names with the dt the rule asks for; start: the batch's first
    step; capped: the run's steps at the sweep cap so far."""
    limit = max(OVERLAP_WARN * d_min, 2.0 * warned)
    worst = float(np.max(overlaps, initial=0.0))
    if worst <= limit:
        return None
    first = start + int(np.argmax(overlaps > limit))
    cause = f"dt = {dt:g} is too large for these impacts or the steps end unconverged ({capped} so far at the cap)"
    k = int(np.argmax(travel))
    if travel[k] > alert:
        cause += (f"; the fastest grain moved {travel[k]:.3g} in one step, more than the alert gap {alert:.3g} within "
                  f"which contacts are found (the rule (|v| + |w| R) dt <= alert asks for dt <= {dt * alert / travel[k]:.3g}, "
                  "or a larger alert, whose early contacts may stop fast-turning grains that would pass each other: "
                  "check it against a smaller dt)")
    grew = " (more than twice the last warning's)" if warned > 0 else ""
    return worst, (f"overlap {worst:.3g} (= {worst / d_min:.1%} of the smallest sphere diameter){grew} by step "
                   f"{first}: {cause}")


class RunChecks:
    """The guards' thresholds and checks (mixed into Simulation)."""

    OVERLAP_WARN = OVERLAP_WARN  # of the smallest sphere diameter (`overlap_warning`)
    OVERLAP_ERROR = 0.5  # of the smallest sphere diameter: an error (the batch is rolled back)
    CAP_WARN = 0.1  # fraction of a batch's steps ending at max_iter
    EXTENT_WARN = 1e-3  # float32 spacing of the largest coordinate, in smallest radii
    IMPULSE_WARN = 1e-31  # (m_min v_ref)^2: the local solver's squared impulses near float32's normal range
    IMPULSE_ERROR = 1e-37

    def travel(self, sf: np.ndarray) -> np.ndarray:
        """The time-step rule's measure, per step: (max |v| + max |w| R) dt, R the largest
        body reach (centre of mass to the farthest sphere surface). Contacts are found
        within the alert gap, so a grain that moves more than the gap in one step can reach
        a contact no step has seen: the rule is travel <= alert. It is a bound (the fastest
        translation and spin may belong to different grains): the main job's rain breaks
        it with overlaps below 1 % of a diameter, so breaking it is counted
        (`stats.summary()["fast_steps"]`) and named in the overlap warning, not warned
        about alone."""
        return travel(sf[:, FStat.MAX_SPEED], sf[:, FStat.MAX_SPIN], self.reach, self.dt)

    def _warn_once(self, key: str, text: str):
        if key not in self._warned:
            self._warned.add(key)
            warnings.warn(text, RuntimeWarning, stacklevel=5)  # the caller of step()

    def _check_scales(self):
        """At construction: float32 resolution of the scene's extent and of its impulses.

        Positions are float32: at a coordinate X their spacing is about 1.2e-7 X; gaps
        and overlaps are resolved no better, so when that spacing is more than EXTENT_WARN
        (0.1 %) of the smallest sphere radius the scene is too far from the origin (or
        too large) for its grains: a warning. Impulses: the local solver forms squares of
        impulses, whose scale is P0 = m_min v_ref (smallest body mass times the reference
        velocity |g| dt): P0^2 below IMPULSE_WARN (1e-31) leaves its relative tests within
        a few decades of float32's smallest normal number 1.2e-38 (unresolved local
        solves appear), a warning; below IMPULSE_ERROR (1e-37) the solves underflow and
        the grains sink into each other, an error. Both depend on the units only: lengths
        in mm and masses in mg scale P0 by 1e9."""
        m = self.model
        pts = [np.abs(m.x0).max()]
        for w in m.wall_host:
            pts += [abs(float(w["offset"])), float(np.abs(w["lo"]).max()), float(np.abs(w["hi"]).max())]
        extent = float(max(pts))
        spacing = float(np.spacing(np.float32(extent)))
        if spacing > self.EXTENT_WARN * m.r_min:
            warnings.warn(f"the scene reaches |x| = {extent:.4g}, where float32 positions are {spacing:.3g} apart: "
                          f"{spacing / m.r_min:.2%} of the smallest sphere radius {m.r_min:.3g} (the rule: at most "
                          f"{self.EXTENT_WARN:.1%}); gaps and overlaps are resolved no better. Recentre the scene "
                          "near the origin or use a smaller length unit", RuntimeWarning, stacklevel=3)
        p0 = float(np.min(m.body_mass_host)) * self.settings.v_ref
        if p0 * p0 < self.IMPULSE_ERROR:
            raise InputError(
                f"impulse scale m_min v_ref = {p0:.3g} (smallest body mass x |g| dt): its square {p0 * p0:.3g} is below "
                f"{self.IMPULSE_ERROR:g}, where the float32 local solves underflow (grains would sink into each "
                "other); use smaller units, e.g. lengths in mm and masses in mg (P0 x 1e9)")
        if p0 * p0 < self.IMPULSE_WARN:
            warnings.warn(f"impulse scale m_min v_ref = {p0:.3g}: its square {p0 * p0:.3g} is below "
                          f"{self.IMPULSE_WARN:g}, near float32's smallest normal number; the local solves will "
                          "report unresolved contacts. Use smaller units, e.g. lengths in mm and masses in mg",
                          RuntimeWarning, stacklevel=3)

    def _check_guards(self, si: np.ndarray, sf: np.ndarray, start: int):
        """After each batch (each warning once per simulation; `stats.summary()` counts
        them): steps at the sweep cap, unresolved local solves."""
        capped = si[:, Stat.UNCONVERGED] / self.model.n_scenes  # an ensemble: the scenes' summed counts
        steps = "steps" if self.model.n_scenes == 1 else f"the {self.model.n_scenes} scenes' steps"
        if len(capped) >= 10 and capped.mean() > self.CAP_WARN:
            self._warn_once("cap", f"{capped.mean():.0%} of {steps} {start}..{start + len(capped) - 1} ended at the "
                            f"{self.solver.max_iter}-sweep cap without meeting tol = {self.solver.tol:g}: their "
                            "impulses carry the error sim.stats.law_residual reports; raise max_iter, lower dt or use "
                            "method='gauss_seidel'")
        unresolved = si[:, Stat.PATH0 + PATH_NAMES.index("unresolved")]
        if np.any(unresolved):
            k = int(np.argmax(unresolved > 0))
            self._warn_once("unresolved", f"step {start + k}: {int(unresolved[k])} local contact problems were not "
                            "resolved (no valid sliding root; the contact kept its last impulse); "
                            "sim.stats.unresolved counts them")

    ENERGY_WARN = 0.01  # of the grains' weight times the smallest sphere diameter

    def _check_overlap(self, overlaps: np.ndarray, start: int, travel: np.ndarray):
        """`overlap_warning` of a batch; the depth it warned about is kept (and checkpointed)."""
        due = overlap_warning(overlaps, start, travel, 2.0 * self.model.r_min, float(self._overlap_warned),
                              self.dt, self.alert, int(self.stats.unconverged.sum()))
        if due is not None:
            self._overlap_warned, text = due
            warnings.warn(text, RuntimeWarning, stacklevel=4)  # the caller of step()

    def _check_ill_posed(self, counts: np.ndarray, start: int):
        """Warn (once per simulation) at the first step with a contact whose block is
        ill-posed (mu |W_nT| >= W_nn: friction strong enough for Painleve's paradox; the
        local solver then takes the jam or lift-off solution, `grainwarp study
        failure_cases`). `sim.stats.ill_posed` counts them per step."""
        if np.any(counts) and not self._ill_posed_warned:
            self._ill_posed_warned = True
            first = int(np.argmax(counts > 0))
            warnings.warn(f"{int(counts[first])} ill-posed contacts (mu |W_nT| >= W_nn, Painleve) at step "
                          f"{start + first}: the friction allows no sliding solution there, the step takes an "
                          "impulsive one (sim.stats.ill_posed counts them)", RuntimeWarning, stacklevel=4)

    def energy(self) -> float:
        """Kinetic plus gravitational energy of the grains (float64 on the host; the
        potential's zero at the origin)."""
        kinetic, potential = self._energies()
        return kinetic + potential

    def _energy_sums(self) -> np.ndarray:
        """(n_scenes, 3) float64 sums of the current state, reduced on the device
        (`grainwarp.energy`): m |v|^2, I w_body^2, m x . g."""
        return self._energy_device.scene_sums(self.state, self.settings.gravity)

    def _energies(self) -> tuple:
        """(kinetic, gravitational) energy of the current state (float64, summed on the device)."""
        return kinetic_and_potential(self._energy_sums())

    def _energy_baseline(self):
        """Where the energy check starts from: the energy before the first step, and again
        whenever the state was changed between two calls of step() (new velocities)."""
        if self._energy_warned:
            return
        kinetic, potential = self._energies()
        e = kinetic + potential
        if self._energy_last is None or e != self._energy_last:
            self._energy_min = e
            self._energy_scale = self.ENERGY_WARN * (self._weight() * 2.0 * self.model.r_min + kinetic)

    def _weight(self) -> float:
        return float(np.sum(self.model.body_mass_host)) * float(np.linalg.norm(np.asarray(self.settings.gravity)))

    def _check_energy(self):
        """Warn (once per simulation) when the total energy rises above its lowest value
        since the baseline by more than ENERGY_WARN times (the grains' weight times the
        smallest sphere diameter plus the kinetic energy of the baseline): the contact
        laws dissipate (or, at restitution 1, keep) energy, so a rise is a solver or
        time-step failure. Checked after every batch of steps. Not in an immersed run: the
        fluid does work on the grains (a fluidised bed gains energy by design)."""
        if self._energy_warned or getattr(self.scratch, "fluid", None) is not None:
            return
        e = self.energy()
        self._energy_last = e
        self._energy_min = min(self._energy_min, e)
        rise = e - self._energy_min
        if self._energy_scale > 0 and rise > self._energy_scale:
            self._energy_warned = True
            warnings.warn(f"the total energy rose by {rise:.3g} J by step {self.steps_done}, more than "
                          f"{self.ENERGY_WARN:.0%} of (weight x smallest diameter + initial kinetic energy): the steps "
                          f"gain energy (dt = {self.dt:g}, {int(self.stats.unconverged.sum())} steps at the cap so far)",
                          RuntimeWarning, stacklevel=4)

    def scene_kinetic_energies(self) -> np.ndarray:
        """(n_scenes,) kinetic energy of each scene of an ensemble (float64; each scene's
        what the scene alone gives, bit for bit)."""
        return np.array([kinetic_and_potential(row)[0] for row in self._energy_sums()])

    def kinetic_energy(self) -> float:
        """Translational + rotational kinetic energy (float64, summed on the device)."""
        return self._energies()[0]
