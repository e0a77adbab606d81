"""Issue 12's GPU target: during the collapse of a large rod column, the share of steps
that reach the stopping tolerance within the cap, and the wall time per simulated second,
for several solver settings forked from one prepared packing at the moment the gate opens.

    python docs/gpu/collapse_target.py --device cuda:0 --grains 20000 --L0 0.4 --width 0.1 \
        --settle-max 0.4 --settings change:1e-3:100=0.3,law:1e-3:200=0.3,law:1e-3:200:gauss_seidel=0.05 \
        --json out.json

Each setting is STOP:TOL:MAX_ITER[:RELAXATION][:METHOD][@DT]=SECONDS (simulated seconds of
collapse from the gate opening; @DT: the fork's own time step, default the run's --dt, so
that a smaller step's cheaper problems can be weighed against its more steps). The main job's options (grains, L0, width, dt, ...) build
and settle the column with the main job's default solver and rest test. Wall time counts
steps only (no frames), synchronised on the device after each chunk of 50 steps.
"""

import json
import sys
import time

import numpy as np
import warp as wp

from grainwarp import collapse
from grainwarp.studies.speed_accuracy import parse_setting


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    settings, out = None, None
    for flag in ("--settings", "--json"):
        if flag in argv:
            i = argv.index(flag)
            val = argv[i + 1]
            del argv[i:i + 2]
            if flag == "--settings":
                settings = val
            else:
                out = val
    if settings is None:
        raise SystemExit("collapse_target: --settings STOP:TOL:CAP[:METHOD]=SECONDS,... is required")
    a = collapse.parse(argv + ["--overwrite"])  # the scene only: this script writes no run file
    sim, gate = collapse.build(a)
    rest_e = collapse.rest_energy(a.rest, [sim.model.templates[t].mass for t in sim.model.body_template], a.diameter)
    chunk = max(1, int(round(a.frame_every / a.dt)))
    run = dict(phase="settle", phase_start=0.0, frames=0, wall=0.0, gate=gate, t_settle=0.0, t_run=0.0)
    t0 = time.perf_counter()
    while run["phase"] == "settle":
        collapse.advance(sim, run, a, chunk, rest_e, gate)
    settle_wall = time.perf_counter() - t0
    rec = dict(device=str(sim.model.device), n_grains=sim.model.n_bodies, dt=a.dt, settle_time=run["t_settle"],
               settle_steps=run["settle_steps"], settle_wall=settle_wall, settings=[])
    print(f"settled {sim.model.n_bodies} grains in {run['t_settle']:.3f} s simulated, {settle_wall:.1f} s wall",
          flush=True)
    for item in settings.split(","):
        text, seconds = item.split("=")
        text, _, dt_text = text.partition("@")
        dt = float(dt_text) if dt_text else a.dt
        if not dt > 0:
            raise SystemExit(f"collapse_target: the time step of {item!r} must be > 0, got {dt_text}")
        solver = parse_setting(text)
        f = sim.fork(solver=solver, dt=dt)
        n = int(round(float(seconds) / dt))
        f.step(min(10, n))  # the fork's first steps record its graph
        wp.synchronize_device(f.model.device)
        done, wall = min(10, n), 0.0
        mass = float(np.sum(f.model.body_mass_host))
        rms = []  # the grains' rms speed sqrt(2 E_k / M) after each chunk (outside the timing)
        while done < n:
            k = min(50, n - done)
            t = time.perf_counter()
            f.step(k)
            wp.synchronize_device(f.model.device)
            wall += time.perf_counter() - t
            done += k
            rms.append(float(np.sqrt(2.0 * f.kinetic_energy() / mass)))
        st = f.stats.arrays()
        timed = slice(min(10, n), None)
        r = dict(setting=text, dt=dt, simulated=n * dt, steps=n, timed_steps=n - min(10, n), wall=wall,
                 wall_per_simulated_second=wall / ((n - min(10, n)) * dt),
                 converged_fraction=float(1.0 - np.mean(st["unconverged"])),
                 sweeps_mean=float(np.mean(st["iterations"])), sweeps_timed_mean=float(np.mean(st["iterations"][timed])),
                 law_residual_median=float(np.median(st["law_residual"])),  # in the steps' v_ref
                 law_residual_p99=float(np.quantile(st["law_residual"], 0.99)),
                 contacts_mean=float(np.mean(st["contacts"])), ill_posed=int(np.sum(st["ill_posed"])),
                 unresolved=int(np.sum(st["unresolved"])), kinetic_end=float(f.kinetic_energy()),
                 g_dt=9.81 * dt, v_ref_mean=float(np.mean(st["v_ref"])),
                 law_residual_gdt_median=float(np.median(st["law_residual"] * st["v_ref"] / (9.81 * dt))), rms_speed_per_chunk=rms,
                 law_residual=[float(x) for x in st["law_residual"]], iterations=[int(x) for x in st["iterations"]])
        rec["settings"].append(r)
        print(json.dumps({k: v for k, v in r.items() if not isinstance(v, list)}), flush=True)
        del f
    if out:
        with open(out, "w") as fh:
            json.dump(rec, fh, indent=1)


if __name__ == "__main__":
    main()
