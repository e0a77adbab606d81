"""Speed against accuracy of the engine's solver settings, on the engine's own problems.

    grainwarp study speed_accuracy [--scenes settled,collapse,tower,pile2d] [--grains 300]
        [--settings change:1e-4:200,law:1e-3:200,...] [--steps 20] [--every 4]
        [--device cpu] [--out docs/speed_accuracy]

Each scene is prepared once with the engine: a column of rods rained and settled
(`settled`), the same column 0.05 s after its gate opened (`collapse`: impacts and
rearrangement), an 80-sphere tower on a floor after 1000 steps (`tower`), a settled 2D
column of rods (`pile2d`). From that one state every setting runs the same steps through
`Simulation.fork` (so all settings start from one packing, one clock, one warm start):

- timed: --steps steps in one call (wall ms per step, sweeps per step, steps at the cap);
- measured: the same steps again, and every --every-th step the step's own contact
  problem is assembled before it runs (`grainwarp.assemble`, float64) and the impulses
  the step returns are scored with the FCLIB natural-map error of that problem,
  independently of the step's stopping test.

A setting is STOP:TOL:MAX_ITER[:RELAXATION][:plain][:METHOD] (plain: no mass splitting;
METHOD: jacobi, nesterov or gauss_seidel, `SolverSettings.method`), e.g. law:1e-3:200,
change:1e-4:200:0.8 or law:1e-3:200:nesterov. Prints one table per scene and writes OUT.json and
OUT.png (error against ms per step, one panel per scene).
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np
import warp as wp

from ..checks import Parser
from .. import assemble
from ..kernels.enums import EngineMethod
from ..problems import error
from ..scenes import ColumnSetup, column_collapse
from ..journal import Journal
from ..simulation import Simulation, SolverSettings
from . import towers

DEFAULT_SETTINGS = ("change:1e-4:200,change:1e-3:100,law:1e-2:200,law:1e-3:200,law:1e-3:200:0.8,law:1e-3:200:nesterov,"
                    "law:1e-3:1000,law:1e-3:1000:nesterov")
SCENES = ("settled", "collapse", "tower", "pile2d")
PREP = SolverSettings(tol=1e-3, max_iter=100, stop="change")  # the main job's settings, to prepare the scenes


def parse_setting(text: str) -> SolverSettings:
    parts = text.split(":")
    if len(parts) < 3 or len(parts) > 7:
        raise ValueError(f"a setting is STOP:TOL:MAX_ITER[:RELAXATION][:plain][:METHOD][:flow], got {text!r}")
    kw = dict(stop=parts[0], tol=float(parts[1]), max_iter=int(parts[2]))
    for extra in parts[3:]:
        if extra == "plain":
            kw["mass_split"] = False
        elif extra in ("flow", "gravity"):
            kw["reference"] = extra
        elif extra in [m.name.lower() for m in EngineMethod]:
            kw["method"] = extra
        else:
            kw["relaxation"] = float(extra)
    s = SolverSettings(**kw)
    s.check()
    return s


def _column(a, dim):
    """The main job's column of --grains rods (its 300-rod footprint scaled with the grain
    count so that H0/L0 stays near 2), rained and settled with the main job's settings."""
    scale = (a.grains / 300.0) ** (1.0 / dim)
    setup = ColumnSetup(n_grains=a.grains, aspect_ratio=3.0, diameter=0.005, n_spheres=3,
                        L0=(0.05 if dim == 3 else 0.12) * scale, width=0.032 * (scale if dim == 3 else 1.0),
                        seed=a.seed, dim=dim)
    b, walls = column_collapse(setup)
    sim = Simulation(b.finalize(a.device), dt=2e-4, gravity=(0, 0, -9.81) if dim == 3 else (0, -9.81), solver=PREP)
    m = float(np.mean([sim.model.templates[t].mass for t in sim.model.body_template]))
    rest = 1e-4 * sim.model.n_bodies * m * 9.81 * 0.005
    while sim.time < 1.0 * np.sqrt(scale):
        sim.step(100)
        if sim.time > 0.1 and sim.kinetic_energy() < rest:
            break
    return sim, walls


def prepare(a) -> dict:
    """name -> the prepared Simulation each setting forks from."""
    out = {}
    want = a.scenes.split(",")
    if "settled" in want or "collapse" in want:
        sim, walls = _column(a, 3)
        if "settled" in want:
            out["settled"] = sim.fork()
        if "collapse" in want:
            sim.remove_wall(walls["gate"])
            sim.step(int(round(0.05 / sim.dt)))
            out["collapse"] = sim
    if "tower" in want:
        t = towers.tower(3, a.tower, PREP, device=a.device)
        t.step(1000)
        out["tower"] = t
    if "pile2d" in want:
        out["pile2d"], _ = _column(a, 2)
    return out


def step_error(sim: Simulation) -> float:
    """Run one step and score its impulses against the step's own assembled problem."""
    problem = assemble.assemble(sim)
    sim.step(1)
    P = sim.contact_arrays(("P",))["P"]
    if len(P) != problem.n_contacts:
        raise RuntimeError("the step's contacts are not those of the assembled problem")
    return error(problem, P.astype(np.float64).ravel())


