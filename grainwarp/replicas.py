"""`grainwarp collapse --replicas N`: the main job's column N times, with seeds seed,
seed + 1, ..., as the scenes of one ensemble stepped together (`scenes.column_ensemble`;
each scene runs bit for bit as it would alone: docs/method.md, "Ensembles").

Each replica settles, has its own gate opened once it is at rest (or at --settle-max), and
runs until it is at rest again (or --run-max after its gate opened): the main job's test
(`mainjob.phase_end`), taken at every frame. The run goes on until every replica is done.

Output (OUT.h5, through `io.RunWriter`; the layout of the main job's file, plus):

    /frames/replica_front, replica_height, replica_a, replica_phase   (n_frames, N) per
        replica: front (L - L0) / L0, height H / L0, the P(theta) fit's a, and its phase
        (0 settling, 1 collapsing, 2 done) at each frame
    /frames/replica_profile    (n_frames, N, bins) the deposit's height h(x) / L0 over
        x / L0 in [0, PROFILE_X) (the highest sphere top per bin; 0 where empty)
    /replicas/<measure>        (N,) each replica's results (runout, H_inf_over_L0, H0_over_L0,
        front_on_glued_floor (1, 0; NaN on a smooth floor),
        packing_fraction, times, the gate's opening time t_gate, orientation fits, the deposit's
        network measures, seed)
    /replicas/x_done, q_done   (n_bodies, ...) each replica's grains when it was done (the
        state `grainwarp collapse --seed` of that replica's seed ends with, bit for bit)
    /results                   attrs: <measure>_mean, _std, _sem over the replicas
    /model/scene_shift         (N, 3) where ParaView shows each replica (scene k moved by
        k x 1.25 widths across the channel; 2D: k x 3 L0 in depth), /frames/x and /final unmoved
    /model/scene_body_start    (N + 1,) replica k's grains are bodies [s_k, s_k+1)

Checkpoints as the main job's (OUT.ckpt.h5, every --checkpoint-every frames and when
stopped at a frame): `--resume` goes on from the last one with every replica's phase,
results so far and finished state, and ends with the bits of the run never stopped.
"""

from __future__ import annotations

import json
import os
import time

import numpy as np

from . import analysis, runplots
from .checks import InputError
from .ensemble import spread
from .io import RunWriter
from .scenes import column_ensemble
from .signals import Interrupts

PROFILE_BINS = 128
PROFILE_X = 16.0  # the profile's range in L0
MEASURES = ("runout", "H_inf_over_L0", "H0_over_L0", "packing_fraction", "t_settle", "t_run",
            "orientation_a_settled", "orientation_theta_star_settled", "orientation_a_final",
            "orientation_theta_star_final", "orientation_a_in_plane_settled", "orientation_a_in_plane_final",
            "orientation_theta_star_in_plane_final", "axes_out_of_plane_settled", "axes_out_of_plane_final",
            "z_final", "z_no_rattlers_final", "fabric_anisotropy_final",
            "sliding_fraction_final", "surface_angle_final", "at_rest", "deposit_at_rest", "front_on_glued_floor",
            "lone_moving_grains")


def profile(x: np.ndarray, r: np.ndarray, L0: float) -> np.ndarray:
    """h(x) / L0: the highest sphere top in each of PROFILE_BINS bins of x / L0 over
    [0, PROFILE_X) (0 where no sphere centre falls)."""
    return runplots.profile(x, r, L0, PROFILE_BINS, PROFILE_X)


def shifts(a, n: int) -> np.ndarray:
    s = np.zeros((n, 3))
    if a.dim == 3:
        s[:, 1] = 1.25 * a.width * np.arange(n)
    else:
        s[:, 2] = 3.0 * a.L0 * np.arange(n)
    return s


