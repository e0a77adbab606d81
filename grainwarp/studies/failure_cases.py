"""Where each solver method fails, along the axes `failure_map` (time step x friction)
leaves out: restitution, mass ratio between neighbours, tower height and contacts prone to
Painleve's paradox.

    grainwarp study failure_cases [--methods jacobi,nesterov,gauss_seidel]
        [--cases restitution,mass_ratio,tower,painleve] [--dim 3] [--out docs/failure_cases]

Every cell runs the engine's default solver settings but for the method, and is classified
as in `failure_map` (diverged, energy gained, overlap beyond 1 % of the grain size,
unconverged, converged), with one more answer where it applies:

- restitution e in 0 .. 1: the failure_map rain of --grains rods (dt 2e-4 s, mu 0.5) with
  the Newton restitution law at e, for --time seconds;
- mass_ratio R in 1 .. 1e4: a 20-sphere tower (r = 5 mm) whose every second sphere is R
  times denser, 1000 steps of 1e-4 s; unconverged also when an impulse is more than 1e-2
  off (mass above) g dt;
- tower N in 10 .. 160 spheres: the uniform tower, 1000 steps, the same 1e-2 test;
- painleve mu in 0.5 .. 4: a rod of six spheres (aspect 6, d = 5 mm) tilted 30 degrees and
  sliding at 1 m/s on its lower end, 0.03 s of dt 1e-4 s: from mu about 2 its contact
  block is ill-posed (mu |W_nT| >= W_nn). Such a cell is "ill-posed" when nothing else
  failed: the engine counts those contacts every step and warns (`sim.stats.ill_posed`).

Prints a table per case and writes OUT.json and OUT.png (one panel per case: methods
against the parameter, coloured by class).
"""

from __future__ import annotations

import argparse
import json
import os

import numpy as np

from ..checks import Parser
from ..builder import ModelBuilder
from ..shapes import rod
from ..shapes2d import rod_2d
from ..simulation import Simulation, SolverSettings
from ..journal import Journal
from . import failure_map, towers

CLASSES = ("converged", "ill-posed", "unconverged", "overlap", "energy gained", "diverged")
CASES = {
    "restitution": ("restitution e", (0.0, 0.25, 0.5, 0.75, 1.0)),
    "mass_ratio": ("density ratio of neighbours", (1.0, 10.0, 100.0, 1e3, 1e4)),
    "tower": ("tower height (spheres)", (10, 20, 40, 80, 160)),
    "painleve": ("friction mu (tilted rod)", (0.5, 1.0, 2.0, 4.0)),
}
R = 0.005  # tower sphere radius, m
D = 0.005  # rod diameter, m


def tilted_rod(dim: int, mu: float, method: str, theta: float = np.pi / 6, v: float = 1.0, device="cpu"):
    b = ModelBuilder(dim=dim, mu=mu)
    t = b.add_shape(rod(6.0, D, 6) if dim == 3 else rod_2d(6.0, D, 6), 2500.0)
    h = 0.5 * 5 * D * np.sin(theta) + 0.5 * D + 1e-5
    if dim == 3:
        b.add_grain(t, (0, 0, h), quat=(0, np.sin(-theta / 2), 0, np.cos(-theta / 2)), vel=(-v, 0, 0))
        b.add_plane((0, 0, 1), (0, 0, 0), mu=mu)
    else:
        b.add_grain(t, (0, h), angle=theta, vel=(-v, 0))
        b.add_line((0, 1), (0, 0), mu=mu)
    return Simulation(b.finalize(device), dt=1e-4, solver=SolverSettings(method=method))


def run_case(a, case: str, value, method: str) -> dict:
    if case == "restitution":
        out = failure_map.run_cell(a, method, 1.0, 0.5, law="restitution", restitution=float(value))
    elif case in ("mass_ratio", "tower"):
        n = 20 if case == "mass_ratio" else int(value)
        ratio = float(value) if case == "mass_ratio" else 1.0
        sim = towers.tower(a.dim, n, SolverSettings(method=method), dt=1e-4, r=R, device=a.device, mass_ratio=ratio)
        err = {}

        def wrong(s):
            err["impulse"] = towers.impulse_error(s, n)
            return err["impulse"] > 1e-2

        out = failure_map.run_classified(sim, 0.1, 2 * R, check=wrong)
        out["impulse_error"] = err.get("impulse", float("nan"))
    else:
        sim = tilted_rod(a.dim, float(value), method, device=a.device)
        out = failure_map.run_classified(sim, 0.03, D)
        if out["status"] == "converged" and out["ill_posed_steps"] > 0:
            out["status"] = "ill-posed"
    out.update(case=case, value=float(value), method=method)
    return out