def _timed(base: Simulation, solver: SolverSettings, steps: int):
    """The faster of two timed runs of `steps` steps from the base (each after one warm-up
    step of its own fork, which keeps kernel loading and graph capture out): the
    simulation of the second and wall ms per step."""
    best = None
    for _ in range(2):
        sim = base.fork(solver=solver)
        sim.step(1)
        wp.synchronize_device(sim.device)
        t0 = time.perf_counter()
        sim.step(steps)
        wp.synchronize_device(sim.device)
        ms = 1e3 * (time.perf_counter() - t0) / steps
        best = ms if best is None else min(best, ms)
    return sim, best


def sweep_cost(base: Simulation, stop: str, method: str, sweeps: int = 100, steps: int = 3) -> float:
    """Wall microseconds per sweep at a fixed number of sweeps (a tolerance never met)."""
    solver = SolverSettings(stop=stop, method=method, tol=1e-30, max_iter=sweeps)
    _, ms = _timed(base, solver, steps)
    return 1e3 * ms / sweeps


def measure(base: Simulation, solver: SolverSettings, steps: int, every: int) -> dict:
    """Timed from the base state (steps 2 .. steps + 1 of a fork), then scored from it
    (steps 1 .. steps)."""
    timed, ms = _timed(base, solver, steps)
    s = timed.stats.arrays()
    s = {k: v[1:] for k, v in s.items()}  # the timed steps
    scored = base.fork(solver=solver, use_graph=False)
    errs = []
    for k in range(steps):
        if k % every == 0:
            errs.append(step_error(scored))
        else:
            scored.step(1)
    errs = np.array(errs)
    return dict(ms_per_step=ms, sweeps=float(np.mean(s["iterations"])), sweeps_max=int(np.max(s["iterations"])),
                at_cap=int(np.sum(s["unconverged"])), law_residual_max=float(np.max(s["law_residual"])),
                error_median=float(np.median(errs)), error_max=float(np.max(errs)), errors=errs.tolist(),
                contacts=float(np.mean(s["contacts"])))


def plot(path: str, results: dict):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    names = list(results)
    fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.8), squeeze=False)
    for ax, name in zip(axes[0], names):
        for setting, r in results[name].items():
            if setting.startswith("_"):
                continue
            ax.errorbar(r["ms_per_step"], r["error_median"],
                        yerr=[[0.0], [max(r["error_max"] - r["error_median"], 0.0)]], fmt="o", capsize=3,
                        label=setting)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xlabel("wall ms per step")
        ax.set_title(name)
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].set_ylabel("FCLIB error of the step (median; bar to max)")
    axes[0][-1].legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def replot(json_path: str):
    """Redraw OUT.png from OUT.json."""
    with open(json_path) as f:
        plot(json_path[:-5] + ".png", json.load(f)["results"])


def main(argv=None):
    p = Parser(prog="grainwarp study speed_accuracy", description=__doc__,
               formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenes", default=",".join(SCENES), help=f"comma-separated, among {SCENES}")
    p.add_argument("--settings", default=DEFAULT_SETTINGS, help="comma-separated STOP:TOL:MAX_ITER[:RELAX][:plain]")
    p.add_argument("--grains", type=int, default=300, help="rods in the 3D and 2D columns")
    p.add_argument("--tower", type=int, default=80, help="spheres in the tower")
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--every", type=int, default=4, help="score every k-th step")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="cpu")
    p.add_argument("--out", default=None, help="OUT.json and OUT.png; each finished setting goes to OUT.journal.json")
    p.add_argument("--resume", action="store_true", help="skip the settings an interrupted run with this --out measured")
    a = p.parse_args(argv)
    journal = Journal(a.out, vars(a), resume=a.resume)
    bad = sorted(set(a.scenes.split(",")) - set(SCENES))
    if bad:
        raise ValueError(f"--scenes must be among {SCENES}, got {bad}")
    settings = {text: parse_setting(text) for text in a.settings.split(",")}
    results = {}
    for name, base in prepare(a).items():
        print(f"\n{name}: {base.model.n_bodies} bodies, {base.model.dim}D, t = {base.time:.3f} s, "
              f"{a.steps} steps per setting\n")
        print("| setting | ms/step | sweeps/step (max) | steps at cap | step error median | max | law residual max |")
        print("|---|---|---|---|---|---|---|")
        results[name] = {}
        pairs = sorted({(v.stop, v.method) for v in settings.values()})
        cost = journal.run((name, "_sweep_us"), lambda: {f"{stop}/{method}": sweep_cost(base, stop, method)
                                                         for stop, method in pairs})
        print("cost per sweep (100 sweeps a step, tolerance never met): "
              + ", ".join(f"{k} {v:.0f} us" for k, v in cost.items()) + "\n")
        results[name]["_sweep_us"] = cost
        for text, solver in settings.items():
            r = journal.run((name, text), lambda: measure(base, solver, a.steps, a.every))
            results[name][text] = r
            print(f"| {text} | {r['ms_per_step']:.2f} | {r['sweeps']:.1f} ({r['sweeps_max']}) | {r['at_cap']} | "
                  f"{r['error_median']:.2e} | {r['error_max']:.2e} | {r['law_residual_max']:.2e} |", flush=True)
    if a.out:
        os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
        with open(a.out + ".json", "w") as f:
            json.dump(dict(args=vars(a), results=results), f, indent=1)
        plot(a.out + ".png", results)
        print(f"\nwrote {a.out}.json and {a.out}.png")
        journal.done()
    return dict(results=results)
