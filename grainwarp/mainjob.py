"""The main job's options turned into its objects (column, solver, simulation) and the
run-control rules it shares with `replicas.py` and the ensemble study: the rest energy,
the end of a phase, the closing of a stopped run. `a` is the namespace of
`collapse.parse`."""

from __future__ import annotations

import json
import os
import sys

import numpy as np

from .checks import InputError
from .guards import kinetic_energy
from .scenes import ColumnSetup
from .simulation import Simulation, SolverSettings


def grain_shapes(a):
    """None for the rod family (ColumnSetup builds it), else the list of shapes."""
    from . import fitting, harmonics, shapes, shapes2d

    if a.shape == "rod":
        return None
    if a.shape == "spheroid":
        return [shapes.spheroid(a.aspect, a.diameter, a.spheres) if a.dim == 3
                else shapes2d.ellipse_2d(a.aspect, a.diameter, a.spheres)]
    rod = shapes.rod(a.aspect, a.diameter, n_spheres=3)
    d_eq = (6 * rod.volume / np.pi) ** (1 / 3)
    grains = harmonics.random_grains(a.sh_set, size=d_eq, seed=a.seed)
    return [fitting.from_mesh(m, n_spheres=a.spheres, n_samples=15000, report=False, name=f"sh{k}")
            for k, m in enumerate(grains.meshes)]


def describe(a):
    if a.shape == "sh":
        return f"spherical-harmonic grains (set of {a.sh_set})"
    kind = "rods" if a.shape == "rod" else ("spheroids" if a.dim == 3 else "ellipses")
    spread = f", sizes {1 - a.size_spread:g} to {1 + a.size_spread:g} x {a.diameter:g} m in {a.size_classes} classes" \
        if a.size_spread > 0 else ""
    return f"{kind} of aspect {a.aspect:g}{spread}"


def column_setup(a, seed=None) -> ColumnSetup:
    """The run's column (seed: a.seed unless given)."""
    return ColumnSetup(n_grains=a.grains, aspect_ratio=a.aspect, diameter=a.diameter, n_spheres=a.spheres,
                       L0=a.L0, width=a.width, mu=a.mu if a.prepare_mu is None else a.prepare_mu, mu_wall=a.mu_wall, mu_r=a.mu_r,
                       mu_r_wall=a.mu_r if a.mu_r_wall is None else a.mu_r_wall, seed=a.seed if seed is None else seed,
                       dim=a.dim, shape=grain_shapes(a), orientation=a.orientation,
                       orientation_a=a.orientation_a or 0.0, orientation_theta=a.orientation_theta or 0.0,
                       size_spread=a.size_spread,
                       size_classes=a.size_classes, floor=a.floor, floor_grain=a.floor_grain,
                       floor_length=a.floor_length, gate=a.gate, rain=a.rain, rain_fraction=a.rain_fraction)


def solver_settings(a) -> SolverSettings:
    return SolverSettings(tol=a.tol, max_iter=a.max_iter, relaxation=a.relaxation, mass_split=not a.no_mass_split,
                          stop=a.stop, method=a.method, reference=a.reference, order=a.order)


def simulation(a, model) -> Simulation:
    return Simulation(model, dt=a.dt, gravity=(0, 0, -9.81) if a.dim == 3 else (0, -9.81), solver=solver_settings(a),
                      law=a.law, restitution=float(a.restitution or 0.0), alert=a.alert)


