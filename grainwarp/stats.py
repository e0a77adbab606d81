"""Per-step statistics of a Simulation, gathered on the host after each batch."""

from __future__ import annotations

import numpy as np

from .kernels.enums import PATH_NAMES, FStat, Stat

__all__ = ["StepStats", "travel"]


def travel(max_speed, max_spin, reach: float, dt: float):
    """The time-step rule's measure per step, (max |v| + max |w| R) dt (guards.RunChecks.travel)."""
    return (np.asarray(max_speed) + np.asarray(max_spin) * reach) * dt


class StepStats:
    """Per-step statistics gathered on the host after each `Simulation.step(n)`.

    Arrays (one entry per step): time, iterations, residual, contacts, one count per
    local-solver path (separate, stick, newton, fallback, unresolved), ill_posed (contacts
    with mu |W_nT| >= W_nn), max_overlap (deepest overlap among pushing contacts, L) and
    law_residual (the contact law's residual of the step's result, max over contacts, in
    units of the step's reference velocity v_ref, |g| dt by default: `SolverSettings`), unconverged (1
    where the iterations reached max_iter without meeting tol; never with tol = 0),
    relaxation (what the step's iterations ended with: method="gauss_seidel" lowers it
    when a step stalls), colors (contacts' colours, method="gauss_seidel"; else 0),
    max_speed and max_spin (the fastest body's |v| and |w| at the end of the step), v_ref
    (the step's reference velocity, L/T: `SolverSettings.reference`; NaN for steps of a
    checkpoint written before it was recorded).

    An ensemble (Model.n_scenes > 1) keeps them per scene: each array is (steps, scenes),
    `summary()` counts over scene-steps (means and maxima over all of them), and
    `scene(k)` gives scene k's statistics alone, as a one-scene run would have them.
    """

    INT_FIELDS = ("iterations", "contacts") + PATH_NAMES + ("ill_posed", "unconverged", "colors")
    INT_COLUMNS = (Stat.ITERATIONS, Stat.CONTACTS) + tuple(Stat.PATH0 + k for k in range(len(PATH_NAMES))) + (
        Stat.ILL_POSED, Stat.UNCONVERGED, Stat.COLORS)
    FLOAT_FIELDS = ("residual", "max_overlap", "time", "law_residual", "relaxation", "max_speed", "max_spin", "v_ref")

    def __init__(self, guards: dict | None = None):
        self.n_scenes = 1  # the scene axis of the device statistics (set by append / set_raw)
        self._chunks = []  # (int columns, float columns) per batch: one list append commits a batch
        self._cache = None
        self.guards = guards or {}  # overlap limit, dt, alert gap, body reach: for summary()'s counts

    def append(self, si: np.ndarray, sf: np.ndarray):
        """A batch's device statistics, (steps, scenes, columns) (or (steps, columns): one scene)."""
        si, sf = _scened(si), _scened(sf)
        self.n_scenes = si.shape[1]
        self._chunks.append((si[:, :, list(self.INT_COLUMNS)].copy(), sf.copy()))
        self._cache = None

    def raw(self) -> tuple:
        """(int columns, float columns) of every step so far (what a checkpoint keeps):
        (steps, columns) for one scene, (steps, scenes, columns) for an ensemble."""
        si, sf = self._concatenate_raw()
        return (si[:, 0], sf[:, 0]) if self.n_scenes == 1 else (si, sf)

    def set_raw(self, si: np.ndarray, sf: np.ndarray):
        si, sf = _scened(np.asarray(si, np.int32)), _scened(np.asarray(sf, np.float32))
        if sf.shape[2] < FStat.COUNT:  # a checkpoint of a version that recorded fewer columns
            sf = np.concatenate([sf, np.full(sf.shape[:2] + (FStat.COUNT - sf.shape[2],), np.nan, np.float32)], axis=2)
        self.n_scenes = si.shape[1]
        self._chunks = [(si, sf)] if len(si) else []
        self._cache = None

    def scene(self, k: int) -> "StepStats":
        """Scene k's statistics alone (a copy): what the scene run by itself records."""
        from .checks import count

        k = count("scene", k, 0, self.n_scenes - 1)
        out = StepStats(self.guards)
        out._chunks = [(a[:, k:k + 1].copy(), b[:, k:k + 1].copy()) for a, b in self._chunks]
        return out

    def __len__(self):
        return int(sum(len(c[0]) for c in self._chunks))

    def nbytes(self) -> int:
        """Host bytes the statistics hold (about 80 per step, twice that once `arrays()`
        has cached their concatenation): what a long run's memory grows by."""
        n = sum(a.nbytes + b.nbytes for a, b in self._chunks)
        return int(n + (sum(v.nbytes for v in self._cache.values()) if self._cache else 0))

    def arrays(self) -> dict:
        if self._cache is None:
            self._cache = self._concatenate()
        return self._cache

    def _concatenate_raw(self) -> tuple:
        if not self._chunks:
            k = self.n_scenes
            return np.zeros((0, k, len(self.INT_COLUMNS)), np.int32), np.zeros((0, k, FStat.COUNT), np.float32)
        return np.concatenate([c[0] for c in self._chunks]), np.concatenate([c[1] for c in self._chunks])

    def _concatenate(self) -> dict:
        si, sf = self._concatenate_raw()
        if self.n_scenes == 1:
            si, sf = si[:, 0], sf[:, 0]
        out = {name: si[..., k] for k, name in enumerate(self.INT_FIELDS)}
        out.update({name: sf[..., k] for k, name in enumerate(self.FLOAT_FIELDS)})
        return out

    def __getattr__(self, name):
        if name in self.INT_FIELDS or name in self.FLOAT_FIELDS:
            return self.arrays()[name]
        raise AttributeError(name)

    def summary(self, last: int | None = None) -> dict:
        """Counts, means and maxima over the steps (the last `last` of them); for an
        ensemble over its scene-steps, with "scenes" added."""
        a = self.arrays()
        sl = slice(-last, None) if last else slice(None)
        it = a["iterations"][sl]
        out = {
            "steps": int(len(it)),
            "iterations_mean": float(it.mean()) if len(it) else 0.0,
            "iterations_max": int(it.max()) if len(it) else 0,
            "residual_max": float(a["residual"][sl].max()) if len(it) else 0.0,
            "law_residual_max": float(a["law_residual"][sl].max()) if len(it) else 0.0,
            "contacts_mean": float(a["contacts"][sl].mean()) if len(it) else 0.0,
            "ill_posed_total": int(a["ill_posed"][sl].sum()),
            "unconverged_steps": int(a["unconverged"][sl].sum()),
        }
        for p in PATH_NAMES:
            out[f"path_{p}"] = int(a[p][sl].sum())
        if self.n_scenes > 1:
            out["scenes"] = self.n_scenes
        g = self.guards
        if g:  # the run-time guards' counts (Simulation.GUARDS)
            out["overlap_steps"] = int(np.sum(a["max_overlap"][sl] > g["overlap"]))
            out["max_overlap"] = float(a["max_overlap"][sl].max()) if len(it) else 0.0
            moved = travel(a["max_speed"][sl], a["max_spin"][sl], g["reach"], g["dt"])
            out["fast_steps"] = int(np.sum(moved > g["alert"]))
        return out


def _scened(a: np.ndarray) -> np.ndarray:
    """(steps, columns) as (steps, 1, columns); (steps, scenes, columns) as it is."""
    return a[:, None] if a.ndim == 2 else a
