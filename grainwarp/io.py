"""HDF5 output through h5py, safe against crashes.

Layout (all arrays float32 unless said, one file per run):

    /                        attrs: every run parameter (scalars and strings), status
                             ("running" while the run goes; "complete" or "interrupted")
    /model/template          (n_bodies,) int32     template of each body
    /model/sphere_body       (n_spheres,) int32
    /model                   attrs: dim (2 or 3), templates
    /model/sphere_offset     (n_spheres, dim)      body (principal) frame
    /model/sphere_radius     (n_spheres,)
    /model/body_mass         (n_bodies,) float64
    /progress                (3,) float64: frames written, steps done, simulated time
    /frames/time             (n_frames,) float64
    /frames/step             (n_frames,) int64
    /frames/x                (n_frames, n_bodies, dim)   centre of mass
    /frames/q                (n_frames, n_bodies, 4)     quaternion xyzw (2D: (n_frames, n_bodies) angle, rad)
    /frames/sphere_x         (n_frames, n_spheres, 3)    sphere centres for ParaView (2D: z = 0)
    /frames/sphere_v         (n_frames, n_spheres, 3)    velocity of each sphere's centre, v + w x r
    /frames/centre3, velocity3, spin3, axis3 (n_frames, n_bodies, 3)   centre of mass, velocity,
                             angular velocity and long axis of each grain, three components
                             (2D: z = 0; the spin about z) for ParaView's glyphs
    /frames/wall_active      (n_frames, n_walls) uint8   1 where the wall is present at the frame
    /frames/net_<measure>    (n_frames,) float64: the contact network of the frame's last step and
                             the grains' orientation (`analysis.device_network_measures`): z,
                             z_with_walls, z_no_rattlers, rattler_fraction, fabric_anisotropy,
                             sliding_fraction, mean_force, nematic_S, orientation_a,
                             orientation_theta_star; net_fabric, net_nematic_Q (n_frames, dim, dim)
    /model/wall_kind, wall_normal, wall_offset, wall_lo, wall_hi   (n_walls, ...) the walls, 3
                             components (2D: z = 0)
    /final/x, q, v, w        (n_bodies, ...)             (2D: w is (n_bodies,)), at the end or the interruption
    /fluid/eps, p            (n_frames, nz, ny, nx) an immersed run's porosity and pressure per
                             cell (x fastest, as ParaView reads a regular grid); /fluid/u
                             (n_frames, nz, ny, nx, 3) the cell-centred fluid velocity; /fluid/solid
                             (n_frames, nz, ny, nx) uint8: 1 in cells wholly inside a wall's solid
                             (`Fluid.walls`; absent from files written before); /fluid
                             attrs: lo (3,), spacing, shape (nx, ny, nz)
    /stats/<field>           (n_steps,)   per-step solver statistics
    /results                 attrs: runout, final height, orientation fit, ... (an interrupted run:
                             what exists: status, phase, steps, time)

Crash safety. A run is written to `NAME.partial` in HDF5's single-writer mode (SWMR),
each frame appended and flushed as it is produced: h5py guarantees that such a file is
valid whatever happens to the writer, so after a SIGKILL or a power cut every frame
flushed before it opens, and /progress says how far the run got. Such a file is still
marked as open for writing: open it with `open_run(path)` (or `h5py.File(path, "r",
swmr=True)`). A run that ends, or is interrupted by SIGINT / SIGTERM (the main job
finishes the frame in progress), closes the file cleanly and writes /final, /stats and
/results; only a complete run replaces `NAME`, so an older result of the same name is kept
until the new one is complete. Output paths are checked before any work (`check_output`).
"""

from __future__ import annotations

import os

import h5py
import numpy as np

from .checks import InputError
from .runfile import open_run  # noqa: F401 (re-exported: grainwarp.io.open_run)

NET_SCALARS = ("z", "z_with_walls", "z_no_rattlers", "rattler_fraction", "fabric_anisotropy", "sliding_fraction",
               "mean_force", "nematic_S", "orientation_a", "orientation_theta_star")