def free_grains(model, st: dict, scene: int | None = None, r: np.ndarray | None = None,
                sx: np.ndarray | None = None) -> dict:
    """What the main job measures, of the free grains (the glued floor's fixed grains left
    out) of the run or of one scene: sphere positions with heights from the top of the
    glued layer (the mean top of its spheres; 0 on a smooth floor), their radii, the
    grains' long axes and body ids. A lifted gate's spheres are fixed grains too: left out.
    r, sx: every sphere's radius and world position, when the caller has them (one
    transform per frame for all the scenes of an ensemble)."""
    bo = model.scene_bodies(scene) if scene is not None else slice(None)
    sp = model.scene_spheres(scene) if scene is not None else slice(None)
    r = model.sphere_radius.numpy() if r is None else r
    sx = model.sphere_world(st["x"], st["q"]) if sx is None else sx
    sx, rs = sx[sp], r[sp]
    fs, fb = model.sphere_fixed[sp], model.body_fixed[bo]
    names = np.array([t.name for t in model.templates])
    floor = fs & (names[model.body_template[model.sphere_body_host[sp]]] == "floor")  # not a lifted gate's
    base = float(np.mean(sx[floor, -1] + rs[floor])) if floor.any() else 0.0
    x = sx[~fs].copy()
    x[:, -1] -= base
    ids = np.arange(model.n_bodies)[bo][~fb]
    return dict(x=x, r=rs[~fs], axes=model.body_axes(st["q"][ids], ids), bodies=ids, base=base,
                sphere_body=model.sphere_body_host[sp][~fs])


def free_masses(model, bodies=slice(None)) -> np.ndarray:
    """The masses of the free grains among `bodies` (the rest energy counts only them)."""
    return model.body_mass_host[bodies][~model.body_fixed[bodies]]


def packing_fraction(a, model, H0: float, bodies=slice(None)) -> float:
    """A settled column's solid fraction: its grains' volume (2D: area) over L0 x width x
    H0 (2D: L0 x H0); bodies: a scene's."""
    ids = np.arange(model.n_bodies)[bodies]
    ids = ids[~model.body_fixed[ids]]
    solid = float(np.sum(np.array([t.mass / t.density for t in model.templates])[model.body_template[ids]]))
    return solid / (a.L0 * H0 * (a.width if a.dim == 3 else 1.0))


ASPECT_SLACK = 0.1  # a settled column more than this fraction off the --column-aspect asked for is reported


def aspect_note(a, H0: float, packing: float) -> str:
    """'' or, when --column-aspect was asked for and the settled column stands more than
    ASPECT_SLACK off it, one line saying so, with the packing fraction to give as --packing
    for the count to come out right (narrow channels, whose walls loosen the packing, and
    loose preparations settle taller than the assumed --packing makes them)."""
    if a.column_aspect is None:
        return ""
    got = H0 / a.L0
    if abs(got / a.column_aspect - 1.0) <= ASPECT_SLACK:
        return ""
    return (f"the settled column stands at H0/L0 = {got:.3g}, not the {a.column_aspect:g} asked for: it packed at "
            f"{packing:.3g} where --packing assumed {a.packing:g}; --packing {packing:.3g} counts about the grains "
            f"of H0/L0 = {a.column_aspect:g} in this channel and preparation")


def open_gate(a, sim, walls: dict) -> dict:
    """Open a column's gate now: remove its plane (--gate instant), or start lifting its
    plate at --gate-speed; returns the lift's record for `lift_step` (when the plate's
    lowest point will have passed the highest grain: it stops there). The settled
    column's contacts size the contact buffers (`Simulation.fit_capacity`). A column
    prepared at its own friction (--prepare-mu) runs at --mu from here on."""
    sim.fit_capacity()
    if a.prepare_mu is not None and a.prepare_mu != a.mu:
        sim.set_friction(a.mu)
    if a.gate == "instant":
        sim.remove_wall(walls["gate"])
        return {}
    m = sim.model
    ids = sim.current_index(walls["gate_bodies"])  # (re-sorted runs: `Simulation.reorder`)
    st = sim.state.numpy()
    top = float(np.max(m.sphere_world(st["x"], st["q"])[~m.sphere_fixed, -1]))
    bottom = float(np.min(st["x"][ids, -1])) - m.r_max
    v = np.array(st["v"])
    v[ids] = 0.0
    v[ids, -1] = a.gate_speed
    sim.state.set_velocities(m, v=v)
    return dict(lift_until=sim.time + (top + 2.0 * m.r_max - bottom) / a.gate_speed)


