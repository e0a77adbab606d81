"""Checkpoints: everything the next step of a Simulation needs, in one HDF5 file.

    sim.save_checkpoint("run.ckpt.h5", extra={"phase": "collapse"})
    sim = Simulation.load_checkpoint("run.ckpt.h5", device="cuda:0")

Layout (format "grainwarp checkpoint", version 1):

    /            attrs: format, version, dim, n_bodies, n_spheres, checksum (SHA-256 of every
                 dataset's bytes, in name order), settings (JSON: dt, gravity, law,
                 restitution, alert, overlap_recovery (absent: 0), solver, t0, per_color,
                 cell_order, use_graph),
                 run (JSON: energy-check and warning state)
    /model/...   every device array of the Model (float32/int32 bits), templates, walls
    /state/...   body_x, body_q, body_v, body_w, body_L, time, body_id (the numbering of a
                 re-sorted run, `Simulation.reorder`: /model holds the renumbered model;
                 absent from older files: the identity)
    /warm/...    the warm start: prev_sphere_start, prev_sphere_count, prev_partner,
                 prev_P_world (capacity entries), attrs capacity
    /clock       step_counter (1,), wall_remove_at (n_walls,)
    /stats       int (steps, columns), float (steps, columns): the per-step statistics
                 (an ensemble: (steps, scenes, columns); /model holds its scene bounds)
    /extra/...   the caller's own data (arrays as datasets, the rest as JSON)
    /fluid/...   an immersed run: its Fluid (attrs spec, JSON), the fields vel, p, phi, eps,
                 eps_prev, the exchange buffer and its sum, the inflow velocities (attrs
                 first: no fluid step yet); /model/body_inv_mass holds the grains' own
                 1 / m (the run's model holds the step's mobility 1 / (m + dt B))

The engine draws no random numbers while stepping (the random packing is made before the
first step), so there is no generator state to keep. A run of 2N steps and a run of N
steps, checkpoint, a fresh process, N more steps give the same bits on one device
(tests/test_checkpoint.py); the arrays are stored bit for bit, so a checkpoint written on
one device loads on any other. The file is written under a temporary name, flushed to
disk and renamed: a crash while saving leaves the previous checkpoint intact.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os

import h5py
import numpy as np
import warp as wp

from .runfile import open_existing

FORMAT = "grainwarp checkpoint"
VERSION = 1

# Model arrays and their element types: "vec" is vec3 (2D: vec2), "ivec" vec3 (2D: float)
MODEL_ARRAYS = {
    "body_inv_mass": "float", "body_inertia": "ivec", "body_inv_inertia": "ivec", "body_sphere_start": "int",
    "body_sphere_count": "int", "sphere_body": "int", "sphere_offset": "vec", "sphere_radius": "float",
    "wall_kind": "int", "wall_normal": "vec", "wall_offset": "float", "wall_lo": "vec", "wall_hi": "vec",
    "wall_mu": "float", "wall_remove_at": "float", "wall_mu_r": "float",
}
OPTIONAL = {"wall_mu_r", "prev_M_world"}  # absent from files written before rolling resistance: zeros
MODEL_HOST = ("body_template", "body_mass_host", "x0", "q0", "v0", "w0")
SCENE_HOST = ("scene_body_start", "scene_wall_start")  # absent from files written before ensembles: one scene
FLUID_SPEC = ("density", "viscosity", "spacing", "lo", "hi", "sides", "inflow", "drag", "every", "tol", "max_iter",
              "coupling", "walls", "solver")
STATE_FIELDS = ("body_x", "body_q", "body_v", "body_w", "body_L", "time")
WARM_FIELDS = ("prev_sphere_start", "prev_sphere_count", "prev_partner", "prev_P_world", "prev_M_world")


class CheckpointError(ValueError):
    """A file that is not a complete grainwarp checkpoint, or one for another model."""


def _dtype(kind: str, dim: int):
    return {"float": float, "int": int, "vec": wp.vec3 if dim == 3 else wp.vec2,
            "ivec": wp.vec3 if dim == 3 else float}[kind]


def _jsonable(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating, float)):
        return float(v) if np.isfinite(v) else str(float(v))
    return v


def _from_json_float(v):
    return float(v) if isinstance(v, str) else v


# ---------------------------------------------------------------------- model
def write_model(g: h5py.Group, model):
    g.attrs.update(dim=model.dim, n_bodies=model.n_bodies, n_spheres=model.n_spheres, n_walls=model.n_walls,
                   mu=model.mu, mu_r=model.mu_r, r_max=model.r_max, r_min=model.r_min)
    for name in MODEL_ARRAYS:
        g[name] = getattr(model, name).numpy()
    for name in MODEL_HOST + SCENE_HOST:
        g[name] = np.asarray(getattr(model, name))
    walls = [{k: _jsonable(int(v) if k == "kind" else v) for k, v in w.items()} for w in model.wall_host]
    g.attrs["walls"] = json.dumps(walls)
    t = g.create_group("templates")
    for k, tm in enumerate(model.templates):
        tg = t.create_group(f"{k:05d}")
        for f in dataclasses.fields(tm):
            v = getattr(tm, f.name)
            if isinstance(v, np.ndarray):
                tg[f.name] = v
            else:
                tg.attrs[f.name] = v


def read_model(g: h5py.Group, device):
    from .model import Model, Template

    dim = int(g.attrs["dim"])
    templates = []
    for key in sorted(g["templates"]):
        tg = g["templates"][key]
        kw = {f.name: (tg[f.name][()] if f.name in tg else tg.attrs[f.name]) for f in dataclasses.fields(Template)}
        kw = {k: (str(v) if isinstance(v, (str, bytes, np.str_)) else v) for k, v in kw.items()}
        templates.append(Template(**kw))
    walls = json.loads(g.attrs["walls"])
    for w in walls:
        for k, v in w.items():
            if isinstance(v, list):
                w[k] = np.asarray(v, dtype=np.float64)
            elif k in ("remove_at", "offset", "mu", "mu_r"):
                w[k] = float(_from_json_float(v))
    device = wp.get_device(device)
    fluid = None
    if "fluid" in g.file and g.name == "/model":
        from .fluid import Fluid

        spec = json.loads(g.file["fluid"].attrs["spec"])
        spec.setdefault("coupling", "set_i")  # files written before the mixture coupling ran set I
        spec.setdefault("walls", False)  # files from before walls were fluid boundaries: they were not
        fluid = Fluid(**spec).check()
    with wp.ScopedDevice(device):
        n_walls = int(g.attrs["n_walls"])
        arrays = {name: wp.array(g[name][()] if name in g else np.zeros(n_walls, np.float32), dtype=_dtype(kind, dim))
                  for name, kind in MODEL_ARRAYS.items()}
    return Model(device=device, dim=dim, n_bodies=int(g.attrs["n_bodies"]), n_spheres=int(g.attrs["n_spheres"]),
                 n_walls=int(g.attrs["n_walls"]), mu=float(g.attrs["mu"]),
                 mu_r=float(g.attrs.get("mu_r", 0.0)), templates=templates,
                 r_max=float(g.attrs["r_max"]), r_min=float(g.attrs["r_min"]), wall_host=walls,
                 **arrays, **{name: g[name][()] for name in MODEL_HOST},
                 **{name: g[name][()] for name in SCENE_HOST if name in g}, fluid=fluid)


def same_model(g: h5py.Group, model) -> str | None:
    """None when the stored model is the given one (every array equal, bit for bit), else
    the first difference."""
    if int(g.attrs["dim"]) != model.dim:
        return f"dim {int(g.attrs['dim'])} != {model.dim}"
    if float(g.attrs.get("mu_r", 0.0)) != model.mu_r:
        return f"mu_r {float(g.attrs.get('mu_r', 0.0))} != {model.mu_r}"
    n = len(g["scene_body_start"]) - 1 if "scene_body_start" in g else 1
    if n != model.n_scenes:
        return f"scenes {n} != {model.n_scenes}"
    if n > 1:
        for name in SCENE_HOST:
            if not np.array_equal(g[name][()], getattr(model, name)):
                return f"{name} differs"
    for name in tuple(MODEL_ARRAYS) + ("body_mass_host",):
        a = getattr(model, name)
        a = a.numpy() if isinstance(a, wp.array) else np.asarray(a)
        b = g[name][()] if name in g or name not in OPTIONAL else np.zeros_like(a)
        if a.shape != b.shape or not np.array_equal(a, b):
            return f"{name} differs"
    return None


# ---------------------------------------------------------------------- files
def _checksum(f: h5py.File) -> str:
    h = hashlib.sha256()

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset):
            h.update(name.encode())
            h.update(np.ascontiguousarray(obj[()]).tobytes())

    f.visititems(visit)
    return h.hexdigest()


def _write_extra(g: h5py.Group, extra: dict):
    plain = {}
    for k, v in extra.items():
        if isinstance(v, np.ndarray):
            g[k] = v
        elif isinstance(v, dict) and any(isinstance(x, np.ndarray) for x in v.values()):
            _write_extra(g.create_group(k), v)
        else:
            plain[k] = v
    g.attrs["json"] = json.dumps(plain, default=_jsonable)


def _read_extra(g: h5py.Group) -> dict:
    out = json.loads(g.attrs.get("json", "{}"))
    for k, v in g.items():
        out[k] = _read_extra(v) if isinstance(v, h5py.Group) else v[()]
    return out


def save(sim, path: str, extra: dict | None = None):
    """Write sim's checkpoint to path (atomically: a temporary file, fsync, rename)."""
    st = sim.settings
    path = os.fspath(path)
    tmp = f"{path}.tmp"
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)
    wp.synchronize_device(sim.device)
    with h5py.File(tmp, "w") as f:
        f.attrs.update(format=FORMAT, version=VERSION, dim=sim.model.dim, n_bodies=sim.model.n_bodies,
                       n_spheres=sim.model.n_spheres)
        settings = dict(dt=st.dt, gravity=[float(x) for x in st.gravity], law=sim.law_name,
                        restitution=st.restitution, alert=st.alert, overlap_recovery=st.overlap_recovery,
                        solver=dataclasses.asdict(st.solver), t0=st.t0,
                        per_color=st.per_color, cell_order=st.cell_order, use_graph=sim.use_graph)
        f.attrs["settings"] = json.dumps(settings)
        f.attrs["run"] = json.dumps(sim.warning_state(), default=_jsonable)
        fr = sim.scratch.fluid
        model = sim.model
        if fr is not None:  # the grains' own inverse masses, and the fluid's declaration
            model = dataclasses.replace(sim.model, body_inv_mass=fr.inv_mass0)
        write_model(f.create_group("model"), model)
        if fr is not None:
            g = f.create_group("fluid")
            spec = {k: getattr(fr.spec, k) for k in FLUID_SPEC}
            g.attrs["spec"] = json.dumps(spec, default=_jsonable)
            g.attrs["first"] = int(fr._first)
            for name in fr.FIELDS + ("inflow",):
                g[name] = getattr(fr, name).numpy()
        s = f.create_group("state")
        for name in STATE_FIELDS:
            s[name] = getattr(sim.state, name).numpy()
        s["body_id"] = sim.body_id
        w = f.create_group("warm")
        w.attrs["capacity"] = sim.contacts.capacity
        for name in WARM_FIELDS:
            w[name] = getattr(sim.contacts, name).numpy()
        c = f.create_group("clock")
        c["step_counter"] = sim.scratch.step_counter.numpy()
        c["wall_remove_at"] = sim.scratch.wall_remove_at.numpy()
        si, sf = sim.stats.raw()
        g = f.create_group("stats")
        g["int"] = si
        g["float"] = sf
        _write_extra(f.create_group("extra"), extra or {})
        f.attrs["checksum"] = _checksum(f)
        f.flush()
    with open(tmp, "rb+") as fh:
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _open(path: str) -> h5py.File:
    path = os.fspath(path)
    f = open_existing(path, CheckpointError, "checkpoint")
    try:
        if f.attrs.get("format") != FORMAT:
            raise CheckpointError(f"{path!r} is not a grainwarp checkpoint (format attribute "
                                  f"{f.attrs.get('format')!r}, top-level entries {sorted(f)[:6]})")
        if int(f.attrs.get("version", -1)) != VERSION:
            raise CheckpointError(f"checkpoint {path!r} has version {f.attrs.get('version')}; this grainwarp "
                                  f"reads version {VERSION}")
        try:
            ok = f.attrs.get("checksum") == _checksum(f)
        except (OSError, KeyError, RuntimeError) as e:
            raise CheckpointError(f"checkpoint {path!r} is damaged: {e}") from None
        if not ok:
            raise CheckpointError(f"checkpoint {path!r} is damaged: its data do not match its checksum")
    except BaseException:
        f.close()
        raise
    return f