NET_TENSORS = ("fabric", "nematic_Q")
FLUID_FRAMES = ("eps", "p", "u", "solid")  # an immersed run's per-frame cell fields in /fluid
FRAME_FIELDS = ("time", "step", "x", "q", "sphere_x", "centre3", "velocity3", "spin3", "axis3", "sphere_v",
                "wall_active") + tuple(f"net_{k}" for k in NET_SCALARS + NET_TENSORS)


def _attr(v):
    if isinstance(v, (bool, int, float, str, np.integer, np.floating)):
        return v
    if v is None:
        return "None"
    return str(v)


def pad3(a: np.ndarray) -> np.ndarray:
    """(n, 2) -> (n, 3) with z = 0; (n,) spins -> (n, 3) about z; (n, 3) unchanged."""
    a = np.asarray(a, dtype=np.float32)
    if a.ndim == 1:
        return np.stack([np.zeros_like(a), np.zeros_like(a), a], 1)
    if a.shape[1] == 2:
        return np.concatenate([a, np.zeros((len(a), 1), np.float32)], 1)
    return a


def paraview_fields(model, state: dict) -> dict:
    """A frame's per-sphere and per-grain arrays for ParaView, three components each: sphere
    centres and their velocities v + w x r, grain centres, velocities, spins, long axes."""
    sb = model.sphere_body.numpy()
    sx = model.sphere_world(state["x"], state["q"])
    r = sx - state["x"][sb]
    w3 = pad3(state["w"]).astype(np.float64)
    sv = pad3(state["v"])[sb] + np.cross(w3[sb], pad3(r))
    return {"sphere_x": pad3(sx), "sphere_v": sv.astype(np.float32), "centre3": pad3(state["x"]),
            "velocity3": pad3(state["v"]), "spin3": pad3(state["w"]), "axis3": pad3(model.body_axes(state["q"]))}