def run(a, defaults: dict) -> dict:
    """The replicas' run (a: `collapse.parse` options with a.replicas > 1; defaults: the
    options' defaults, for --resume: `collapse.option_defaults`); returns the results
    dictionary (summary) and writes a.out."""
    from . import mainjob

    n = a.replicas
    if getattr(a, "reorder_every", 0):
        raise InputError(f"reorder_every = {a.reorder_every}: re-sorting runs a single column (replicas = 1); "
                         f"with replicas = {n} leave it at 0")
    seeds = [a.seed + k for k in range(n)]
    ckpt = mainjob.checkpoint_path(a.out)
    if a.resume:
        sim, run = mainjob.resume(a, ckpt, defaults)
        if run.get("replicas") != n:
            raise InputError(f"--resume: the checkpoint {ckpt!r} is not of a run of {n} replicas")
        model = sim.model
        walls = run["walls"]
        x_done, q_done = (np.array(sim.checkpoint_extra[k]) for k in ("x_done", "q_done"))
    else:
        builder, walls = column_ensemble(mainjob.column_setup(a), seeds)
        model = builder.finalize(a.device)
        sim = mainjob.simulation(a, model)
        st = sim.state.numpy()
        x_done, q_done = np.zeros_like(st["x"]), np.zeros_like(st["q"])
        run = dict(replicas=n, walls=walls, phase=[0] * n, start=[0.0] * n, rec=[dict(seed=s) for s in seeds],
                   frames=0, frame_step=-1, wall=0.0)
    r = model.sphere_radius.numpy()
    rest = [mainjob.rest_energy(a.rest, mainjob.free_masses(model, model.scene_bodies(k)), a.diameter) for k in range(n)]
    chunk = max(1, int(round(a.frame_every / a.dt)))
    phase = np.array(run["phase"], np.int64)  # 0 settle, 1 collapse, 2 done
    start = np.array(run["start"], np.float64)
    rec = run["rec"]
    lifts = run.setdefault("lifts", [{} for _ in range(n)])  # each replica's lifted gate
    params = {k: v for k, v in vars(a).items()}
    params.update(n_spheres_total=model.n_spheres, n_scenes=n)
    series = {"replica_front": (n,), "replica_height": (n,), "replica_a": (n,), "replica_phase": (n,),
              "replica_profile": (n, PROFILE_BINS)}
    try:
        from tqdm import tqdm

        bar = tqdm(total=None, unit="step", disable=a.quiet, desc=f"{n} replicas", initial=sim.steps_done)
    except ImportError:  # pragma: no cover
        bar = None

    def checkpoint():
        run.update(phase=phase.tolist(), start=start.tolist(), rec=rec, wall=time.perf_counter() - t0)
        sim.save_checkpoint(ckpt, extra={"args": json.dumps(vars(a)), "run": json.dumps(run, default=float),
                                         "x_done": x_done, "q_done": q_done})

    def measure(st):
        out = dict(front=np.zeros(n), height=np.zeros(n), a=np.zeros(n), profile=np.zeros((n, PROFILE_BINS)), ext=[])
        sx = model.sphere_world(st["x"], st["q"])
        for k in range(n):
            g = mainjob.free_grains(model, st, k, r, sx)  # a glued floor's grains left out
            ext = analysis.deposit_extent(g["x"], g["r"])
            fit = analysis.fit_orientation(analysis.orientation_angles(g["axes"]))
            out["front"][k] = (ext["front"] - a.L0) / a.L0
            out["height"][k] = ext["height"] / a.L0
            out["a"][k] = fit["a"]
            out["profile"][k] = profile(g["x"], g["r"], a.L0)
            out["ext"].append((ext, fit, analysis.orientation_in_plane(g["axes"]), g))
        return out

    t0 = time.perf_counter() - run["wall"]
    with Interrupts() as stop, RunWriter(a.out, model, params, shift=shifts(a, n), series=series,
                                         resume=run["frames"] if a.resume else None) as out:
        def frame(st, m):
            with stop.critical():
                out.frame(st, sim.steps_done, sim.scratch.wall_remove_at.numpy(), None,
                          series={"replica_front": m["front"], "replica_height": m["height"], "replica_a": m["a"],
                                  "replica_phase": phase.astype(np.float64), "replica_profile": m["profile"]})
                run["frames"], run["frame_step"] = out.frames, sim.steps_done
                if a.checkpoint_every and out.frames % a.checkpoint_every == 0:
                    checkpoint()

        try:
            if not a.resume:
                st = sim.state.numpy()
                frame(st, measure(st))
            while (phase < 2).any():
                stop.check()
                sim.step(chunk)
                for k in range(n):
                    mainjob.lift_step(a, sim, walls[k], lifts[k])
                st = sim.state.numpy()
                m = measure(st)
                ke = sim.scene_kinetic_energies()
                lone = mainjob.lone_grains(sim)
                for k in np.flatnonzero(phase < 2):
                    t_max = a.settle_max if phase[k] == 0 else a.run_max
                    rt = mainjob.rest_test(sim, a.rest, a.diameter, ke[k], rest[k], model.scene_bodies(k), st, lone)
                    at_rest, over = mainjob.phase_end(sim.time - start[k], rt["kinetic"], rt["threshold"], t_max, a.dt)
                    if not over:
                        continue
                    ext, fit, plane, g = m["ext"][k]
                    elapsed = sim.time - start[k]
                    if phase[k] == 0:
                        H0 = ext["height"]
                        rec[k].update(t_settle=elapsed, H0_over_L0=H0 / a.L0, settled_at_rest=bool(at_rest),
                                      packing_fraction=mainjob.packing_fraction(a, model, H0, model.scene_bodies(k)),
                                      orientation_a_settled=fit["a"], orientation_theta_star_settled=fit["theta_star"],
                                      orientation_a_in_plane_settled=plane["a"],
                                      axes_out_of_plane_settled=plane["out_of_plane"])
                        lifts[k] = mainjob.open_gate(a, sim, walls[k])
                        phase[k], start[k] = 1, sim.time
                        rec[k]["t_gate"] = sim.time
                    else:
                        net = analysis.device_network_measures(sim)[k]
                        rec[k].update(surface_angle_final=analysis.surface_angle(g["x"], g["r"], front=ext["front"])["angle"])
                        on_floor = ext["front"] <= (a.floor_length or 12.0 * a.L0) if a.floor == "glued" else np.nan
                        rec[k].update(t_run=elapsed, runout=(ext["front"] - a.L0) / a.L0, front_on_glued_floor=on_floor,
                                      H_inf_over_L0=ext["height"] / a.L0, at_rest=bool(at_rest),
                                      lone_moving_grains=rt["lone_moving"],
                                      deposit_at_rest=mainjob.deposit_rest(
                                          model, st, g, ext["front"], a.rest, a.diameter, beyond=ext["beyond"],
                                          alone=rt["moving"] if rt["left_out"] else None)["at_rest"],
                                      orientation_a_final=fit["a"], orientation_theta_star_final=fit["theta_star"],
                                      orientation_a_in_plane_final=plane["a"],
                                      orientation_theta_star_in_plane_final=plane["theta_star"],
                                      axes_out_of_plane_final=plane["out_of_plane"],
                                      **{f"{q}_final": float(net[q]) for q in
                                         ("z", "z_no_rattlers", "fabric_anisotropy", "sliding_fraction")})
                        phase[k] = 2
                        bo = model.scene_bodies(k)
                        x_done[bo], q_done[bo] = st["x"][bo], st["q"][bo]
                frame(st, m)
                if bar is not None:
                    bar.update(chunk)
                    bar.set_postfix(t=f"{sim.time:.3f}", settling=int((phase == 0).sum()),
                                    collapsing=int((phase == 1).sum()))
        except (KeyboardInterrupt, FloatingPointError) as e:
            if bar is not None:
                bar.close()
            with stop.critical():
                at_frame = sim.steps_done == run.get("frame_step", -1)
                if at_frame:
                    checkpoint()
                hint = ("go on with the same command and --resume" if at_frame or os.path.exists(ckpt) else
                        "no checkpoint was written yet: run the command again without --resume")
                return mainjob.close_stopped(sim, out, e, stop, hint)
        if bar is not None:
            bar.close()
        wall = time.perf_counter() - t0
        table = {q: np.array([float(x.get(q, np.nan)) for x in rec]) for q in MEASURES}
        table["seed"] = np.array(seeds, np.int64)
        table["t_gate"] = np.array([x["t_gate"] for x in rec])
        table["x_done"], table["q_done"] = x_done, q_done
        results = {"status": "complete", "replicas": n, "steps": sim.steps_done, "wall_seconds": wall,
                   "steps_per_second": sim.steps_done / wall, "grain_steps_per_second": sim.steps_done * model.n_bodies / wall,
                   "unconverged_steps": int(sim.stats.summary()["unconverged_steps"])}
        for q in MEASURES:
            for key, v in spread(table[q]).items():
                results[f"{q}_{key}"] = v
        with stop.critical():
            out.finish(sim.state.numpy(), sim.stats.arrays(), results, tables={"replicas": table})
            if os.path.exists(ckpt):
                os.remove(ckpt)
    plot(a, table, out.path)
    print(summary_text(a, model, results))
    print(f"wrote {a.out} and {png_path(a.out)}")
    return results


