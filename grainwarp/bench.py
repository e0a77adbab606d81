"""Benchmarks: per-stage microbenchmarks against the measured copy bandwidth, whole steps,
and the scaling of a packed rod column (`grainwarp bench`, JSON out).

Every stage is timed alone, in batches of calls between device synchronisations long
enough that the synchronisation does not dominate (median of the repeats, per call), on
the state of a packed column of rods (`scenes.packed_column`: rods of 5 spheres, every
neighbour a contact from the first step). Each stage's figure is set
against the bytes it must move at least (`STAGE_BYTES`: every array element the stage
reads or writes, counted once; per-body data counted once even where the kernel reads it
once per contact; hash-grid sort passes and cache reuse not counted) and against the
card's copy bandwidth measured in the same run (a large device-to-device `wp.copy`,
bytes read plus bytes written). Whole steps are run with a fixed 50 Jacobi sweeps
(tol = 0) for the settled column (gate closed) and for the first steps of its
collapse (gate open), and report steps/s, contact-iterations/s and simulated seconds per
wall second. The first step's time (kernel compilation and graph capture) is reported
apart.
"""

from __future__ import annotations

import json
import time
from dataclasses import replace

import numpy as np
import warp as wp

from . import stages
from .scenes import packed_column
from .simulation import Simulation, SolverSettings

F, I, V3, Q, M33, S6 = 4, 4, 12, 16, 36, 24  # bytes of float32, int32, vec3, quat, mat33, symmetric 3x3 (W, Ws)

# Least bytes per stage for (spheres S, bodies N, contacts C), 3D. Each term names arrays.
STAGE_BYTES = {
    # sphere_body, sphere_offset in; sphere_x out; body_x, body_q once per body
    "positions": lambda S, N, C: S * (I + V3 + V3) + N * (V3 + Q),
    # sphere_x in; sorted point ids and cell keys out (the sort's passes are not counted)
    "grid_build": lambda S, N, C: S * (V3 + 2 * I),
    # two passes over sphere_x, radius, body (count pass writes sphere_count); the scan;
    # the write pass writes sphere_a, partner, body_a, body_b, normal, gap, point, mu per contact
    "detection": lambda S, N, C: 2 * S * (V3 + F + I) + S * 3 * I + C * (4 * I + V3 + F + V3 + F),
    # inertia, inverse inertia, q, v, w in; v_free, w_free, world inverse inertia out
    "free_velocities": lambda S, N, C: N * (V3 + V3 + Q + 2 * V3 + 2 * V3 + M33),
    # body lists (count, fill, sort: body_a, body_b read, 2 list entries written and sorted;
    # entry slots written) and the warm-start entries (2 per contact) written;
    # prepare: body_a, body_b, normal, gap, point, warm-start lookup (sphere_a, partner,
    # prev start/count, prev partner, prev impulse) in; tangent, r_a, r_b, W, Ws, bias, P out;
    # x, v, w, inverse mass, world inverse inertia once per body
    "assembly": lambda S, N, C: (C * (2 * I + 2 * I + 2 * I + 2 * I + 2 * 2 * V3) + N * 3 * I
                                 + C * (2 * I + V3 + F + V3 + 2 * I + 2 * I + I + V3)
                                 + C * (V3 + 2 * V3 + 2 * S6 + F + V3) + N * (3 * V3 + F + M33)),
    # body_a, body_b, normal, tangent, r_a, r_b, Ws, mu, bias, P, slot_a, slot_b in; P, code
    # and the two sides' list entries (impulse, angular impulse) out; v, w once per body
    "sweep": lambda S, N, C: (C * (2 * I + 4 * V3 + S6 + 2 * F + V3 + 2 * I) + C * (V3 + I + 2 * 2 * V3)
                              + N * 2 * V3),
    # each body's run of entries (impulse, angular impulse; 2 per contact); per body start,
    # count, v_free, w_free, inverse mass, world inverse inertia in, v, w out
    "gather": lambda S, N, C: C * 2 * 2 * V3 + N * (2 * I + 2 * V3 + F + M33 + 2 * V3),
    # v, w, x, q in; x, q out
    "integrate": lambda S, N, C: N * (2 * V3 + 2 * (V3 + Q)),
}