def check_output(path: str, what: str = "--out"):
    """Refuse an output path before any simulation time is spent: a directory, an
    unwritable folder, a name without a file part."""
    path = os.fspath(path)
    if not path or path.endswith(os.sep):
        raise InputError(f"{what} must name a file, got {path!r}")
    if os.path.isdir(path):
        raise InputError(f"{what} {path!r} is a directory; give a file name such as {os.path.join(path, 'run.h5')!r}")
    d = os.path.dirname(os.path.abspath(path))
    probe = d
    while not os.path.exists(probe):  # the nearest existing folder must let us create the rest
        probe = os.path.dirname(probe)
    if not os.path.isdir(probe):
        raise InputError(f"{what} {path!r}: {probe!r} is a file, not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise InputError(f"{what} {path!r}: the folder {probe!r} is not writable")
    if os.path.exists(path) and not os.access(path, os.W_OK):
        raise InputError(f"{what} {path!r} exists and is not writable")


def partial_path(path: str) -> str:
    return f"{os.fspath(path)}.partial"


def recover(path: str, out: str | None = None) -> str:
    """A cleanly closed copy of a killed run's partial file (`NAME.partial` ->
    `NAME.recovered.h5`), holding its first /progress frames, for readers that refuse a
    file still marked as open for writing (ParaView, plain h5py); returns its path. The
    XDMF sidecar is written beside it."""
    from . import xdmf

    path = os.fspath(path)
    if out is None:
        base = path[:-len(".partial")] if path.endswith(".partial") else path
        out = os.path.splitext(base)[0] + ".recovered.h5"
    check_output(out, "the recovered file")
    tmp = out + ".tmp"
    with open_run(path) as src, h5py.File(tmp, "w") as dst:
        for k, v in src.attrs.items():
            dst.attrs[k] = v
        n = int(src["progress"][0])
        for name, obj in src.items():
            if name == "frames":
                fr = dst.create_group("frames")
                for field, d in obj.items():
                    fr.create_dataset(field, data=d[:n], maxshape=(None,) + d.shape[1:], chunks=d.chunks)
            else:
                src.copy(obj, dst, name=name)
        dst.attrs["status"] = "recovered"
    os.replace(tmp, out)
    xdmf.write(out)
    return out


class RunWriter:
    """Context manager writing one run to `path` (through `path.partial`, see the module
    docstring). `frame(state)` appends and flushes a frame; `finish(state, stats, results,
    status)` closes it with its summary; only status "complete" moves it to `path`.
    An exception inside the block leaves the partial file as the last flush left it.

    resume=k: go on with the partial file of an earlier run of the same model, keeping its
    first k frames (those its checkpoint knows of).

    shift: (n_scenes, 3) display offsets of an ensemble's scenes (which share one place):
    what ParaView sees (/frames/sphere_x, centre3 and the walls) is scene k moved by
    shift[k], so that the replicas stand side by side; /frames/x and /final stay where the
    simulation has them. series: more per-frame arrays, name -> shape of one frame's value
    (float64), in /frames/NAME, given to `frame(series=...)`."""

    def __init__(self, path: str, model, params: dict, resume: int | None = None, shift=None,
                 series: dict | None = None):
        self.path = os.fspath(path)
        self.tmp = partial_path(self.path)
        self.model = model
        self.params = params
        self.resume = resume
        self.f = None
        self.frames = 0
        self.sidecar = None  # the XDMF file written by finish()
        self.shift = None if shift is None else np.asarray(shift, np.float32).reshape(-1, 3)
        self.series = dict(series or {})

    # ------------------------------------------------------------------ setup
    def _create(self, path):
        f = h5py.File(path, "w", libver="latest")
        for k, v in self.params.items():
            f.attrs[k] = _attr(v)
        f.attrs["status"] = "running"
        m = self.model
        g = f.create_group("model")
        g["template"] = m.body_template.astype(np.int32)
        g["sphere_body"] = m.sphere_body.numpy().astype(np.int32)
        g["sphere_offset"] = m.sphere_offset.numpy()
        g["sphere_radius"] = m.sphere_radius.numpy()
        g["body_mass"] = m.body_mass_host
        g["body_fixed"] = m.body_fixed.astype(np.uint8)  # 1: a fixed grain (glued floor, lifted gate)
        g.attrs["templates"] = ",".join(t.name for t in m.templates)
        g.attrs["dim"] = int(m.dim)
        f.create_dataset("progress", data=np.zeros(3))
        fr = f.create_group("frames")
        nb, ns, d = m.n_bodies, m.n_spheres, m.dim
        q_shape = (nb, 4) if d == 3 else (nb,)
        fr.create_dataset("time", shape=(0,), maxshape=(None,), dtype="f8", chunks=(256,))
        fr.create_dataset("step", shape=(0,), maxshape=(None,), dtype="i8", chunks=(256,))
        fr.create_dataset("x", shape=(0, nb, d), maxshape=(None, nb, d), dtype="f4", chunks=(1, nb, d))
        fr.create_dataset("q", shape=(0,) + q_shape, maxshape=(None,) + q_shape, dtype="f4", chunks=(1,) + q_shape)
        fr.create_dataset("sphere_x", shape=(0, ns, 3), maxshape=(None, ns, 3), dtype="f4", chunks=(1, ns, 3))
        fr.create_dataset("sphere_v", shape=(0, ns, 3), maxshape=(None, ns, 3), dtype="f4", chunks=(1, ns, 3))
        for name in ("centre3", "velocity3", "spin3", "axis3"):
            fr.create_dataset(name, shape=(0, nb, 3), maxshape=(None, nb, 3), dtype="f4", chunks=(1, nb, 3))
        for name in NET_SCALARS:
            fr.create_dataset(f"net_{name}", shape=(0,), maxshape=(None,), dtype="f8", chunks=(256,))
        for name in NET_TENSORS:
            fr.create_dataset(f"net_{name}", shape=(0, d, d), maxshape=(None, d, d), dtype="f8", chunks=(64, d, d))
        for name, shape in self.series.items():
            shape = tuple(shape)
            fr.create_dataset(name, shape=(0,) + shape, maxshape=(None,) + shape, dtype="f8", chunks=(64,) + shape)
        fl = getattr(m, "fluid", None)
        if fl is not None:  # an immersed run: the fluid's cell fields, per frame
            g = f.create_group("fluid")
            g.attrs["lo"] = np.asarray(fl.lo, dtype=np.float64)
            g.attrs["spacing"] = float(fl.spacing)
            g.attrs["shape"] = np.asarray(fl.shape, dtype=np.int64)
            cells = tuple(int(x) for x in fl.shape[::-1])
            for name, shape in (("eps", cells), ("p", cells), ("u", cells + (3,))):
                g.create_dataset(name, shape=(0,) + shape, maxshape=(None,) + shape, dtype="f4", chunks=(1,) + shape)
            g.create_dataset("solid", shape=(0,) + cells, maxshape=(None,) + cells, dtype="u1", chunks=(1,) + cells)
            g = f["model"]
        nw = m.n_walls
        fr.create_dataset("wall_active", shape=(0, nw), maxshape=(None, nw), dtype="u1", chunks=(64, nw))
        w3 = lambda a: pad3(a.numpy().reshape(nw, -1))  # noqa: E731
        g["wall_kind"] = m.wall_kind.numpy().astype(np.int32)
        normal, lo, hi, offset = w3(m.wall_normal), w3(m.wall_lo), w3(m.wall_hi), m.wall_offset.numpy()
        if self.shift is not None:  # each scene's walls moved with its grains (display only)
            ws = self.shift[np.repeat(np.arange(m.n_scenes), np.diff(m.scene_wall_start))]
            lo, hi = lo + ws, hi + ws
            offset = offset + np.sum(normal * ws, axis=1).astype(offset.dtype)
            g["scene_shift"] = self.shift
            g["scene_body_start"] = np.asarray(m.scene_body_start, dtype=np.int64)  # scene k: bodies [s_k, s_k+1)
        g["wall_normal"], g["wall_lo"], g["wall_hi"], g["wall_offset"] = normal, lo, hi, offset
        return f

    def __enter__(self):
        os.makedirs(os.path.dirname(os.path.abspath(self.path)), exist_ok=True)
        if self.resume is None:
            self.f = self._create(self.tmp)
        else:
            self.f = self._continue(self.resume)
        self.f.swmr_mode = True
        self.f.flush()
        return self

    def _continue(self, keep: int):
        """A fresh partial file holding the old one's first `keep` frames."""
        if not os.path.exists(self.tmp):
            raise InputError(f"cannot resume: {self.tmp!r} (the interrupted run's frames) is missing")
        new = f"{self.tmp}.resume"
        f = self._create(new)
        with open_run(self.tmp) as old:
            have = old["frames/time"].shape[0]
            if have < keep:
                f.close()
                os.remove(new)
                raise InputError(f"cannot resume: {self.tmp!r} holds {have} frames, the checkpoint knows of {keep}")
            names = [f"frames/{n}" for n in (*FRAME_FIELDS, *self.series)]
            names += [f"fluid/{n}" for n in FLUID_FRAMES if "fluid" in f and f"fluid/{n}" in old]
            for name in names:
                src, dst = old[name], f[name]
                dst.resize(keep, axis=0)
                for k in range(0, keep, 64):
                    dst[k:min(keep, k + 64)] = src[k:min(keep, k + 64)]
            f["progress"][...] = [keep, old["frames/step"][keep - 1] if keep else 0, old["frames/time"][keep - 1] if keep else 0]
        f.flush()
        os.replace(new, self.tmp)
        self.frames = keep
        return f

    # ------------------------------------------------------------------ frames
    def frame(self, state: dict, step: int = 0, wall_remove_at=None, network: dict | None = None,
              series: dict | None = None, fluid: dict | None = None):
        """Append one frame and flush it to disk; /progress moves last. wall_remove_at: the
        run's wall removal times (Simulation.scratch.wall_remove_at), else the model's;
        network: `analysis.network_measures` of the frame (NaN where not given); series:
        more per-frame arrays (name -> array of a fixed shape), each in /frames/NAME; fluid:
        an immersed run's `FluidRun.fields()` (required when the model has a fluid)."""
        fr = self.f["frames"]
        k = self.frames
        m = self.model
        values = {"time": state["time"], "step": step, "x": state["x"], "q": state["q"]}
        values.update(paraview_fields(m, state))
        if self.shift is not None:
            body_shift = self.shift[np.repeat(np.arange(m.n_scenes), np.diff(m.scene_body_start))]
            values["centre3"] = values["centre3"] + body_shift
            values["sphere_x"] = values["sphere_x"] + body_shift[m.sphere_body.numpy()]
        remove_at = m.wall_remove_at.numpy() if wall_remove_at is None else np.asarray(wall_remove_at)
        values["wall_active"] = (remove_at > state["time"]).astype(np.uint8)
        net = network or {}
        d = m.dim
        for name in NET_SCALARS:
            values[f"net_{name}"] = float(net.get(name, np.nan))
        for name in NET_TENSORS:
            values[f"net_{name}"] = np.asarray(net.get(name, np.full((d, d), np.nan)), dtype=np.float64)
        names = list(FRAME_FIELDS)
        for name, v in (series or {}).items():
            v = np.asarray(v)
            if name not in self.series:  # datasets are made before the single-writer mode starts
                raise InputError(f"frame series {name!r} was not declared (RunWriter(series=...))")
            values[name] = v
            names.append(name)
        if "fluid" in self.f:
            if fluid is None:
                raise InputError("RunWriter.frame: this model has a fluid; pass fluid=sim.scratch.fluid.fields()")
            g = self.f["fluid"]
            for name in FLUID_FRAMES:
                if name not in g:  # (a file begun before /fluid/solid was written)
                    continue
                v = np.asarray(fluid["blocked" if name == "solid" else name], dtype=np.uint8 if name == "solid" else np.float32)
                v = v.transpose(2, 1, 0, 3) if v.ndim == 4 else v.transpose(2, 1, 0)  # x fastest
                g[name].resize(k + 1, axis=0)
                g[name][k] = v
        for name in names:
            fr[name].resize(k + 1, axis=0)
            fr[name][k] = values[name]
        self.f["progress"][...] = [k + 1, step, state["time"]]
        self.f.flush()
        self.frames = k + 1

    # ------------------------------------------------------------------ the end
    def finish(self, state: dict, stats: dict, results: dict, status: str = "complete", tables: dict | None = None):
        """Close the single-writer file, add the summary, close cleanly; a complete run
        then replaces `path`. tables: group name -> {dataset name -> array}, written beside
        /results (an ensemble's per-replica results)."""
        self.f.close()
        self.f = None
        with h5py.File(self.tmp, "r+") as f:
            f.attrs["status"] = status
            g = f.create_group("final")
            for k in ("x", "q", "v", "w"):
                g[k] = state[k]
            g.attrs["time"] = state["time"]
            s = f.create_group("stats")
            for k, v in stats.items():
                s[k] = v
            r = f.create_group("results")
            for k, v in results.items():
                r.attrs[k] = _attr(v)
            for group, arrays in (tables or {}).items():
                t = f.create_group(group)
                for k, v in arrays.items():
                    t[k] = np.asarray(v)
        from . import xdmf

        if status == "complete":
            os.replace(self.tmp, self.path)
            stale = xdmf.sidecar_path(self.tmp)  # an interrupted chunk's sidecar names a file now gone
            if os.path.exists(stale):
                os.remove(stale)

        self.sidecar = xdmf.write(self.path if status == "complete" else self.tmp)

    def __exit__(self, exc_type, exc, tb):
        if self.f is not None:  # an exception: the partial file stays, valid to its last flush
            try:
                self.f.close()
            finally:
                self.f = None
        return False
