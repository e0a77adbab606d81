"""A million rods collapsing on one GPU.

    grainwarp study million --device cuda:0 [--grains 1000000] [--steps 500]
        [--solver fixed|default] [--reorder-every N] [--halo-slabs 2,4,8]

A packed column of rods of aspect 3 with 5 spheres each (`scenes.packed_column`: 50 x 40
rods per layer, 500 layers, 0.77 m x 0.20 m x 2.55 m) is released at t = 0 (gate open)
and run for --steps steps of 2e-4 s with a fixed number of Jacobi sweeps per step (50 by
default; --tol > 0 lets the solver stop earlier). Reports the build time, device memory,
the time per step over each chunk, and the front position, and writes a JSON file and a
side view (PNG) of a subsample. --solver default runs the engine's default solver instead
(`SolverSettings()`: the law-residual stop at tol 1e-3, at most 200 sweeps): the time to an
answer at the default accuracy. --reorder-every N re-sorts the grains by cell every N
steps (`Simulation.reorder`). --halo-slabs: at the end of each chunk, the halos of a slab
decomposition into that many equal-count slabs along x (`grainwarp.decomposition`), the
measured input of docs/scaling.md.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np
import warp as wp

from ..checks import Parser
from ..scenes import packed_column
from ..simulation import Simulation, SolverSettings


def main(argv=None):
    p = Parser(prog="grainwarp study million", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--grains", type=int, default=1_000_000)
    p.add_argument("--steps", type=int, default=500)
    p.add_argument("--chunk", type=int, default=100)
    p.add_argument("--sweeps", type=int, default=50)
    p.add_argument("--tol", type=float, default=0.0, help="0: always the full --sweeps")
    p.add_argument("--solver", choices=("fixed", "default"), default="fixed",
                   help="fixed: --sweeps sweeps (--tol); default: SolverSettings()")
    p.add_argument("--reorder-every", type=int, default=0, help="re-sort the grains by cell every N steps (0: never)")
    p.add_argument("--halo-slabs", default="", help="slab counts whose halos are measured per chunk, e.g. 2,4,8")
    p.add_argument("--wall-limit", type=float, default=0.0,
                   help="wall seconds since the study started (scene, build and first step included): no chunk "
                        "starts that, at the last chunk's duration (halos and re-sort included), would end past "
                        "it (the first always runs), so the results are written inside a job's time limit "
                        "(0: run every step)")
    p.add_argument("--device", default="cuda:0")
    p.add_argument("--out", default="results/million")
    a = p.parse_args(argv)
    os.makedirs(a.out, exist_ok=True)
    t_start = time.perf_counter()
    dev = wp.get_device(a.device)
    free0 = dev.free_memory if dev.is_cuda else 0
    t0 = time.perf_counter()
    b, walls, geo = packed_column(a.grains)
    t_scene = time.perf_counter() - t0
    t0 = time.perf_counter()
    model = b.finalize(dev, overlap_tol=float("inf"))
    wp.synchronize_device(dev)
    t_final = time.perf_counter() - t0
    solver = SolverSettings() if a.solver == "default" else SolverSettings(tol=a.tol, max_iter=a.sweeps, stop="change")
    slabs = [int(t) for t in a.halo_slabs.split(",") if t.strip()]
    sim = Simulation(model, dt=2e-4, solver=solver, capacity=3 * model.n_spheres)
    sim.remove_wall(walls["gate"])
    t0 = time.perf_counter()
    sim.step(1)
    wp.synchronize_device(dev)
    t_first = time.perf_counter() - t0
    sim.fit_capacity()
    chunks = []
    reorder_wall = 0.0
    done = 1
    last = 0.0  # the last chunk's whole wall time (stepping, re-sort, halos, writing)
    while done < a.steps and not (a.wall_limit and chunks and time.perf_counter() - t_start + last > a.wall_limit):
        t_chunk = time.perf_counter()
        k = min(a.chunk, a.steps - done)
        t0 = time.perf_counter()
        sim.step(k)
        wp.synchronize_device(dev)
        wall = time.perf_counter() - t0
        if a.reorder_every and (done + k) // a.reorder_every > done // a.reorder_every:
            t1 = time.perf_counter()
            sim.reorder()
            reorder_wall += time.perf_counter() - t1
        done += k
        st = sim.state.numpy()
        s = sim.stats.summary(last=k)
        chunks.append(dict(steps=done, time=sim.time, wall=wall, seconds_per_step=wall / k,
                           contacts=s["contacts_mean"], sweeps=s["iterations_mean"], residual=s["residual_max"],
                           front=float(st["x"][:, 0].max()), unresolved=s["path_unresolved"],
                           max_sweeps=int(sim.stats.iterations[-k:].max()),
                           capped=float(np.mean(sim.stats.iterations[-k:] >= solver.max_iter))))
        if slabs:
            from ..decomposition import slab_halos

            ca = sim.contact_arrays(("body_a", "body_b"))
            chunks[-1]["halos"] = [slab_halos(st["x"][:, 0], ca["body_a"], ca["body_b"], n) for n in slabs]
            print("  halos: " + ", ".join(f"{h['n_slabs']} slabs: {h['halo_max']} grains, "
                                          f"{h['bytes_per_sweep_max'] / 1e6:.2f} MB/sweep" for h in chunks[-1]["halos"]))
        c = chunks[-1]
        print(f"step {done:5d}  t = {c['time']:.4f} s  {c['seconds_per_step'] * 1e3:7.1f} ms/step "
              f"({1 / c['seconds_per_step']:.2f} steps/s)  {c['contacts']:.3g} contacts  {c['sweeps']:.0f} sweeps  "
              f"front {(c['front'] - geo['L0']) / geo['L0']:+.3f} L0", flush=True)
        with open(os.path.join(a.out, "million_chunks.json"), "w") as f:  # what a cut run keeps
            json.dump(dict(device=dev.name, grains=a.grains, solver=a.solver, chunks=chunks), f, indent=1)
        last = time.perf_counter() - t_chunk
    mem = (free0 - dev.free_memory) if dev.is_cuda else None
    alloc = sim.allocated_bytes()
    steady = chunks[1:] or chunks
    res = dict(device=dev.name, grains=a.grains, spheres=model.n_spheres, geometry={k: float(v) for k, v in geo.items()},
               scene_seconds=t_scene, finalize_seconds=t_final, first_step_seconds=t_first, device_memory_bytes=mem,
               allocated_bytes=alloc, contact_capacity=sim.contacts.capacity,
               sweeps_per_step=a.sweeps, tol=a.tol, steps=done, solver=a.solver, reorder_every=a.reorder_every,
               reorder_seconds=reorder_wall, simulated_seconds=sim.time,
               wall_seconds=float(sum(c["wall"] for c in chunks)),
               seconds_per_step=float(np.median([c["seconds_per_step"] for c in steady])), chunks=chunks)
    res["steps_per_second"] = 1.0 / res["seconds_per_step"]
    # the timed chunks' steps (all but the first, untimed step) over their wall time and the re-sorts'
    res["simulated_per_wall"] = (done - 1) * sim.dt / (res["wall_seconds"] + reorder_wall)
    print(f"{a.grains} rods, {model.n_spheres} spheres on {dev.name}: scene {t_scene:.1f} s + finalize {t_final:.1f} s, "
          f"first step {t_first:.1f} s, arrays {alloc / 2**30:.2f} GiB (device memory used {mem / 2**30 if mem else float('nan'):.2f} GiB), "
          f"{res['steps_per_second']:.2f} steps/s (" + (f"{a.sweeps} sweeps/step" if a.solver == "fixed" else
          "the default solver") + f"), {res['simulated_per_wall']:.4f} simulated s per wall s")
    with open(os.path.join(a.out, "million.json"), "w") as f:
        json.dump(res, f, indent=1)
    # side view of a subsample of spheres
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    st = sim.state_in_build_order()  # model's numbering (re-sorted runs)
    sx = model.sphere_world(st["x"], st["q"])
    pick = np.random.default_rng(0).choice(len(sx), size=min(len(sx), 200_000), replace=False)
    fig, ax = plt.subplots(figsize=(10, 5))
    ax.scatter(sx[pick, 0] / geo["L0"], sx[pick, 2] / geo["L0"], s=0.05, c=sx[pick, 1], cmap="viridis", lw=0)
    ax.set_aspect("equal")
    ax.set_xlabel("x / L0")
    ax.set_ylabel("z / L0")
    ax.set_title(f"{a.grains} rods at t = {sim.time:.3f} s ({done} steps)", fontsize=9)
    fig.savefig(os.path.join(a.out, "million.png"), dpi=110)
    plt.close(fig)
    print(f"wrote {a.out}/million.json and million.png")
    return res