def plot(path: str, cells: list, methods, cases: dict):
    """cases: name -> (axis label, values)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    colours = ["#2b8c3e", "#6aa8d8", "#e0c040", "#e08030", "#b04090", "#c02020"]
    fig, axes = plt.subplots(1, len(cases), figsize=(3.6 * len(cases), 0.9 + 0.55 * len(methods)), squeeze=False)
    for ax, case in zip(axes[0], cases):
        label, values = cases[case]
        grid = np.zeros((len(methods), len(values)))
        for c in cells:
            if c["case"] == case:
                grid[methods.index(c["method"]), list(values).index(c["value"])] = CLASSES.index(c["status"])
        ax.imshow(grid, cmap=ListedColormap(colours), vmin=-0.5, vmax=len(CLASSES) - 0.5, origin="lower",
                  aspect="auto")
        ax.set_xticks(range(len(values)), [f"{v:g}" for v in values])
        ax.set_yticks(range(len(methods)), methods)
        ax.set_xlabel(label)
        ax.set_title(case)
        for c in cells:
            if c["case"] == case:
                ax.text(list(values).index(c["value"]), methods.index(c["method"]), c["status"].split()[0][:7],
                        ha="center", va="center", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    p = Parser(prog="grainwarp study failure_cases", description=__doc__,
               formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--methods", default="jacobi,nesterov,gauss_seidel")
    p.add_argument("--cases", default=",".join(CASES))
    p.add_argument("--grains", type=int, default=60, help="rods of the restitution rain")
    p.add_argument("--time", type=float, default=0.15, help="simulated seconds of the restitution rain")
    p.add_argument("--values", default=None, help="comma-separated values instead of the case's own (one case)")
    p.add_argument("--dim", type=int, default=3, choices=(2, 3))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="cpu")
    p.add_argument("--out", default=None, help="OUT.json and OUT.png; each finished cell goes to OUT.journal.json")
    p.add_argument("--resume", action="store_true", help="skip the cells an interrupted run with this --out finished")
    a = p.parse_args(argv)
    journal = Journal(a.out, vars(a), resume=a.resume)
    methods = a.methods.split(",")
    cases = a.cases.split(",")
    bad = sorted(set(cases) - set(CASES))
    if bad:
        raise ValueError(f"--cases must be among {sorted(CASES)}, got {bad}")
    table = dict(CASES)
    if a.values is not None:
        if len(cases) != 1:
            raise ValueError(f"--values needs exactly one case, got --cases {a.cases}")
        table[cases[0]] = (table[cases[0]][0], tuple(float(v) for v in a.values.split(",")))
    cells = []
    for case in cases:
        label, values = table[case]
        print(f"\n{case} ({a.dim}D): status (steps at cap, overlap / size, energy rise / scale"
              + (", worst impulse error" if case in ("mass_ratio", "tower") else "")
              + (", steps with ill-posed contacts" if case == "painleve" else "") + ")\n")
        print(f"| method \\ {label} | " + " | ".join(f"{v:g}" for v in values) + " |")
        print("|---" * (len(values) + 1) + "|")
        for method in methods:
            row = []
            for v in values:
                c = journal.run((case, v, method), lambda: run_case(a, case, v, method))
                cells.append(c)
                extra = ""
                if "impulse_error" in c:
                    extra = f", {c['impulse_error']:.1e}"
                elif case == "painleve":
                    extra = f", {c['ill_posed_steps']}"
                row.append(f"{c['status']} ({c['unconverged_fraction']:.0%}, {c['max_overlap_over_d']:.1e}, "
                           f"{c['energy_rise_over_pe']:.0e}{extra})")
            print(f"| {method} | " + " | ".join(row) + " |", flush=True)
    if a.out:
        os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
        with open(a.out + ".json", "w") as f:
            json.dump(dict(args=vars(a), cells=cells), f, indent=1)
        plot(a.out + ".png", cells, methods, {c: table[c] for c in cases})
        print(f"\nwrote {a.out}.json and {a.out}.png")
        journal.done()
    return dict(cells=cells)