def lift_step(a, sim, walls: dict, lift: dict):
    """Stop a lifting gate once it has cleared the column (its velocity to zero)."""
    if a.gate != "lift" or not lift or lift.get("stopped") or sim.time < lift["lift_until"]:
        return
    ids = sim.current_index(walls["gate_bodies"])
    v = sim.state.body_v.numpy()
    v[ids] = 0.0
    sim.state.set_velocities(sim.model, v=v)
    lift["stopped"] = True


def rest_energy(rest: float, masses, diameter: float) -> float:
    """The kinetic energy below which a column is at rest: mean kinetic energy per grain
    below rest x m g d (m the mean grain mass, d the grain diameter)."""
    return rest * len(masses) * float(np.mean(masses)) * 9.81 * diameter


LONE_SHARE = 0.01  # at most this share of a run's free grains may move alone when it is at rest


def lone_grains(sim) -> np.ndarray:
    """(n_bodies,) bool, in the simulation's numbering: the free grains with no contact
    (of the last step's list, force-bearing or not) with another free grain: alone on a
    wall, the floor, a glued floor's grains or in the air (`kernels.network.grain_neighbours`)."""
    import warp as wp

    from .kernels import network as kn

    m, c = sim.model, sim.contacts
    with wp.ScopedDevice(m.device):
        n = wp.zeros(m.n_bodies, dtype=int)
        wp.launch(kn.grain_neighbours, m.n_bodies, [m.body_inv_mass, c.body_start, c.body_count, c.body_list,
                                                    c.body_a, c.body_b, n])
        return (n.numpy() == 0) & ~m.body_fixed


def rest_test(sim, rest: float, diameter: float, kinetic: float, threshold: float,
              bodies=slice(None), st: dict | None = None, lone: np.ndarray | None = None) -> dict:
    """The kinetic energy and threshold the rest test compares (`phase_end`), of the free
    grains of `bodies` (a scene's; all) in the simulation's numbering.

    A lone grain (`lone_grains`) moves when its kinetic energy is above rest x its mass x g
    x diameter, the test's mean per grain. A rod rolling alone on a frictional floor keeps
    rolling without rolling resistance, so a few of them would keep a large run from ever
    coming to rest while every grain that touches another has stopped. Where at most
    LONE_SHARE of the free grains move alone, they are left out: the test compares the
    others' kinetic energy with the threshold of their number. Else (more alone: a rain, a
    flight) and where none moves alone, it compares kinetic and threshold, the whole
    run's. st, lone: the state snapshot and `lone_grains`, where the caller has them.
    {kinetic, threshold, lone_moving (grains), lone_fastest (m/s), left_out (bool), moving
    (their ids, the simulation's numbering)}."""
    from .guards import body_kinetic_energies, kinetic_energy

    m = sim.model
    rows = np.arange(m.n_bodies)[bodies]
    rows = rows[~m.body_fixed[rows]]
    out = dict(kinetic=kinetic, threshold=threshold, lone_moving=0, lone_fastest=0.0, left_out=False,
               moving=np.zeros(0, dtype=np.int64))
    lone = rows[(lone_grains(sim) if lone is None else lone)[rows]]
    if len(lone) == 0:
        return out
    st = sim.state.numpy() if st is None else st
    e = body_kinetic_energies(m, st, lone)
    moving = lone[e > rest * m.body_mass_host[lone] * 9.81 * diameter]
    if len(moving) == 0:
        return out
    out.update(lone_moving=int(len(moving)), moving=moving,
               lone_fastest=float(np.sqrt(np.sum(st["v"][moving].astype(np.float64) ** 2, axis=1)).max()))
    if len(moving) <= LONE_SHARE * len(rows):
        keep = np.setdiff1d(rows, moving)
        out.update(kinetic=kinetic_energy(m, st, keep), threshold=rest_energy(rest, m.body_mass_host[keep], diameter),
                   left_out=True)
    return out


