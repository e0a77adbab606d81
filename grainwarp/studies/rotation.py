"""Free rotation of an asymmetric clump: angular momentum, energy and the time of the
intermediate-axis flip against a float64 solution of Euler's equations.

    grainwarp study rotation [--dts 4e-4,2e-4,1e-4] [--time 1.0] [--spin 20] [--tilt 0.02]

A three-sphere clump (2000 kg/m3) spun at --spin rad/s about its intermediate principal
axis, with --tilt x --spin on the other two, flies free for --time seconds. For each dt:
the largest |L - L0| / |L0| (the state's angular momentum) and |E / E0 - 1| over the
run, and the times at which the body-frame spin about the intermediate axis changes sign
downwards, against scipy's solve_ivp (rtol 1e-12) from the same float32 state.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from ..checks import Parser
from ..builder import ModelBuilder
from ..model import quat_rotate_np
from ..shapes import Shape
from ..simulation import Simulation

CENTRES = np.array([[0.0, 0, 0], [0.025, 0.004, 0], [-0.004, 0.018, 0.009]])
RADII = np.array([0.010, 0.006, 0.004])


def run(dt: float, T: float, spin: float, tilt: float) -> dict:
    from scipy.integrate import solve_ivp

    b = ModelBuilder()
    t = b.add_shape(Shape(CENTRES, RADII), 2000.0)
    b.add_grain(t, (0, 0, 0), quat=(0.1, -0.3, 0.2, 0.9))
    model = b.finalize("cpu")
    inertia = model.body_inertia.numpy()[0].astype(np.float64)
    mid = int(np.argsort(inertia)[1])
    wb = np.full(3, tilt * spin)
    wb[mid] = spin
    sim = Simulation(model, dt=dt, gravity=(0, 0, 0))
    q0 = sim.state.body_q.numpy().astype(np.float64)
    sim.state.set_velocities(model, w=quat_rotate_np(q0, wb[None]))
    st = sim.state.numpy()
    L0 = st["L"][0].astype(np.float64)
    E0 = sim.kinetic_energy()
    q0n = q0 / np.linalg.norm(q0)
    inv = np.array([-1, -1, -1, 1.0])
    pi0 = quat_rotate_np(q0n * inv, L0[None])[0]

    def flip(t, p):
        return p[mid]
    flip.direction = -1
    ref = solve_ivp(lambda t, p: np.cross(p, p / inertia), (0.0, T), pi0, rtol=1e-12, atol=1e-20, events=flip)

    def body_spin(st):
        q = st["q"][:1].astype(np.float64)
        return quat_rotate_np(q * inv, st["w"][:1].astype(np.float64))[0][mid]

    flips, prev, worst_L, worst_E = [], body_spin(st), 0.0, 0.0
    t0 = time.perf_counter()
    for k in range(int(round(T / dt))):
        sim.step(1)
        st = sim.state.numpy()
        w_mid = body_spin(st)
        if prev > 0.0 >= w_mid:
            flips.append((k + prev / (prev - w_mid)) * dt)
        prev = w_mid
        worst_L = max(worst_L, float(np.linalg.norm(st["L"][0] - L0) / np.linalg.norm(L0)))
        worst_E = max(worst_E, abs(sim.kinetic_energy() / E0 - 1.0))
    return dict(dt=dt, L_error=worst_L, E_error=worst_E, flips=flips, flips_ref=ref.t_events[0].tolist(),
                seconds=time.perf_counter() - t0)


def main(argv=None):
    p = Parser(prog="grainwarp study rotation", description=__doc__,
               formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dts", default="4e-4,2e-4,1e-4")
    p.add_argument("--time", type=float, default=1.0)
    p.add_argument("--spin", type=float, default=20.0)
    p.add_argument("--tilt", type=float, default=0.02)
    a = p.parse_args(argv)
    rows = []
    print("| dt | max abs(L - L0)/abs(L0) | max energy error | flips (s) | reference (s) |\n|---|---|---|---|---|")
    for dt in (float(x) for x in a.dts.split(",")):
        r = run(dt, a.time, a.spin, a.tilt)
        rows.append(r)
        print(f"| {dt:g} | {r['L_error']:.1e} | {r['E_error']:.1e} | {', '.join(f'{x:.6f}' for x in r['flips'])} | "
              f"{', '.join(f'{x:.6f}' for x in r['flips_ref'])} |", flush=True)
    return dict(rows=rows)