# Which stage's output each array is ("holder.name" -> stage; a holder alone: all its
# arrays): the memory a stage adds to a run. Model, state and their batch snapshot are
# the scene itself; the warm start is what carries one step's impulses into the next.
STAGE_ARRAYS = {
    "grid.cells": "grid_build",
    "scratch.sphere_x": "positions", "scratch.grid_x": "positions",
    **{f"contacts.{k}": "detection" for k in ("sphere_count", "sphere_start", "sphere_a", "partner", "body_a",
                                            "body_b", "normal", "gap", "point", "mu", "count", "needed", "scene")},
    "scratch.v_free": "free_velocities", "scratch.w_free": "free_velocities", "scratch.inv_I_world": "free_velocities",
    **{f"contacts.{k}": "assembly" for k in ("tangent", "r_a", "r_b", "W", "Ws", "bias", "roll", "body_count",
                                           "body_start", "body_fill", "body_list", "slot_a", "slot_b")},
    **{f"contacts.{k}": "sweep" for k in ("P", "code", "P_accepted", "M", "MX", "entry_f", "entry_tau")},
    **{f"contacts.{k}": "warm_start" for k in ("prev_sphere_start", "prev_sphere_count", "prev_partner",
                                             "prev_P_world", "prev_M_world")},
    "snapshot_warm": "warm_start",
    "model": "scene", "state": "scene", "snapshot": "scene",
    "energy": "checks",  # the energy check's device sums (`grainwarp.energy`)
}


def memory_by_stage(sim, host: bool = False) -> dict:
    """`Simulation.memory_by_array` summed by the stage whose output each array is
    (`STAGE_ARRAYS`; the rest of the scratch: "solver"): bytes per stage."""
    out = {}
    for key, n in sim.memory_by_array(host).items():
        stage = STAGE_ARRAYS.get(key) or STAGE_ARRAYS.get(key.split(".")[0])
        if stage is None and key.startswith("contacts.color"):
            stage = "coloring"  # method="gauss_seidel" (no entries otherwise)
        if stage is None:
            stage = "solver" if key.startswith("scratch.") else "other"
        out[stage] = out.get(stage, 0) + n
    return out


def copy_bandwidth(device, mib: int = 1024, reps: int = 10) -> float:
    """Device-to-device copy bandwidth in bytes/s (read + write), median of reps."""
    n = mib * (1 << 20) // 4
    with wp.ScopedDevice(device):
        a = wp.zeros(n, dtype=float)
        b = wp.zeros(n, dtype=float)
    t = _median_time(lambda: wp.copy(b, a), device, reps)
    return 2.0 * n * 4 / t


def _median_time(fn, device, reps: int, warmup: int = 2, min_batch_seconds: float = 2e-3) -> float:
    """Median time of one call of fn. Calls are timed in batches between device
    synchronisations, each batch long enough (min_batch_seconds) that the cost of the
    synchronisation and the host's timer do not dominate a microsecond kernel: a batch of
    one call for stages of milliseconds, up to 200 calls for the smallest."""
    for _ in range(warmup):
        fn()
    wp.synchronize_device(device)
    t0 = time.perf_counter()
    fn()
    wp.synchronize_device(device)
    one = time.perf_counter() - t0
    batch = int(np.clip(np.ceil(min_batch_seconds / max(one, 1e-9)), 1, 200))
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        for _ in range(batch):
            fn()
        wp.synchronize_device(device)
        ts.append((time.perf_counter() - t0) / batch)
    return float(np.median(ts))


def _counts(sim):
    return sim.model.n_spheres, sim.model.n_bodies, int(sim.contacts.count.numpy()[0])


STAGES = {  # stage name -> (stage function, what it loops over)
    "positions": (stages.sphere_positions, "spheres"),
    "grid_build": (stages.build_grid, "spheres"),
    "detection": (stages.find_contacts, "spheres"),
    "free_velocities": (stages.free_velocities, "bodies"),
    "assembly": (stages.prepare_contacts, "contacts"),
    "sweep": (stages.sweep, "contacts"),
    "gather": (stages.gather, "bodies"),
    "integrate": (stages.integrate, "bodies"),
}


STEP_REST = (stages.clear_step_stats, stages.reference_velocity, stages.contact_stats, stages.save_warm_start,
             stages.body_stats)
STEP_STAGES = ("positions", "grid_build", "detection", "free_velocities", "assembly", "integrate")


def step_from_stages(st: dict, sweeps: int) -> float:
    """A step's device time summed from `stage_times`: each stage once, sweeps x (one
    iteration + its convergence check), and the rest of the step (`step_rest`; older
    JSONs, without it, give the stages and iterations alone). The whole step's time
    beyond this is the host's work between batches and the launches' gaps."""
    t = sum(st[k]["seconds"] for k in STEP_STAGES) + sweeps * st["iteration_gather"]["seconds"]
    if "step_rest" in st:
        t += st["step_rest"]["seconds"] + sweeps * st["check_convergence"]["seconds"]
    return t