REST_QUANTILE = 99.0  # percent of the free grains that must be slower than the rest speed


def deposit_rest(model, st: dict, g: dict, front: float, rest: float, diameter: float,
                 rest_speed: float = float("inf"), beyond: np.ndarray | None = None,
                 alone: np.ndarray | None = None) -> dict:
    """The rest test applied to the connected deposit alone: the free grains of g (`free_grains`)
    none of whose spheres starts beyond front (`analysis.deposit_extent`), with the rest
    energy of their number (`rest_energy`) and, where rest_speed is finite, 99 % of them
    slower than it. Grains that rolled away from the deposit keep a dry run without rolling
    resistance from ever coming to rest as a whole, while the deposit, and every measure
    taken of it, has stopped. beyond: the spheres past the front (`deposit_extent`'s, whose
    front in a wide channel is each strip's); default those past front. alone: bodies of
    model's numbering left out too, the lone movers `rest_test` left out of the whole run's
    test (so that a run at rest as a whole has its deposit at rest); not counted as detached.
    {at_rest, detached (grains), kinetic (the deposit's, J)}."""
    off = np.unique(g["sphere_body"][g["x"][:, 0] - g["r"] > front if beyond is None else beyond])
    detached = len(off)
    if alone is not None and len(alone):
        off = np.union1d(off, alone)
    dep = np.setdiff1d(g["bodies"], off)
    if len(dep) == 0:
        return dict(at_rest=False, detached=int(detached), kinetic=0.0)
    kinetic = kinetic_energy(model, st, dep)
    ok = kinetic < rest_energy(rest, model.body_mass_host[dep], diameter)
    if np.isfinite(rest_speed):
        ok = ok and float(np.percentile(np.linalg.norm(st["v"][dep].astype(np.float64), axis=1), REST_QUANTILE)) < rest_speed
    return dict(at_rest=bool(ok), detached=int(detached), kinetic=kinetic)


def phase_end(elapsed: float, kinetic: float, rest: float, t_max: float, dt: float, speed: float = 0.0,
              rest_speed: float = float("inf")) -> tuple:
    """(at rest, phase over): at rest once 0.1 s have passed with the kinetic energy below
    rest and speed (the 99th percentile of the grains' speeds) below rest_speed (an immersed column's:
    `collapse.rest_speed`; inf: no speed test); over at rest or at the phase's time limit
    t_max."""
    at_rest = elapsed >= 0.1 and kinetic < rest and speed < rest_speed
    return at_rest, at_rest or elapsed >= t_max - 0.5 * dt


def close_stopped(sim, out, e, stop, hint: str, **record) -> dict:
    """A run stopped by a signal (KeyboardInterrupt) or failed (FloatingPointError e):
    close its output with what it has (status, steps, time, frames, error, record), say so
    in one line with the hint, and return {status, exit_code}."""
    failed = isinstance(e, FloatingPointError)
    status = "failed" if failed else "interrupted"
    with stop.critical():
        st = sim.state_in_build_order()
        out.finish(st, sim.stats.arrays(), dict(status=status, **record, steps=sim.steps_done, time=st["time"],
                   frames=out.frames, error=str(e) if failed else ""), status=status)
    why = f"failed ({e})" if failed else f"stopped by {stop.name}"
    print(f"grainwarp collapse: {why} at t = {st['time']:.4f} s ({sim.steps_done} steps, {out.frames} frames "
          f"in {out.tmp}); {hint}", file=sys.stderr)
    return {"status": status, "exit_code": 1 if failed else stop.exit_code}


# ---------------------------------------------------------------------- checkpoints
def checkpoint_path(out: str) -> str:
    return os.path.splitext(out)[0] + ".ckpt.h5"


