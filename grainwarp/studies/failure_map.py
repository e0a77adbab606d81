"""Where each solver method fails: a map over time step and friction.

    grainwarp study failure_map [--methods jacobi,nesterov] [--dt-factors 1,2,4,7,10]
        [--mu 0,0.5,1,2] [--grains 60] [--dim 3] [--time 0.15] [--out docs/failure_map]

Scene: a column of --grains rods of aspect 3 (3 spheres, d = 5 mm) raining into its box
(the main job's, gate closed), run for --time simulated seconds at dt = factor x 2e-4 s
with grain and wall friction mu and the default solver settings but for the method. Each
cell is classified, the first that applies:

- diverged: the run stopped on non-finite velocities or impulses (FloatingPointError),
  or the largest normal impulse of a step exceeded 100 times the weight of all grains
  times dt (impulses growing without bound);
- energy gained: the total energy (kinetic + gravitational, float64 on the host, every
  0.01 s) rose by more than 1 % of the initial energy scale (potential energy above the
  grains' lowest point, at least the weight of all grains times the grain size, plus the
  initial kinetic energy): inelastic frictional contacts never add energy;
- overlap: the deepest overlap of a pushing contact exceeded 1 % of the rod diameter;
- unconverged: more than 10 % of the steps ended at the sweep cap;
- converged otherwise.

Each cell also records which run-time warnings the engine itself gave (`warned`: overlap,
ill-posed, energy; `overlap_warned`) and the steps with ill-posed contacts. The other
axes (restitution, mass ratio, tower height, Painleve) are `grainwarp study failure_cases`.

Prints the map per method and writes OUT.json and OUT.png (one panel per method).
"""

from __future__ import annotations

import argparse
import json
import os
import warnings

import numpy as np

from ..checks import Parser
from ..scenes import ColumnSetup, column_collapse
from ..simulation import Simulation, SolverSettings
from ..journal import Journal

CLASSES = ("converged", "unconverged", "overlap", "energy gained", "diverged")
D = 0.005  # rod diameter, m
DT0 = 2e-4


def run_cell(a, method: str, factor: float, mu: float, law: str = "quasi_inelastic", restitution: float = 0.0) -> dict:
    """The rain of --grains rods at dt = factor x 2e-4 s and friction mu, classified."""
    setup = ColumnSetup(n_grains=a.grains, aspect_ratio=3.0, diameter=D, n_spheres=3,
                        L0=0.05 if a.dim == 3 else 0.08, width=0.032, mu=mu, mu_wall=mu, seed=a.seed, dim=a.dim)
    b, _ = column_collapse(setup)
    model = b.finalize(a.device)
    g = 9.81
    dt = DT0 * factor
    sim = Simulation(model, dt=dt, gravity=(0, 0, -g) if a.dim == 3 else (0, -g), solver=SolverSettings(method=method),
                     law=law, restitution=restitution)
    out = run_classified(sim, a.time, D, g)
    out.update(method=method, dt=dt, mu=mu)
    return out


def warning_kind(message: str) -> str:
    """Which of the engine's run-time warnings a message is."""
    if "total energy" in message:
        return "energy"
    if "ill-posed" in message:
        return "ill-posed"
    return "overlap" if message.startswith("overlap") else "other"


def run_classified(sim: Simulation, duration: float, size: float, g: float = 9.81, impulse_limit: float | None = None,
                   check=None) -> dict:
    """Run sim for `duration` seconds and classify it (module docstring); size: the grain
    size the overlap is measured in; impulse_limit: the normal impulse above which the
    impulses count as growing without bound (default 100 x the weight of all grains x dt);
    check(sim) -> True: the run's answer is wrong (counted as unconverged)."""
    model, dt = sim.model, sim.dt
    weight = float(np.sum(model.body_mass_host)) * g
    weight_dt = weight * dt
    limit = 100.0 * weight_dt if impulse_limit is None else impulse_limit
    x0 = sim.state.numpy()["x"][:, -1].astype(np.float64)
    pe_scale = max(float(np.sum(model.body_mass_host * g * (x0 - x0.min()))), weight * size)
    pe_scale += sim.kinetic_energy()
    e0 = sim.energy()
    chunk = max(1, int(round(0.01 / dt)))
    steps = int(round(duration / dt))
    e_rise, p_max, status = 0.0, 0.0, None
    done = 0
    with warnings.catch_warnings(record=True) as heard:
        warnings.simplefilter("always", RuntimeWarning)
        try:
            while done < steps:
                k = min(chunk, steps - done)
                sim.step(k)
                done += k
                e_rise = max(e_rise, sim.energy() - e0)
                p_max = max(p_max, float(np.abs(sim.contact_arrays(("P",))["P"][:, 0]).max(initial=0.0)))
                if p_max > limit:
                    status = "diverged"
                    break
        except FloatingPointError:
            status = "diverged"
    s = sim.stats.arrays()
    n = len(s["iterations"])
    out = dict(steps=n, unconverged_fraction=float(np.mean(s["unconverged"])) if n else 1.0,
               max_overlap_over_d=float(np.max(s["max_overlap"], initial=0.0)) / size,
               energy_rise_over_pe=e_rise / pe_scale, impulse_over_weight_dt=p_max / weight_dt,
               law_residual_median=float(np.median(s["law_residual"])) if n else float("nan"),
               ill_posed_steps=int(np.sum(s["ill_posed"] > 0)),
               warned=sorted({warning_kind(str(w.message)) for w in heard}))
    out["overlap_warned"] = "overlap" in out["warned"]
    wrong = status is None and check is not None and check(sim)
    if status is None:
        if out["energy_rise_over_pe"] > 0.01:
            status = "energy gained"
        elif out["max_overlap_over_d"] > 0.01:
            status = "overlap"
        elif out["unconverged_fraction"] > 0.1 or wrong:
            status = "unconverged"
        else:
            status = "converged"
    out["status"] = status
    return out