def stage_times(sim: Simulation, reps: int = 10, bandwidth: float | None = None) -> dict:
    """Median time of each stage alone on the simulation's current state."""
    dev = sim.device
    snap = sim.state.numpy()
    args = sim.stage_args
    sim.scratch.scatter_buffers(sim.model)
    S, N, C = _counts(sim)
    items_of = {"spheres": S, "bodies": N, "contacts": C}
    out = {}
    for name, (fn, over) in STAGES.items():
        if name in ("sweep", "gather"):
            stages.begin_solve(*args)
        t = _median_time(lambda: fn(*args), dev, reps)
        nbytes = STAGE_BYTES[name](S, N, C)
        items = items_of[over]
        out[name] = dict(seconds=t, items=int(items), items_per_second=items / t, bytes=int(nbytes),
                         bytes_per_second=nbytes / t,
                         fraction_of_copy=(nbytes / t / bandwidth) if bandwidth else None)
    # one whole iteration both ways: sweep + gather against scatter sweep + apply
    stages.begin_solve(*args)
    out["iteration_gather"] = dict(seconds=_median_time(lambda: (stages.sweep(*args), stages.gather(*args)), dev, reps))
    out["iteration_atomic"] = dict(seconds=_median_time(lambda: stages.scatter_iteration(*args), dev, reps))
    # the rest of a step, which no stage above times: one convergence check per sweep, and
    # once a step the statistics' clear, the reference velocity, the contact and body
    # statistics and the warm start's save (the clock's advance, 1 thread, left out: it
    # would move the run's clock)
    out["check_convergence"] = dict(seconds=_median_time(lambda: stages.check_convergence(*args), dev, reps))
    out["step_rest"] = dict(seconds=_median_time(lambda: [f(*args) for f in STEP_REST], dev, reps))
    # detection in sphere order instead of cell order
    in_sphere_order = replace(sim.settings, cell_order=0)
    out["detection_sphere_order"] = dict(seconds=_median_time(
        lambda: stages.find_contacts(sim.model, sim.state, sim.contacts, sim.scratch, in_sphere_order), dev, reps))
    _restore_state(sim, snap)
    return out


def _restore_state(sim, snap):
    st = sim.state
    st.body_x.assign(snap["x"])
    st.body_q.assign(snap["q"])
    st.body_v.assign(snap["v"])
    st.body_w.assign(snap["w"])
    st.body_L.assign(snap["L"])


def step_rate(sim: Simulation, steps: int) -> dict:
    """Whole steps (CUDA graph on a GPU): steps/s, contact-iterations/s, simulated s per wall s."""
    n0 = len(sim.stats)
    wp.synchronize_device(sim.device)
    t0 = time.perf_counter()
    sim.step(steps)
    wp.synchronize_device(sim.device)
    wall = time.perf_counter() - t0
    a = sim.stats.arrays()
    ci = float(np.sum(a["contacts"][n0:].astype(np.float64) * a["iterations"][n0:]))
    return dict(steps=steps, wall_seconds=wall, steps_per_second=steps / wall, contact_iterations_per_second=ci / wall,
                simulated_per_wall=steps * sim.dt / wall, contacts_mean=float(a["contacts"][n0:].mean()),
                iterations_mean=float(a["iterations"][n0:].mean()))


LAYER_RODS = 40  # the bench column's rods across (packed_column's width_rods) up to TALLEST_GRAINS
TALLEST_GRAINS = 10_000_000  # 5,000 layers of 50 x 40 rods: 25.5 m tall


