"""Where a whole step's time goes: every stage of `stages.step` timed alone (the bench's
STAGES are only part of them), the host's work after a batch (snapshot, statistics,
guards, the energy check), and whole batches of `Simulation.step` against their sum.

    python docs/gpu/step_gap.py OUT.json 1e5 1e6 [--steps 5]

Written for the 2026-12-24 H100 bench, whose million-rod column stepped at 4.4 steps/s
where the bench's stages summed to about 74 ms a step (13.6 steps/s)."""

from __future__ import annotations

import json
import sys
import time

import numpy as np
import warp as wp

from grainwarp import stages
from grainwarp.bench import _median_time, copy_bandwidth
from grainwarp.scenes import packed_column
from grainwarp.simulation import Simulation, SolverSettings


def host_time(fn, reps=3):
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def one_size(n, device, steps, sweeps=50):
    b, walls, _ = packed_column(n, seed=0)
    model = b.finalize(device, overlap_tol=float("inf"))
    sim = Simulation(model, dt=2e-4, solver=SolverSettings(tol=0.0, max_iter=sweeps, stop="change"),
                     capacity=int(2.2 * model.n_spheres) + 64)
    sim.step(1)
    if sim.contacts.capacity > 1.05 * sim.fitted_capacity():
        sim.fit_capacity()
    sim.step(2)
    wp.synchronize_device(device)
    a = sim.stage_args
    snap = sim.state.numpy()
    out = {"grains": n, "contacts": int(sim.contacts.count.numpy()[0])}
    dev = {}
    for name in ("clear_step_stats", "reference_velocity", "detect", "free_velocities", "prepare_contacts",
                 "contact_stats", "integrate", "save_warm_start", "body_stats", "advance_clock"):
        fn = getattr(stages, name)
        dev[name] = _median_time(lambda: fn(*a), device, 3)
    stages.begin_solve(*a)
    dev["iteration"] = _median_time(lambda: stages.iteration(*a), device, 3)
    dev["sweep+gather"] = _median_time(lambda: (stages.sweep(*a), stages.gather(*a)), device, 3)
    dev["check_convergence"] = _median_time(lambda: stages.check_convergence(*a), device, 3)
    # restore, then whole graph launches (no host work) and whole batches
    st = sim.state
    for k in ("x", "q", "v", "w", "L"):
        getattr(st, "body_" + k).assign(snap[k])
    sim.step(1)  # the graph is captured already: one replay to settle the warm start
    if sim._graph is not None:
        dev["graph_launch"] = _median_time(lambda: wp.capture_launch(sim._graph), device, 3)
    out["device_seconds"] = dev
    out["device_sum_50_sweeps"] = sum(v for k, v in dev.items() if k not in ("iteration", "sweep+gather",
                                      "check_convergence", "graph_launch")) + sweeps * dev["iteration"]
    host = {
        "state.numpy": host_time(lambda: sim.state.numpy()),
        "energies": host_time(sim._energies),
        "snapshot": host_time(lambda: (sim._snapshot(), wp.synchronize_device(device))),
        "stats_read": host_time(lambda: (sim.scratch.stats_int.numpy(), sim.scratch.stats_float.numpy())),
    }
    out["host_seconds"] = host
    wp.synchronize_device(device)
    t0 = time.perf_counter()
    sim.step(steps)
    wp.synchronize_device(device)
    out["batch_seconds_per_step"] = (time.perf_counter() - t0) / steps
    print(json.dumps(out), flush=True)
    return out


def main(argv):
    path, sizes = argv[0], [int(float(s)) for s in argv[1:] if not s.startswith("--")]
    steps = 5
    if "--steps" in argv:
        steps = int(argv[argv.index("--steps") + 1])
        sizes = [s for s in sizes if s != steps]
    device = "cuda:0" if wp.get_cuda_device_count() else "cpu"
    res = {"device": wp.get_device(device).name, "copy_bandwidth": copy_bandwidth(device), "sizes": []}
    for n in sizes:
        res["sizes"].append(one_size(n, device, steps))
        with open(path, "w") as f:
            json.dump(res, f, indent=1)


if __name__ == "__main__":
    main(sys.argv[1:])
