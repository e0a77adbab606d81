"""Where a solver iteration's time goes in a collapsing column: the cost of one iteration
inside the step's graph (the slope of the step time between two fixed sweep counts) set
against the device time of the kernels one iteration launches (CUDA events, eager
launches), per engine method.

    python docs/gpu/iteration_cost.py --device cuda:0 --grains 20000 --L0 0.4 --width 0.1 \
        --settle-max 0.4 --json out.json [--collapse 0.02] [--low 25] [--high 125] [--steps 20]

The column is rained and settled with the main job's defaults, the gate opened and the
collapse run for --collapse simulated seconds; every setting is forked from that state,
with tol = 0 (exactly max_iter sweeps a step). On the CPU the same runs (small sizes)
check the script.
"""

import collections
import json
import sys
import time

import numpy as np
import warp as wp

from grainwarp import collapse
from grainwarp.simulation import SolverSettings

SETTINGS = [("jacobi", "change", "gravity"), ("jacobi", "law", "gravity"), ("nesterov", "law", "flow")]


def _flag(argv, name, default, cast):
    if name in argv:
        i = argv.index(name)
        v = cast(argv[i + 1])
        del argv[i:i + 2]
        return v
    return default


def timed_steps(f, steps):
    f.step(3)  # the graph's capture and first replays, outside the timing
    wp.synchronize_device(f.model.device)
    t = time.perf_counter()
    f.step(steps)
    wp.synchronize_device(f.model.device)
    return (time.perf_counter() - t) / steps


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    out = _flag(argv, "--json", None, str)
    t_collapse = _flag(argv, "--collapse", 0.02, float)
    low, high = _flag(argv, "--low", 25, int), _flag(argv, "--high", 125, int)
    steps = _flag(argv, "--steps", 20, int)
    a = collapse.parse(argv + ["--overwrite"])  # the scene only: this script writes no run file
    sim, gate = collapse.build(a)
    rest_e = collapse.rest_energy(a.rest, [sim.model.templates[t].mass for t in sim.model.body_template], a.diameter)
    chunk = max(1, int(round(a.frame_every / a.dt)))
    run = dict(phase="settle", phase_start=0.0, frames=0, wall=0.0, gate=gate, t_settle=0.0, t_run=0.0)
    while run["phase"] == "settle":
        collapse.advance(sim, run, a, chunk, rest_e, gate)
    sim.step(max(1, int(round(t_collapse / a.dt))))
    rec = dict(device=str(sim.model.device), n_grains=sim.model.n_bodies, contacts=int(sim.stats.contacts[-1]),
               low=low, high=high, steps=steps, settings=[])
    print(f"{sim.model.n_bodies} grains, {rec['contacts']} contacts, t = {sim.time:.3f} s", flush=True)
    for method, stop, ref in SETTINGS:
        per_step = {}
        for k in (low, high):
            f = sim.fork(solver=SolverSettings(method=method, stop=stop, tol=0.0, max_iter=k, reference=ref))
            per_step[k] = timed_steps(f, steps)
            del f
        slope = (per_step[high] - per_step[low]) / (high - low)
        fixed = per_step[low] - low * slope
        # the kernels of eager steps, each timed on the device
        f = sim.fork(solver=SolverSettings(method=method, stop=stop, tol=0.0, max_iter=low, reference=ref),
                     use_graph=False)
        f.step(2)
        kernels = collections.defaultdict(lambda: [0.0, 0])
        if f.model.device.is_cuda:
            wp.synchronize_device(f.model.device)
            wp.timing_begin(cuda_filter=wp.TIMING_KERNEL)
            f.step(3)
            for r in wp.timing_end():
                kernels[r.name][0] += r.elapsed / 3.0  # ms per step
                kernels[r.name][1] += 1
        del f
        per_sweep = {n: v for n, v in kernels.items() if v[1] >= 3 * low}
        sweep_kernels_us = 1e3 * sum(v[0] for v in per_sweep.values()) / low
        r = dict(method=method, stop=stop, reference=ref, step_ms={str(k): 1e3 * v for k, v in per_step.items()},
                 iteration_us_in_graph=1e6 * slope, fixed_ms=1e3 * fixed,
                 iteration_kernels_us=sweep_kernels_us,
                 kernels={n: dict(ms_per_step=v[0], launches_per_step=v[1] / 3.0) for n, v in
                          sorted(kernels.items(), key=lambda kv: -kv[1][0])})
        rec["settings"].append(r)
        print(json.dumps({k: v for k, v in r.items() if k != "kernels"}), flush=True)
        for n, v in list(r["kernels"].items())[:12]:
            print(f"   {n:60s} {v['ms_per_step']:.4f} ms/step  {v['launches_per_step']:.0f} launches", flush=True)
    if out:
        with open(out, "w") as fh:
            json.dump(rec, fh, indent=1)


if __name__ == "__main__":
    main()