def bench_width_rods(n_grains: int) -> int:
    """Rods across the bench column's layers. Up to 10^7 rods the layer is 50 x 40 rods (the
    column of every earlier figure: at 10^7 it stands 25.5 m tall, where float32 positions
    are 1.9e-6 m apart, 0.076 % of a sphere radius); above, the layer widens by whole
    multiples of 40 so that the column stays within that height and inside the guards'
    0.1 % rule (a 2 x 10^7-rod column 51 m tall broke it: 0.15 %)."""
    return LAYER_RODS * max(1, -(-int(n_grains) // TALLEST_GRAINS))


def run_size(n_grains: int, device, sweeps: int = 50, steps: int = 20, reps: int = 10, bandwidth=None,
             shuffle: bool = False, seed: int = 0) -> dict:
    """Build a packed column of n_grains rods on `device`, warm it up, time its stages and
    its whole steps settled (gate closed) and collapsing (gate open)."""
    dev = wp.get_device(device)
    free0 = dev.free_memory if dev.is_cuda else None
    t0 = time.perf_counter()
    b, walls, geo = packed_column(n_grains, width_rods=bench_width_rods(n_grains), seed=seed, shuffle=shuffle)
    model = b.finalize(dev, overlap_tol=float("inf"))
    build = time.perf_counter() - t0
    # a first guess near the packed column's 1.7 contacts per sphere (it regrows if short):
    # at 10^7 rods the guess and the fitted buffers could not be held side by side
    sim = Simulation(model, dt=2e-4, solver=SolverSettings(tol=0.0, max_iter=sweeps, stop="change"),
                     capacity=int(2.2 * model.n_spheres) + 64)
    t0 = time.perf_counter()
    sim.step(1)
    wp.synchronize_device(dev)
    first = time.perf_counter() - t0
    if sim.contacts.capacity > 1.05 * sim.fitted_capacity():
        sim.fit_capacity()  # the buffers sized from the contacts measured (as the main job does once settled)
    t0 = time.perf_counter()
    sim.step(2)
    wp.synchronize_device(dev)
    capture = time.perf_counter() - t0
    settled = step_rate(sim, steps)
    print(f"  {n_grains} rods settled: {settled['steps_per_second']:.3f} steps/s, arrays "
          f"{sim.allocated_bytes() / 2**30:.2f} GiB ({sim.allocated_bytes() / n_grains * 1e6 / 2**30:.2f} GiB per "
          f"million), {int(sim.contacts.count.numpy()[0])} contacts (capacity {sim.contacts.capacity}); build "
          f"{build:.1f} s, first step {first:.1f} s", flush=True)  # what a run cut during the stages keeps
    stages = stage_times(sim, reps, bandwidth)
    sim.remove_wall(walls["gate"])
    collapsing = step_rate(sim, steps)
    resorted = None
    if shuffle:  # the same collapse re-sorted by cell (`Simulation.reorder`): back to lattice speed?
        wp.synchronize_device(dev)
        t0 = time.perf_counter()
        sim.reorder()
        t_sort = time.perf_counter() - t0
        sim.step(2)  # re-capture
        resorted = dict(reorder_seconds=t_sort, collapsing=step_rate(sim, steps), stages=stage_times(sim, reps, bandwidth))
    mem = (free0 - dev.free_memory) if dev.is_cuda else None
    S, N, C = _counts(sim)
    from_stages = step_from_stages(stages, sweeps)
    return dict(n_grains=n_grains, n_spheres=S, contacts=C, capacity=sim.contacts.capacity, shuffled=shuffle,
                allocated_bytes=sim.allocated_bytes(), memory_bytes=sim.memory_bytes(),
                memory_by_stage=memory_by_stage(sim),
                host_memory_bytes=sim.memory_bytes(host=True),
                geometry={k: float(v) for k, v in geo.items()}, build_seconds=build, first_step_seconds=first,
                graph_capture_seconds=capture, device_memory_bytes=mem, settled=settled, collapsing=collapsing,
                stages=stages, sweeps_per_step=sweeps, resorted=resorted, step_from_stages_seconds=from_stages,
                whole_over_stages=1.0 / (settled["steps_per_second"] * from_stages))


def reproducibility(device, n_grains: int = 10000, steps: int = 50) -> dict:
    """Run the same packed-column collapse twice per accumulation mode on one device and
    compare the final states bit for bit; also time both modes' whole steps."""
    out = {}
    for acc in ("gather", "atomic"):
        finals, rates = [], []
        for _ in range(2):
            b, walls, _ = packed_column(n_grains)
            sim = Simulation(b.finalize(device, overlap_tol=float("inf")), dt=2e-4,
                             solver=SolverSettings(tol=1e-3, max_iter=100, accumulate=acc, stop="change"))
            sim.remove_wall(walls["gate"])
            sim.step(5)
            rates.append(step_rate(sim, steps))
            finals.append(sim.state.numpy())
        same = all(np.array_equal(finals[0][k], finals[1][k]) for k in ("x", "q", "v", "w"))
        diff = float(np.abs(finals[0]["x"] - finals[1]["x"]).max())
        out[acc] = dict(bit_identical=bool(same), max_position_difference=diff,
                        steps_per_second=float(np.median([r["steps_per_second"] for r in rates])),
                        iterations_mean=rates[0]["iterations_mean"])
    return out


def compile_seconds(device) -> float:
    """Time to load every grainwarp kernel module on the device: NVRTC/C++ compilation
    when Warp's kernel cache is cold, a cache load when it is warm (both say so in Warp's
    'Module ... load ... took' lines)."""
    import importlib

    t0 = time.perf_counter()
    for name in ("bodies", "detection", "contact_frame", "body_contacts", "jacobi", "scatter"):
        wp.load_module(importlib.import_module(f"grainwarp.kernels.{name}"), device=device)
    wp.synchronize_device(device)
    return time.perf_counter() - t0


def main(device="cpu", sizes=(1000, 10000), sweeps=50, steps=20, reps=10, out=None, shuffle_at=(), seed=0,
         repro_n=0):
    dev = wp.get_device(device)
    t_compile = compile_seconds(dev)
    bw = copy_bandwidth(dev)
    res = dict(device=str(dev), name=dev.name if hasattr(dev, "name") else str(dev), copy_bandwidth=bw,
               compile_seconds=t_compile,
               warp=wp.config.version, date=time.strftime("%Y-%m-%d"), sizes=[])
    print(f"{res['name']}: copy bandwidth {bw / 1e9:.0f} GB/s (read + write); kernel modules loaded in "
          f"{t_compile:.2f} s (compiled if the kernel cache was cold)", flush=True)
    for n in sizes:
        for shuffle in ((False, True) if n in shuffle_at else (False,)):
            r = run_size(int(n), dev, sweeps, steps, reps, bw, shuffle, seed)
            res["sizes"].append(r)
            _print(r, bw)
            if out:
                with open(out, "w") as f:
                    json.dump(res, f, indent=1)
    if repro_n:
        res["reproducibility"] = reproducibility(dev, repro_n)
        for k, v in res["reproducibility"].items():
            print(f"{k:6s}: bit-identical reruns {v['bit_identical']}, max |dx| {v['max_position_difference']:.3g}, "
                  f"{v['steps_per_second']:.1f} steps/s ({v['iterations_mean']:.1f} sweeps/step)")
        if out:
            with open(out, "w") as f:
                json.dump(res, f, indent=1)
    return res


def _print(r, bw):
    print(f"\n{r['n_grains']} rods{' (shuffled numbering)' if r['shuffled'] else ''}: {r['n_spheres']} spheres, "
          f"{r['contacts']} contacts; build {r['build_seconds']:.1f} s, first step {r['first_step_seconds']:.1f} s, "
          f"arrays {r['allocated_bytes'] / 2**30:.2f} GiB (contact capacity {r['capacity']:,})")
    mem = r.get("memory_bytes", {})
    print("  memory per rod: " + ", ".join(f"{k} {v / r['n_grains']:.0f} B" for k, v in mem.items())
          + f"; {r['allocated_bytes'] / r['n_grains'] * 1e6 / 2**30:.2f} GiB per million rods")
    if r.get("memory_by_stage"):
        print("  memory per stage, per rod: " + ", ".join(f"{k} {v / r['n_grains']:.0f} B"
                                                        for k, v in r["memory_by_stage"].items()))
    for k in ("settled", "collapsing"):
        s = r[k]
        print(f"  {k:10s}: {s['steps_per_second']:8.2f} steps/s, {s['contact_iterations_per_second']:.3g} "
              f"contact-iterations/s, {s['simulated_per_wall']:.4f} simulated s per wall s")
    if r.get("step_from_stages_seconds"):
        print(f"  step from its stages: {1e3 * r['step_from_stages_seconds']:.2f} ms; the whole settled step "
              f"{1e3 / r['settled']['steps_per_second']:.2f} ms ({r['whole_over_stages']:.2f} x: the rest is the "
              "host's work between batches and the launches' gaps)")
    if r.get("resorted"):
        s = r["resorted"]
        print(f"  re-sorted by cell in {s['reorder_seconds']:.2f} s: collapsing {s['collapsing']['steps_per_second']:.2f} "
              f"steps/s; sweep {1e6 * s['stages']['sweep']['seconds']:.1f} us, gather "
              f"{1e6 * s['stages']['gather']['seconds']:.1f} us, detection {1e6 * s['stages']['detection']['seconds']:.1f} us")
    for name, s in r["stages"].items():
        extra = ""
        if s.get("bytes"):
            extra = f"  {s['bytes'] / 1e6:9.2f} MB  {s['bytes_per_second'] / 1e9:7.1f} GB/s  {100 * s['fraction_of_copy']:5.1f} % of copy"
        print(f"  {name:24s} {1e6 * s['seconds']:10.1f} us{extra}")
