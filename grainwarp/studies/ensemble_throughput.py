"""Ensemble throughput: n replicas of one column in one model against the column alone.

    grainwarp study ensemble_throughput [--replicas 1,64] [--grains 300] [--steps 200]
                                        [--warmup 100] [--device cuda:0] [--out FILE.json]

For each replica count (in one run, on one device) the main job's column (rods of aspect
3 raining into the channel: contacts from the first steps on, a settling pile after a few
hundred) is built once per seed, combined (`ModelBuilder.combine`), stepped --warmup
steps (kernel compilation, graph capture, contact buffers grown), then timed over
--steps steps. Reports steps/s, grain-steps/s (grains x steps / s), its ratio to the
single column's, sweeps per step and the memory the arrays hold (and on a GPU the memory
pool's use).
"""

from __future__ import annotations

import argparse
import json
import os
import time

import warp as wp

from ..checks import Parser, cli_device, cli_int, cli_int_list, cli_real
from ..scenes import ColumnSetup, column_ensemble
from ..simulation import Simulation, SolverSettings


def measure(n: int, a) -> dict:
    setup = ColumnSetup(n_grains=a.grains, diameter=0.005, L0=a.L0, width=a.width, dim=a.dim)
    b, _ = column_ensemble(setup, list(range(n)))
    model = b.finalize(a.device)
    sim = Simulation(model, dt=2e-4, solver=SolverSettings(tol=1e-3, max_iter=100, stop="change"))
    sim.step(a.warmup)
    wp.synchronize_device(model.device)
    t = time.perf_counter()
    sim.step(a.steps)
    wp.synchronize_device(model.device)
    wall = time.perf_counter() - t
    s = sim.stats.summary(last=a.steps)
    dev = model.device
    return dict(replicas=n, grains=model.n_bodies, spheres=model.n_spheres, steps=a.steps, wall_s=wall,
                steps_per_second=a.steps / wall, grain_steps_per_second=a.steps * model.n_bodies / wall,
                iterations_mean=s["iterations_mean"], contacts_mean=s["contacts_mean"],
                allocated_mb=sim.allocated_bytes() / 2**20,
                device_pool_mb=wp.get_mempool_used_mem_current(dev) / 2**20 if dev.is_cuda else None)


def main(argv=None):
    p = Parser(prog="grainwarp study ensemble_throughput", description=__doc__,
               formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--replicas", type=cli_int_list(1), default=[1, 64], help="replica counts, e.g. 1,16,64")
    p.add_argument("--grains", type=cli_int(1, 10**7), default=300)
    p.add_argument("--dim", type=int, default=3, choices=(2, 3))
    p.add_argument("--L0", type=cli_real(0.0, lo_open=True), default=0.05)
    p.add_argument("--width", type=cli_real(0.0, lo_open=True), default=0.032)
    p.add_argument("--steps", type=cli_int(1), default=200)
    p.add_argument("--warmup", type=cli_int(1), default=100)
    p.add_argument("--device", type=cli_device, default="cpu")
    p.add_argument("--out", default=None, help="JSON file for the rows")
    a = p.parse_args(argv)
    if a.out and os.path.isdir(a.out):
        p.error(f"argument --out: {a.out!r} is a directory; name a JSON file")
    rows = []
    for n in a.replicas:
        r = measure(n, a)
        rows.append(r)
        base = rows[0]["grain_steps_per_second"] if rows[0]["replicas"] == 1 else None
        r["ratio_to_one"] = r["grain_steps_per_second"] / base if base else None
        pool = f", pool {r['device_pool_mb']:.0f} MB" if r["device_pool_mb"] is not None else ""
        ratio = f" ({r['ratio_to_one']:.1f}x one column)" if base else ""
        print(f"{n:5d} x {a.grains} grains ({r['grains']}): {r['steps_per_second']:8.1f} steps/s, "
              f"{r['grain_steps_per_second']:.3g} grain-steps/s{ratio}, {r['iterations_mean']:.1f} sweeps/step, "
              f"arrays {r['allocated_mb']:.0f} MB{pool}", flush=True)
    out = dict(device=str(wp.get_device(a.device)), date=time.strftime("%Y-%m-%d"), args=vars(a), rows=rows)
    if a.out:
        os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
        with open(a.out, "w") as f:
            json.dump(out, f, indent=1)
        print(f"wrote {a.out}")
    return out
