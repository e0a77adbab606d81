"""The grains' kinetic and gravitational energies, summed on the device in float64
(`kernels/energy.py`) and read back as a few partial sums per scene: the energy check
after every batch, the rest tests and `Simulation.kinetic_energy` no longer copy the
whole state to the host (which at 10^7 rods took seconds per batch).

A scene's sums are those of the scene run alone, bit for bit: its chunks of bodies start
at its first body, each chunk is summed in body order, and the scene's chunks are summed
on the host in chunk order.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from .kernels import energy as ken


class EnergySums:
    """Device arrays for one model: chunk_start (chunks + 1,) int, body_mass (N,) float64,
    partials (chunks, 3) float64; scene_chunks: per scene, its (first, stop) chunk
    indices. CHUNK bodies per chunk (fewer at a scene's end)."""

    CHUNK = 256

    def __init__(self, model, device):
        self.model = model
        starts, self.scene_chunks = [], []
        for s in range(model.n_scenes):
            sl = model.scene_bodies(s)
            first = len(starts)
            starts.extend(range(sl.start, sl.stop, self.CHUNK))
            self.scene_chunks.append((first, len(starts)))
        starts.append(model.n_bodies)
        self.chunk_start = wp.array(np.asarray(starts, dtype=np.int32), dtype=int, device=device)
        self.body_mass = wp.array(np.asarray(model.body_mass_host, dtype=np.float64), dtype=wp.float64, device=device)
        self.partials = wp.zeros((len(starts) - 1, 3), dtype=wp.float64, device=device)

    def arrays(self) -> dict:
        return {"chunk_start": self.chunk_start, "body_mass": self.body_mass, "partials": self.partials}

    def scene_sums(self, state, gravity) -> np.ndarray:
        """(n_scenes, 3) float64 per scene: sum m |v|^2, sum I w_body^2, sum m x . g."""
        m = self.model
        n = self.partials.shape[0]
        if n:
            wp.launch(ken.energy_partials, n, [self.chunk_start, self.body_mass, m.body_inertia, gravity, state.body_x,
                      state.body_q, state.body_v, state.body_w, self.partials], device=self.partials.device)
        p = self.partials.numpy()
        out = np.zeros((m.n_scenes, 3))
        for s, (a, b) in enumerate(self.scene_chunks):
            if b > a:
                out[s] = np.sum(p[a:b], axis=0)
        return out


def kinetic_and_potential(sums: np.ndarray) -> tuple:
    """(kinetic, gravitational) energy from rows of `EnergySums.scene_sums` summed."""
    t = np.sum(sums, axis=0) if sums.ndim == 2 else sums
    return float(0.5 * t[0] + 0.5 * t[1]), -float(t[2])
