"""HDF5 output through h5py.

Layout (all arrays float32 unless said, one file per run):

    /                        attrs: every run parameter (scalars and strings)
    /model/template          (n_bodies,) int32     template of each body
    /model/sphere_body       (n_spheres,) int32
    /model                   attrs: dim (2 or 3), templates
    /model/sphere_offset     (n_spheres, dim)      body (principal) frame
    /model/sphere_radius     (n_spheres,)
    /model/body_mass         (n_bodies,) float64
    /frames/time             (n_frames,)
    /frames/x                (n_frames, n_bodies, dim)   centre of mass
    /frames/q                (n_frames, n_bodies, 4)     quaternion xyzw (2D: (n_frames, n_bodies) angle, rad)
    /frames/sphere_x         (n_frames, n_spheres, 3)    sphere centres for ParaView (2D: z = 0)
    /final/x, q, v, w        (n_bodies, ...)             (2D: w is (n_bodies,))
    /stats/<field>           (n_steps,)   per-step solver statistics
    /results                 attrs: runout, final height, orientation fit, ...

The file is written under a temporary name and renamed on close, so an interrupted run
never leaves a half-written file in place of a good one.
"""

from __future__ import annotations

import os

import h5py
import numpy as np



def _attr(v):
    if isinstance(v, (bool, int, float, str, np.integer, np.floating)):
        return v
    if v is None:
        return "None"
    return str(v)


class RunWriter:
    """Context manager writing one run. `path` appears only when the run closed cleanly."""

    def __init__(self, path: str, model, params: dict):
        self.path = path
        self.tmp = f"{path}.partial"
        self.model = model
        self.params = params
        self.f = None

    def __enter__(self):
        d = os.path.dirname(os.path.abspath(self.path))
        os.makedirs(d, exist_ok=True)
        self.f = h5py.File(self.tmp, "w")
        for k, v in self.params.items():
            self.f.attrs[k] = _attr(v)
        m = self.model
        g = self.f.create_group("model")
        g["template"] = m.body_template.astype(np.int32)
        g["sphere_body"] = m.sphere_body.numpy().astype(np.int32)
        g["sphere_offset"] = m.sphere_offset.numpy()
        g["sphere_radius"] = m.sphere_radius.numpy()
        g["body_mass"] = m.body_mass_host
        g.attrs["templates"] = ",".join(t.name for t in m.templates)
        g.attrs["dim"] = int(m.dim)
        fr = self.f.create_group("frames")
        nb, ns, d = m.n_bodies, m.n_spheres, m.dim
        q_shape = (nb, 4) if d == 3 else (nb,)
        fr.create_dataset("time", shape=(0,), maxshape=(None,), dtype="f8")
        fr.create_dataset("x", shape=(0, nb, d), maxshape=(None, nb, d), dtype="f4", chunks=(1, nb, d))
        fr.create_dataset("q", shape=(0,) + q_shape, maxshape=(None,) + q_shape, dtype="f4", chunks=(1,) + q_shape)
        fr.create_dataset("sphere_x", shape=(0, ns, 3), maxshape=(None, ns, 3), dtype="f4", chunks=(1, ns, 3))
        return self

    def frame(self, state: dict):
        fr = self.f["frames"]
        k = fr["time"].shape[0]
        for name in ("time", "x", "q", "sphere_x"):
            fr[name].resize(k + 1, axis=0)
        fr["time"][k] = state["time"]
        fr["x"][k] = state["x"]
        fr["q"][k] = state["q"]
        sx = self.model.sphere_world(state["x"], state["q"])
        if sx.shape[1] == 2:
            sx = np.concatenate([sx, np.zeros((len(sx), 1))], 1)
        fr["sphere_x"][k] = sx

    def final(self, state: dict, stats: dict, results: dict):
        g = self.f.create_group("final")
        for k in ("x", "q", "v", "w"):
            g[k] = state[k]
        g.attrs["time"] = state["time"]
        s = self.f.create_group("stats")
        for k, v in stats.items():
            s[k] = v
        r = self.f.create_group("results")
        for k, v in results.items():
            r.attrs[k] = _attr(v)

    def __exit__(self, exc_type, exc, tb):
        self.f.close()
        if exc_type is None:
            os.replace(self.tmp, self.path)
        else:
            os.remove(self.tmp)
        return False
