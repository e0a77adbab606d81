"""Soak: a long run of a settled pile, watched for everything that can go wrong slowly.

    grainwarp study soak [--grains 300] [--steps 100000] [--every 1000] [--device cpu]
                         [--out results/soak.json]

The main job's column (rods of aspect 3, the main job's solver settings) is rained and
settled for --settle seconds, then run --steps more steps with the gate closed. Every
--every steps it records the total energy against the settled one (in units of the
grains' weight times the smallest sphere diameter), the deepest overlap (in smallest
diameters), how far any sphere reaches behind a plane wall (floor, sides, back, gate:
drift through walls), the host process's resident memory (and, apart, what the per-step
statistics hold: about 160 bytes a step, by design) and, on a GPU, the device memory in
use. It fails (exit 1) on a non-finite value; the
JSON holds every sample and the drifts from the first sample to the last.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import time

import numpy as np
import warp as wp

from ..checks import Parser, cli_device, cli_int, cli_real
from ..scenes import ColumnSetup, column_collapse
from ..kernels.enums import Wall
from ..simulation import Simulation, SolverSettings


def rss_mb() -> float:
    """Resident memory of this process now (Linux /proc; the peak elsewhere), MB."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except OSError:  # pragma: no cover
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def device_mb(device) -> float:
    if not device.is_cuda:
        return 0.0
    return wp.get_mempool_used_mem_current(device) / 2**20


def sample(sim, setup, e_ref, scale, t_wall):
    st = sim.state.numpy()
    m = sim.model
    sx = m.sphere_world(st["x"], st["q"])
    r = m.sphere_radius.numpy()
    # how deep any sphere reaches behind a plane wall (floor, back, sides, gate): drift through walls
    depth = max(float(np.max(w["offset"] - sx @ np.asarray(w["normal"]) + r)) for w in m.wall_host
                if w["kind"] == Wall.PLANE)
    return {
        "step": sim.steps_done,
        "time": st["time"],
        "energy_rise": (sim.energy() - e_ref) / scale,
        "kinetic": sim.kinetic_energy() / scale,
        "max_overlap": float(sim.stats.max_overlap[-1]) / (2 * m.r_min),
        "wall_depth": depth / (2 * m.r_min),
        "host_mb": rss_mb(),
        "stats_mb": sim.stats.nbytes() / 2**20,
        "device_mb": device_mb(sim.device),
        "wall_s": time.perf_counter() - t_wall,
        "finite": bool(np.all(np.isfinite(st["x"])) and np.all(np.isfinite(st["v"]))),
    }


def write(a, model, done, samples, sim) -> dict:
    """The figures so far, written to a.out (atomically: after every sample, so a run cut
    short keeps what it measured)."""
    first, last = samples[1] if len(samples) > 1 else samples[0], samples[-1]
    summ = sim.stats.summary(last=max(done, 1))
    out = {
        "grains": a.grains, "device": str(model.device), "soak_steps": done, "settle_s": a.settle,
        "nonfinite": not all(s["finite"] for s in samples),
        "energy_rise_max": max(s["energy_rise"] for s in samples),
        "max_overlap_max": max(s["max_overlap"] for s in samples),
        "wall_depth_max": max(s["wall_depth"] for s in samples),
        "host_mb_first_last": [first["host_mb"], last["host_mb"]],
        "host_mb_less_stats_first_last": [first["host_mb"] - first["stats_mb"], last["host_mb"] - last["stats_mb"]],
        "device_mb_first_last": [first["device_mb"], last["device_mb"]],
        "steps_per_second": done / max(last["wall_s"] - samples[0]["wall_s"], 1e-9),
        "unconverged_steps": summ["unconverged_steps"], "unresolved": summ["path_unresolved"],
        "samples": samples,
    }
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    with open(a.out + ".tmp", "w") as f:
        json.dump(out, f, indent=1)
    os.replace(a.out + ".tmp", a.out)
    return out


def main(argv=None):
    p = Parser(prog="grainwarp study soak", description=__doc__,
               formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--grains", type=cli_int(1), default=300)
    p.add_argument("--steps", type=cli_int(1), default=100000)
    p.add_argument("--every", type=cli_int(1), default=1000)
    p.add_argument("--settle", type=cli_real(0.0, lo_open=True), default=0.6, help="settling time before the soak, s")
    p.add_argument("--L0", type=cli_real(0.0, lo_open=True), default=0.05)
    p.add_argument("--width", type=cli_real(0.0, lo_open=True), default=0.032)
    p.add_argument("--device", type=cli_device, default="cpu")
    p.add_argument("--out", default="results/soak.json")
    a = p.parse_args(argv)
    setup = ColumnSetup(n_grains=a.grains, diameter=0.005, L0=a.L0, width=a.width)
    b, walls = column_collapse(setup)
    model = b.finalize(a.device)
    sim = Simulation(model, dt=2e-4, solver=SolverSettings(tol=1e-3, max_iter=100, stop="change"))
    t0 = time.perf_counter()
    sim.step(int(round(a.settle / sim.dt)))
    scale = float(np.sum(model.body_mass_host)) * 9.81 * 2 * model.r_min
    e_ref = sim.energy()
    samples = [sample(sim, setup, e_ref, scale, t0)]
    done = 0
    while done < a.steps:
        k = min(a.every, a.steps - done)
        sim.step(k)
        done += k
        s = sample(sim, setup, e_ref, scale, t0)
        samples.append(s)
        print(f"step {s['step']:7d}  energy rise {s['energy_rise']:+.2e}  overlap {s['max_overlap']:.2e} d  "
              f"behind walls {s['wall_depth']:+.2e} d  host {s['host_mb']:.0f} MB  "
              f"device {s['device_mb']:.0f} MB  {s['wall_s']:.0f} s", flush=True)
        if not s["finite"]:
            break
        write(a, model, done, samples, sim)
    out = write(a, model, done, samples, sim)
    print(json.dumps({k: v for k, v in out.items() if k != "samples"}))
    print(f"wrote {a.out}")
    if out["nonfinite"]:
        raise FloatingPointError("non-finite state in the soak")
    return out
