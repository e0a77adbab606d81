"""A prepared column read back from an earlier run (`grainwarp collapse --column-from`).

Granular observables move between preparations more than between most settings: two
columns rained with different seeds, or settled in air and in a liquid, differ in packing
and in order before the gate opens. To compare collapse settings (friction, rolling
resistance, the medium, the solver, the time step) on one packing, a run can start from
the settled column of another: its grains' positions and orientations at the gate's
opening, placed at rest. The earlier run's file must be a finished `grainwarp collapse`
output (settle-only or whole) of the same grains: the options must build the same
templates, spheres, masses and walls, which the grain and column options of the run that
wrote it do (and its seed, where the seed draws the grains: size classes, harmonic sets). Only the settled column is read; nothing of the earlier run's collapse.
"""

from __future__ import annotations

import numpy as np

from .checks import InputError
from .runfile import open_existing

# the model arrays a prepared column's file must share with the run that reads it
MATCH = ("template", "sphere_radius", "sphere_offset", "body_mass", "body_fixed", "wall_kind", "wall_offset")


def _open_finished(path: str):
    """The file of a finished `grainwarp collapse` run, open for reading; else InputError."""
    f = open_existing(path, InputError, "--column-from:")
    status = f["results"].attrs.get("status", "no results") if "results" in f else "no results"
    if status != "complete":
        f.close()
        raise InputError(f"--column-from: {path!r} is not a finished grainwarp collapse run (status: {status})")
    return f


def check_finished(path: str):
    """Refuse, before any work, a path that is not a finished run's file (`read` reads it)."""
    _open_finished(path).close()


def read(path: str) -> dict:
    """The settled column of a finished run's HDF5 file: body positions x (n, dim) and
    orientations q (float32, build numbering) of its frame at the gate's opening (the
    first frame at or after its settle time), the model arrays of `MATCH`, and what the
    run measured of the column's settling (its time, at rest or not, sweeps and residual)."""
    with _open_finished(path) as f:
        res = dict(f["results"].attrs)
        t = f["frames/time"][()]
        t_gate = float(res["settle_time"])
        at = np.flatnonzero(t >= t_gate - 1e-6)
        k = int(at[0]) if len(at) else len(t) - 1
        col = dict(x=f["frames/x"][k], q=f["frames/q"][k],
                   model={m: f[f"model/{m}"][()] for m in MATCH if f"model/{m}" in f})
    rest = res.get("settled_at_rest")
    col.update(path=path, settle_time=t_gate, settled_at_rest=None if rest is None else bool(rest),
               settled_iterations_mean=float(res["settled_iterations_mean"]),
               settled_residual_max=float(res["settled_residual_max"]))
    return col


def model_arrays(model) -> dict:
    """The `MATCH` arrays of a built model (build numbering), as the run file writes them."""
    return dict(template=np.asarray(model.body_template).astype(np.int32), sphere_radius=model.sphere_radius.numpy(),
                sphere_offset=model.sphere_offset.numpy(),
                body_mass=np.asarray(model.body_mass_host), body_fixed=np.asarray(model.body_fixed).astype(np.uint8),
                wall_kind=model.wall_kind.numpy().astype(np.int32), wall_offset=model.wall_offset.numpy())


def check_same(col: dict, model):
    """Refuse a prepared column whose grains or walls are not the ones these options build."""
    mine = model_arrays(model)
    for k, theirs in col["model"].items():
        ours = mine[k]
        same = ours.shape == theirs.shape and (np.array_equal(ours, theirs) if ours.dtype.kind in "iub"
                                               else np.allclose(ours, theirs, rtol=1e-6, atol=0.0))
        if not same:
            what = (f"{len(theirs)} against {len(ours)}" if ours.shape != theirs.shape else "other values")
            raise InputError(f"--column-from: {col['path']!r} holds another column than these options build "
                             f"(model/{k}: {what}); give the grain and column options of the run that wrote it")


def place(sim, col: dict):
    """Put the prepared column (build numbering) into a freshly built simulation: positions
    and orientations, every velocity and angular momentum zero (the column at rest)."""
    st = sim.state
    n = sim.model.n_bodies
    now = sim.current_index(np.arange(n))  # the build numbering's rows in the simulation's
    x, q = np.empty_like(col["x"]), np.empty_like(col["q"])
    x[now], q[now] = col["x"], col["q"]
    st.body_x.assign(x.astype(np.float32))
    st.body_q.assign(q.astype(np.float32))
    w = np.zeros((n, 3) if x.shape[1] == 3 else (n,))
    st.set_velocities(sim.model, v=np.zeros_like(x, dtype=np.float32), w=w)