# the options a resumed run must share with the one it continues; the time step and the
# solver's may change (after a failure, say: the run goes on from its last checkpoint with
# the new ones, so it is no longer the same bits as an uninterrupted run)
RUN_KEYS_FREE = ("out", "quiet", "device", "resume", "overwrite", "checkpoint_every", "no_network")
# options added later whose earlier behaviour is not the option's default (packing: its
# dimension's default); any other option missing from a checkpoint's arguments was added
# after it was written, and the run behaved as the option's default does
DEFAULTS = {"mu_r": 0.0, "mu_r_wall": None, "column_aspect": None, "packing": None, "orientation": None,
            "reference": "gravity", "size_spread": 0.0, "size_classes": 8, "replicas": 1, "law": "quasi_inelastic",
            "restitution": None, "floor": "smooth", "floor_grain": None, "floor_length": None, "gate": "instant",
            "gate_speed": None, "orientation_a": None, "orientation_theta": None, "reorder_every": 0,
            "prepare_mu": None, "fluid_every": 1, "fluid_coupling": "set_i",
            "fluid_walls": "off", "column_from": None, "alert": None,
            "rain": "lattice", "rain_fraction": 0.25}
RUN_KEYS_CHANGEABLE = ("dt", "alert", "tol", "stop", "method", "order", "max_iter", "relaxation", "no_mass_split",
                       "reference")


def resume(a, ckpt, defaults: dict):
    """(simulation, run record) from the checkpoint of an earlier run with the same options
    (the main job's or its replicas'); the checkpoint's own data is `sim.checkpoint_extra`.
    defaults: each option's default (`collapse.option_defaults`), which an option missing
    from an older checkpoint stands for."""
    from .checkpoint import CheckpointError

    if not os.path.exists(ckpt):
        raise InputError(f"--resume: no checkpoint {ckpt!r} beside --out {a.out!r} (nothing to resume)")
    try:
        sim = Simulation.load_checkpoint(ckpt, device=a.device)
    except CheckpointError as e:
        raise InputError(f"--resume: {e}") from None
    extra = sim.checkpoint_extra
    stored = json.loads(extra["args"])
    missing = {k for k in vars(a) if k not in stored}  # options added since the checkpoint was written
    stored.update({k: DEFAULTS.get(k, defaults.get(k)) for k in missing})
    for k, v in vars(a).items():
        old = stored[k]
        if k == "packing" and old is None:
            old = 0.58 if stored.get("dim", 3) == 3 else 0.80
        if k == "rest_speed" and k in missing:  # written before the option: it takes the option as given
            old = v
        if k not in RUN_KEYS_FREE + RUN_KEYS_CHANGEABLE and old != v:
            raise InputError(f"--resume: --{k.replace('_', '-')} is {v!r} here but {stored.get(k)!r} in the run "
                             f"being resumed (give the same options; only {', '.join(RUN_KEYS_CHANGEABLE)} may change)")
    changed = {k: (stored[k], getattr(a, k)) for k in RUN_KEYS_CHANGEABLE if stored[k] != getattr(a, k)}
    if changed:
        solver = solver_settings(a)
        extra = sim.checkpoint_extra
        sim = sim.fork(history=True, dt=a.dt, solver=solver, alert=a.alert)
        sim.checkpoint_extra = extra
        print("grainwarp collapse: resuming with " + ", ".join(f"--{k.replace('_', '-')} {new} (was {old})"
              for k, (old, new) in changed.items()), file=sys.stderr)
    run = json.loads(extra["run"])
    if "settled" in extra:
        run["settled_state"] = {k: (v if k != "time" else float(v)) for k, v in extra["settled"].items()}
    return sim, run


def save_checkpoint(sim, path, a, run):
    extra = {"args": json.dumps(vars(a)), "run": json.dumps({k: v for k, v in run.items() if k != "settled_state"})}
    if run.get("settled_state") is not None:
        extra["settled"] = {k: np.asarray(v) for k, v in run["settled_state"].items()}
    sim.save_checkpoint(path, extra=extra)
