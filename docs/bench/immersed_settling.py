"""Validation 1 of docs/immersed.md: one sphere settling in a quiescent fluid reaches the
terminal velocity of the drag law; its error against the cell width h / d.

    python docs/bench/immersed_settling.py docs/immersed/settling.json   (CPU, about 20 min)

Cases: a glass sphere (2500 kg/m^3) in a glycerol-like liquid (1260 kg/m^3, 1 Pa s: Re
about 0.007) with the Di Felice law and the Stokes law, and in water (1000, 1e-3 Pa s) at
d = 0.3 mm and 1 mm (Re about 10 and 150) with Di Felice. The target is the law's own
terminal velocity (root of F_drag(u) = (rho_s - rho_f) V g at eps = 1); the sphere's
velocity is the mean of its last 5 records (every 20 steps), after max(3 h^2 / nu, h / (2 u_t))
or 0.55 of the box's height of fall.
"""

import json
import sys
import time

import numpy as np
import warp as wp

wp.config.quiet = True

from grainwarp import shapes  # noqa: E402
from grainwarp.fluid import terminal_velocity  # noqa: E402
from grainwarp.builder import ModelBuilder  # noqa: E402
from grainwarp.simulation import Simulation  # noqa: E402


COUPLING = "mixture"  # Fluid.coupling; a second argument sets it (set_i: the earlier formulation)

def terminal(law, rho_s, rho, mu, d, g=9.81):
    """The drag law's terminal velocity at eps = 1 (`grainwarp.fluid.terminal_velocity`)."""
    return terminal_velocity(law, rho, mu, d, rho_s, g)


def settle(law, rho_s, rho, mu, d, hd, nx=8, nz=14, device="cpu"):
    h = hd * d
    L, H = nx * h, nz * h
    ut = terminal(law, rho_s, rho, mu, d)
    b = ModelBuilder(mu=0.3)
    t = b.add_shape(shapes.sphere(d / 2), rho_s)
    b.add_grain(t, [L / 2, L / 2, 0.85 * H])
    b.add_plane([0, 0, 1], [0, 0, 0])
    b.add_fluid(rho, mu, h, [0, 0, 0], [L, L, H], drag=law, coupling=COUPLING)
    dt = float(min(1e-3, 0.02 * h / ut))
    sim = Simulation(b.finalize(device), dt)
    rec = []
    z0 = 0.85 * H
    # long enough for the flow the sphere drags along to develop over a cell (viscous time
    # h^2 / nu, or half a cell of fall), unless it nears the floor first
    t_end = max(3 * h * h * rho / mu, 0.5 * h / ut)
    t0 = time.time()
    while True:
        sim.step(20)
        z = float(sim.state.body_x.numpy()[0, 2])
        rec.append((sim.time, z, float(sim.state.body_v.numpy()[0, 2])))
        if z < z0 - 0.55 * H or sim.time > t_end:
            break
    rec = np.array(rec)
    v = -float(np.mean(rec[-5:, 2]))
    return dict(law=law, rho_s=rho_s, rho_f=rho, mu=mu, d=d, h_over_d=hd, dt=dt, u_terminal=ut, u=v,
                ratio=v / ut, re=rho * ut * d / mu, steps=sim.steps_done, wall_s=time.time() - t0,
                cg_iterations=sim.stats.fluid["max_cg_iterations"], max_cfl=sim.stats.fluid["max_cfl"])


def main(out):
    cases = [("di_felice", 2500.0, 1260.0, 1.0, 2e-3), ("stokes", 2500.0, 1260.0, 1.0, 2e-3),
             ("di_felice", 2500.0, 1000.0, 1e-3, 0.3e-3), ("di_felice", 2500.0, 1000.0, 1e-3, 1e-3)]
    rows = []
    widths = {0: (3, 5, 10), 1: (10,), 2: (3, 5, 10, 20), 3: (3, 5, 10, 20)}  # creeping flow: h/d = 20 takes 15 min
    for ci, c in enumerate(cases):
        for hd in widths[ci]:
            r = settle(*c, hd)
            rows.append(r)
            print(f"{r['law']:9s} Re {r['re']:8.3g} h/d {hd:3d}: u/u_t = {r['ratio']:.4f} "
                  f"({r['steps']} steps, {r['wall_s']:.1f} s)", flush=True)
    with open(out, "w") as f:
        json.dump(dict(coupling=COUPLING, rows=rows, machine="CPU (Warp CPU device, one thread)", date=time.strftime("%Y-%m-%d")), f,
                  indent=1)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4))
    for c in cases:
        rs = [r for r in rows if r["law"] == c[0] and r["d"] == c[4] and r["mu"] == c[3]]
        ax.plot([r["h_over_d"] for r in rs], [100 * (r["ratio"] - 1) for r in rs], "o-",
                label=f"{c[0]}, Re = {rs[0]['re']:.2g}")
    ax.axhspan(-3, 3, color="0.9", label="target: 3 %")
    ax.set_xscale("log")
    ax.set_xlabel("cell width h / d")
    ax.set_ylabel("settling velocity error (%)")
    ax.legend(fontsize=8)
    ax.set_title("one sphere settling: against the drag law's terminal velocity")
    fig.tight_layout()
    fig.savefig(out.replace(".json", ".png"), dpi=120)


if __name__ == "__main__":
    if len(sys.argv) > 2:
        COUPLING = sys.argv[2]
    main(sys.argv[1] if len(sys.argv) > 1 else "docs/immersed/settling.json")