def plot(path: str, cells: list, methods, factors, mus):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    colours = ["#2b8c3e", "#e0c040", "#e08030", "#b04090", "#c02020"]
    fig, axes = plt.subplots(1, len(methods), figsize=(4.2 * len(methods), 3.6), squeeze=False)
    for ax, method in zip(axes[0], methods):
        grid = np.zeros((len(mus), len(factors)))
        for c in cells:
            if c["method"] == method:
                grid[mus.index(c["mu"]), factors.index(c["dt"] / DT0)] = CLASSES.index(c["status"])
        ax.imshow(grid, cmap=ListedColormap(colours), vmin=-0.5, vmax=len(CLASSES) - 0.5, origin="lower",
                  aspect="auto")
        ax.set_xticks(range(len(factors)), [f"{f:g}" for f in factors])
        ax.set_yticks(range(len(mus)), [f"{m:g}" for m in mus])
        ax.set_xlabel("dt / 2e-4 s")
        ax.set_title(method)
        for c in cells:
            if c["method"] == method:
                ax.text(factors.index(c["dt"] / DT0), mus.index(c["mu"]), c["status"].split()[0][:6],
                        ha="center", va="center", fontsize=7)
    axes[0][0].set_ylabel("friction mu")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    p = Parser(prog="grainwarp study failure_map", description=__doc__,
               formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--methods", default="jacobi,nesterov")
    p.add_argument("--dt-factors", default="1,2,4,7,10", help="time steps in units of 2e-4 s")
    p.add_argument("--mu", default="0,0.5,1,2", help="friction coefficients")
    p.add_argument("--grains", type=int, default=60)
    p.add_argument("--dim", type=int, default=3, choices=(2, 3))
    p.add_argument("--time", type=float, default=0.15, help="simulated seconds per cell")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="cpu")
    p.add_argument("--out", default=None, help="OUT.json and OUT.png; each finished cell goes to OUT.journal.json")
    p.add_argument("--resume", action="store_true", help="skip the cells an interrupted run with this --out finished")
    a = p.parse_args(argv)
    journal = Journal(a.out, vars(a), resume=a.resume)
    methods = a.methods.split(",")
    factors = [float(x) for x in a.dt_factors.split(",")]
    mus = [float(x) for x in a.mu.split(",")]
    cells = []
    for method in methods:
        print(f"\n{method} ({a.dim}D, {a.grains} rods, {a.time} s): status (steps at cap, overlap / d, "
              "energy rise / PE)\n")
        print("| mu \\ dt/2e-4 | " + " | ".join(f"{f:g}" for f in factors) + " |")
        print("|---" * (len(factors) + 1) + "|")
        for mu in mus:
            row = []
            for f in factors:
                c = journal.run((method, f, mu), lambda: run_cell(a, method, f, mu))
                cells.append(c)
                row.append(f"{c['status']} ({c['unconverged_fraction']:.0%}, {c['max_overlap_over_d']:.1e}, "
                           f"{c['energy_rise_over_pe']:.0e})")
            print(f"| {mu:g} | " + " | ".join(row) + " |", flush=True)
    if a.out:
        os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
        with open(a.out + ".json", "w") as f:
            json.dump(dict(args=vars(a), cells=cells), f, indent=1)
        plot(a.out + ".png", cells, methods, factors, mus)
        print(f"\nwrote {a.out}.json and {a.out}.png")
        journal.done()
    return dict(cells=cells)