def png_path(out: str) -> str:
    import os

    return os.path.splitext(out)[0] + ".png"


def summary_text(a, model, res) -> str:
    from .mainjob import aspect_note, describe

    def pm(q, f=".3f"):
        return f"{res[q + '_mean']:{f}} +- {res[q + '_std']:{f}} (sem {res[q + '_sem']:{f}})"

    part = "spheres" if a.dim == 3 else "disks"
    n = res["replicas"]
    return "\n".join([
        f"{n} replicas (seeds {a.seed}..{a.seed + n - 1}) of a {a.dim}D column of {a.grains} {describe(a)} "
        f"({a.spheres} {part} each), L0 = {a.L0:g} m, on {model.device}, mu = {a.mu:g}, mu_r = {a.mu_r:g}; "
        f"mean +- standard deviation (standard error of the mean):",
        f"runout (L_inf - L0)/L0 = {pm('runout')}   H_inf/L0 = {pm('H_inf_over_L0')}",
        f"settled column H0/L0 = {pm('H0_over_L0')}, packing fraction {pm('packing_fraction')}"
        + ("; " + note if (note := aspect_note(a, res["H0_over_L0_mean"] * a.L0, res["packing_fraction_mean"])) else ""),
        f"orientation a: settled {pm('orientation_a_settled')}, final {pm('orientation_a_final')}; deposit "
        f"coordination {pm('z_final', '.2f')}",
        *([f"from the flow plane's block of <u u> (rods across the channel weigh nothing): a settled "
           f"{pm('orientation_a_in_plane_settled')}, final {pm('orientation_a_in_plane_final')}; axes' share out "
           f"of the plane <u_y^2>: settled {pm('axes_out_of_plane_settled')}, final {pm('axes_out_of_plane_final')}"]
          if a.dim == 3 and a.aspect > 1 else []),
        f"at rest at the end: {int(round(res['at_rest_mean'] * n))} of {n}"
        + (f" (the connected deposit: {int(round(res['deposit_at_rest_mean'] * n))}; the others' detached grains still "
           "move)" if res.get("deposit_at_rest_mean", 0.0) > res["at_rest_mean"] else "")
        + (f"; front on the glued floor: {int(round(res['front_on_glued_floor_mean'] * n))} of {n}"
           if a.floor == "glued" and np.isfinite(res.get("front_on_glued_floor_mean", np.nan)) else "")
        + f"; {res['steps']} steps in "
        f"{res['wall_seconds']:.1f} s ({res['steps_per_second']:.1f} steps/s, {res['grain_steps_per_second']:.3g} "
        f"grain-steps/s); steps at the cap (scene-steps): {res['unconverged_steps']}",
    ])


