"""Ensemble of column collapses: n columns of other seeds in one model, stepped together.

    grainwarp study ensemble [--replicas 16] [--seed0 0] [--grains 300] [--aspect 3]
                             [--spheres 3] [--dim 3] [--mu-r 0] [--device cpu]
                             [--check-alone 0] [--out results/ensemble.json]

Each scene is the main job's column (`grainwarp collapse`, the same options and solver
defaults) with seed seed0 + k. Every scene settles, has its own gate opened when it is at
rest or at --settle-max, and runs until it is at rest again or --run-max after its gate
opened: the main job's test (`mainjob.phase_end`, `mainjob.rest_energy`), taken every
--chunk seconds as the main job takes it every frame. Per scene: the runout
(L_inf - L0) / L0, H_inf / L0, H0 / L0, the settling and run times, the sweeps per step, the
deposit's coordination, fabric anisotropy, sliding fraction, nematic order and P(theta)
fit (`analysis.device_network_measures`);
over the scenes: mean, standard deviation and the standard error of the mean. Also the
throughput (steps/s, grain-steps/s) and the memory the run holds.

--check-alone K runs scene K again alone, the same way, and reports whether its final
state is bit-identical to the ensemble's scene K (it is: docs/method.md, "Ensembles").
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from .. import analysis
from ..checks import Parser, cli_device, cli_int, cli_int_list, cli_real
from ..ensemble import spread
from ..mainjob import phase_end, rest_energy
from ..scenes import ColumnSetup, column_ensemble
from ..simulation import Simulation, SolverSettings


# the deposit's network and orientation measures kept per scene (analysis.device_network_measures)
NETWORK = ("z", "z_no_rattlers", "fabric_anisotropy", "sliding_fraction", "nematic_S", "orientation_a",
           "orientation_theta_star")


def parse(argv=None):
    p = Parser(prog="grainwarp study ensemble", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--replicas", type=cli_int(1, 100000), default=16, help="columns (scenes) in the ensemble")
    p.add_argument("--seed0", type=cli_int(0, 2**31), default=0, help="scene k has seed seed0 + k")
    p.add_argument("--dim", type=int, default=3, choices=(2, 3))
    p.add_argument("--grains", type=cli_int(1, 10**8), default=300, help="grains per column")
    p.add_argument("--aspect", type=cli_real(1.0, 100.0), default=3.0, help="rod aspect ratio (1 with --spheres 1: spheres)")
    p.add_argument("--spheres", type=cli_int(1, 200), default=3, help="spheres (2D: disks) per grain")
    p.add_argument("--orientation", choices=("lying", "flow", "across", "standing", "isotropic"), default=None,
                   help="how rods rain (grainwarp collapse --orientation)")
    p.add_argument("--diameter", type=cli_real(0.0, lo_open=True), default=0.005, help="grain diameter, m")
    p.add_argument("--L0", type=cli_real(0.0, lo_open=True), default=None, help="column length, m (default 0.05; 2D 0.12)")
    p.add_argument("--width", type=cli_real(0.0, lo_open=True), default=0.032, help="channel width, m (3D)")
    p.add_argument("--mu", type=cli_real(0.0, 10.0), default=0.4)
    p.add_argument("--mu-wall", type=cli_real(0.0, 10.0), default=0.4)
    p.add_argument("--mu-r", type=cli_real(0.0, 10.0), default=0.0, help="grain-grain rolling resistance")
    p.add_argument("--mu-r-wall", type=cli_real(0.0, 10.0), default=None, help="grain-wall (default: --mu-r)")
    p.add_argument("--dt", type=cli_real(0.0, lo_open=True), default=2e-4)
    p.add_argument("--tol", type=cli_real(0.0), default=1e-3)
    p.add_argument("--stop", choices=("change", "law"), default="change")
    p.add_argument("--method", choices=("jacobi", "nesterov"), default="jacobi")
    p.add_argument("--reference", choices=("gravity", "flow"), default="gravity", help="SolverSettings.reference")
    p.add_argument("--max-iter", type=cli_int(1, 10**7), default=100)
    p.add_argument("--settle-max", type=cli_real(0.0, lo_open=True), default=0.8, help="longest settling time, s")
    p.add_argument("--run-max", type=cli_real(0.0, lo_open=True), default=1.2, help="longest run after a gate opens, s")
    p.add_argument("--rest", type=cli_real(0.0), default=1e-4, help="rest: mean kinetic energy per grain below rest m g d")
    p.add_argument("--chunk", type=cli_real(0.0, lo_open=True), default=0.02, help="simulated seconds between rest tests")
    p.add_argument("--check-alone", type=cli_int_list(0), default=[], help="scenes to run again alone and compare, e.g. 0,5")
    p.add_argument("--device", type=cli_device, default="cpu")
    p.add_argument("--out", default="results/ensemble.json")
    p.add_argument("--quiet", action="store_true")
    a = p.parse_args(argv)
    if a.L0 is None:
        a.L0 = 0.05 if a.dim == 3 else 0.12
    bad = [k for k in a.check_alone if k >= a.replicas]
    if bad:
        p.error(f"argument --check-alone: scene {bad[0]} is not among the {a.replicas} replicas (0..{a.replicas - 1})")
    if os.path.isdir(a.out):
        p.error(f"argument --out: {a.out!r} is a directory; name a JSON file")
    return a


def column_setup(a) -> ColumnSetup:
    return ColumnSetup(n_grains=a.grains, aspect_ratio=a.aspect, diameter=a.diameter, n_spheres=a.spheres, L0=a.L0,
                       width=a.width, mu=a.mu, mu_wall=a.mu_wall, mu_r=a.mu_r,
                       mu_r_wall=a.mu_r if a.mu_r_wall is None else a.mu_r_wall, dim=a.dim,
                       orientation=a.orientation)


def run_ensemble(a, seeds, progress=None) -> tuple:
    """Settle, open each gate, run every scene of seeds to its end; (per-scene results,
    the simulation, wall seconds of the stepping)."""
    builder, walls = column_ensemble(column_setup(a), seeds)
    model = builder.finalize(a.device)
    solver = SolverSettings(tol=a.tol, max_iter=a.max_iter, stop=a.stop, method=a.method, reference=a.reference)
    g = (0, 0, -9.81) if a.dim == 3 else (0, -9.81)
    sim = Simulation(model, dt=a.dt, gravity=g, solver=solver)
    n = model.n_scenes
    chunk = max(1, int(round(a.chunk / a.dt)))
    r = model.sphere_radius.numpy()
    rest = [rest_energy(a.rest, model.body_mass_host[model.scene_bodies(k)], a.diameter) for k in range(n)]
    phase = ["settle"] * n
    start = np.zeros(n)
    out = [dict(seed=int(s)) for s in seeds]
    t0 = time.perf_counter()
    while any(p != "done" for p in phase):
        sim.step(chunk)
        if progress is not None:
            progress(chunk)
        t = sim.time
        ke = sim.scene_kinetic_energies()
        for k in range(n):
            if phase[k] == "done":
                continue
            t_max = a.settle_max if phase[k] == "settle" else a.run_max
            at_rest, over = phase_end(t - start[k], ke[k], rest[k], t_max, a.dt)
            if not over:
                continue
            elapsed = t - start[k]
            st = sim.scene_state(k)
            x = model.sphere_world(sim.state.numpy()["x"], sim.state.numpy()["q"])[model.scene_spheres(k)]
            ext = analysis.deposit_extent(x, r[model.scene_spheres(k)])
            if phase[k] == "settle":
                fit = analysis.fit_orientation(analysis.orientation_angles(model.body_axes(st["q"], model.scene_bodies(k))))
                out[k].update(t_settle=elapsed, settle_steps=sim.steps_done, H0=ext["height"],
                              H0_over_L0=ext["height"] / a.L0, settled_at_rest=bool(at_rest),
                              orientation_a_settled=fit["a"], orientation_theta_star_settled=fit["theta_star"])
                sim.remove_wall(walls[k]["gate"])
                phase[k], start[k] = "collapse", t
            else:
                net = analysis.device_network_measures(sim)[k]
                out[k].update(t_run=elapsed, runout=(ext["front"] - a.L0) / a.L0, H_inf_over_L0=ext["height"] / a.L0,
                              at_rest=bool(at_rest), steps=sim.steps_done, x_final=st["x"],
                              **{f"{name}_final": float(net[name]) for name in NETWORK})
                phase[k] = "done"
    wall = time.perf_counter() - t0
    for k in range(n):
        s = sim.stats.scene(k).summary()
        out[k].update(iterations_mean=s["iterations_mean"], unconverged_steps=s["unconverged_steps"])
    return out, sim, wall


def main(argv=None):
    a = parse(argv)
    seeds = [a.seed0 + k for k in range(a.replicas)]
    bar = None
    if not a.quiet:
        from tqdm import tqdm

        bar = tqdm(desc=f"{a.replicas} columns", unit="step")
    scenes, sim, wall = run_ensemble(a, seeds, progress=bar.update if bar else None)
    if bar:
        bar.close()
    model = sim.model
    steps = sim.steps_done
    res = {
        "replicas": a.replicas, "grains_per_scene": a.grains, "grains": model.n_bodies, "dim": a.dim,
        "device": str(model.device), "mu_r": a.mu_r, "aspect": a.aspect, "spheres": a.spheres,
        "steps": steps, "wall_s": wall, "steps_per_second": steps / wall,
        "grain_steps_per_second": steps * model.n_bodies / wall,
        "allocated_mb": sim.allocated_bytes() / 2**20,
        "runout": spread([s["runout"] for s in scenes]),
        "H_inf_over_L0": spread([s["H_inf_over_L0"] for s in scenes]),
        "H0_over_L0": spread([s["H0_over_L0"] for s in scenes]),
        "at_rest": int(sum(s["at_rest"] for s in scenes)),
        "iterations_mean": spread([s["iterations_mean"] for s in scenes]),
        **{f"{name}_final": spread([s[f"{name}_final"] for s in scenes]) for name in NETWORK},
        "orientation_a_settled": spread([s["orientation_a_settled"] for s in scenes]),
        "orientation_theta_star_settled": spread([s["orientation_theta_star_settled"] for s in scenes]),
        "unconverged_steps": int(sum(s["unconverged_steps"] for s in scenes)),
        "scenes": [{k: v for k, v in s.items() if k != "x_final"} for s in scenes],
        "args": {k: (list(v) if isinstance(v, tuple) else v) for k, v in vars(a).items()},
    }
    checks = []
    for k in a.check_alone:
        alone, _, _ = run_ensemble(a, [seeds[k]])
        same = bool(np.array_equal(alone[0]["x_final"], scenes[k]["x_final"])
                    and alone[0]["steps"] == scenes[k]["steps"])
        checks.append(dict(scene=k, bit_identical=same, runout_alone=alone[0]["runout"], runout=scenes[k]["runout"]))
    res["check_alone"] = checks
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    with open(a.out + ".tmp", "w") as f:
        json.dump(res, f, indent=1)
    os.replace(a.out + ".tmp", a.out)
    ru, hi = res["runout"], res["H_inf_over_L0"]
    print(f"{a.replicas} columns of {a.grains} grains ({model.n_bodies} in all), mu_r = {a.mu_r:g}: runout "
          f"{ru['mean']:.3f} +- {ru['std']:.3f} (sem {ru['sem']:.3f}), H_inf/L0 {hi['mean']:.3f} +- {hi['std']:.3f}; "
          f"{res['at_rest']}/{a.replicas} at rest; P(theta) fit a settled {res['orientation_a_settled']['mean']:.3f} "
          f"+- {res['orientation_a_settled']['std']:.3f}, final {res['orientation_a_final']['mean']:.3f} +- "
          f"{res['orientation_a_final']['std']:.3f}; {steps} steps, {res['steps_per_second']:.1f} steps/s, "
          f"{res['grain_steps_per_second']:.3g} grain-steps/s, {res['allocated_mb']:.0f} MB arrays")
    for c in checks:
        print(f"scene {c['scene']} alone: bit-identical {c['bit_identical']} (runout {c['runout_alone']:.4f})")
    print(f"wrote {a.out}")
    return res