def read_extra(path: str) -> dict:
    """The caller's data stored with the checkpoint (save(..., extra=))."""
    with _open(path) as f:
        return _read_extra(f["extra"])


def load(simulation_class, path: str, device=None, model=None):
    """A Simulation (of `simulation_class`) that goes on where the checkpoint's left off,
    on `device` (default: the model's device when a model is given, else the current Warp
    device). `model`: reuse a Model already built (it must be the checkpoint's, bit for
    bit); by default the model is rebuilt from the file."""
    from .stages import SolverSettings

    with _open(path) as f:
        body_id = f["state"]["body_id"][()] if "body_id" in f["state"] else None
        if model is not None and body_id is not None and not np.array_equal(body_id, np.arange(body_id.shape[0])):
            if body_id.shape[0] != model.n_bodies:
                raise CheckpointError(f"checkpoint {path!r} is for another model: n_bodies {body_id.shape[0]} "
                                      f"!= {model.n_bodies}")
            model = model.permuted(body_id)  # a re-sorted run stores its renumbered model
        if model is not None:
            diff = same_model(f["model"], model)
            if diff:
                raise CheckpointError(f"checkpoint {path!r} is for another model: {diff}")
            if device is not None and wp.get_device(device) != model.device:
                raise CheckpointError(f"model is on {model.device}, device={device!r} asks for another one")
        else:
            model = read_model(f["model"], device if device is not None else wp.get_device())
        s = json.loads(f.attrs["settings"])
        sim = simulation_class(model, dt=s["dt"], gravity=s["gravity"], law=s["law"], restitution=s["restitution"],
                         alert=s["alert"], solver=SolverSettings(**s["solver"]), capacity=int(f["warm"].attrs["capacity"]),
                         use_graph=s["use_graph"], overlap_recovery=s.get("overlap_recovery", 0.0))
        sim.settings.t0 = s["t0"]
        sim.settings.per_color = s["per_color"]
        sim.settings.cell_order = s["cell_order"]
        for name in STATE_FIELDS:
            getattr(sim.state, name).assign(f["state"][name][()])
        for name in WARM_FIELDS:
            if name in f["warm"] or name not in OPTIONAL:
                getattr(sim.contacts, name).assign(f["warm"][name][()])
        sim.scratch.step_counter.assign(f["clock"]["step_counter"][()])
        sim.scratch.wall_remove_at.assign(f["clock"]["wall_remove_at"][()])
        sim.stats.set_raw(f["stats"]["int"][()], f["stats"]["float"][()])
        sim.set_warning_state(json.loads(f.attrs["run"]))
        sim.checkpoint_extra = _read_extra(f["extra"])
        if "fluid" in f:
            fr = sim.scratch.fluid
            if fr is None:
                raise CheckpointError(f"checkpoint {path!r} holds a fluid, the model given has none")
            for name in fr.FIELDS + ("inflow",):
                getattr(fr, name).assign(f["fluid"][name][()])
            fr._first = bool(f["fluid"].attrs["first"])
        if body_id is not None:
            sim.body_id = body_id.astype(np.int64)
    return sim