def plot(a, table, h5_path):
    """Runout per replica with the mean and its standard error, the fronts L(t), and the
    deposits' profiles h(x)."""
    import h5py
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with h5py.File(h5_path, "r") as f:
        t = f["frames/time"][()]
        front = f["frames/replica_front"][()]
        prof = f["frames/replica_profile"][-1]
    n = len(table["runout"])
    fig, ax = plt.subplots(1, 3, figsize=(14, 3.6))
    ro = table["runout"]
    ax[0].plot(np.arange(n), ro, "o")
    m, s = ro.mean(), (ro.std(ddof=1) / np.sqrt(n) if n > 1 else 0.0)
    ax[0].axhline(m, color="k")
    ax[0].axhspan(m - s, m + s, color="k", alpha=0.15)
    ax[0].set(xlabel="replica", ylabel="runout (L - L0) / L0", title=f"runout {m:.3f} +- {s:.3f} (sem)")
    for k in range(n):
        after = t >= table["t_gate"][k] - 1e-9
        ax[1].plot(t[after] - table["t_gate"][k], front[after, k], lw=0.8)
    ax[1].set(xlabel="time since the gate opened, s", ylabel="front (L - L0) / L0", title="fronts L(t)")
    xb = (np.arange(PROFILE_BINS) + 0.5) / PROFILE_BINS * PROFILE_X
    for k in range(n):
        ax[2].plot(xb, prof[k], lw=0.8)
    ax[2].plot(xb, prof.mean(axis=0), "k", lw=2, label="mean")
    ax[2].set(xlabel="x / L0", ylabel="h / L0", title="deposits h(x)")
    ax[2].legend()
    fig.tight_layout()
    fig.savefig(png_path(h5_path), dpi=110)
    plt.close(fig)
