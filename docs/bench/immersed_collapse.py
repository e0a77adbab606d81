"""The immersed column collapse of Rondon, Pouliquen and Aussillous (2011), loose against
dense, with the dry columns of the same preparations for comparison, and immersed rods
against dry ones (issue 17).

    python docs/bench/immersed_collapse.py OUT_DIR [--seeds 0 1 2] [--jobs 2] [--cases ...] [--plot-only]
        [--fluid-walls on|off] [--from-dir RUN_DIR]

Each case is one `grainwarp collapse` run per seed (its own process, --jobs at a time;
a finished run's file is kept and not run again). Spheres (d = 2 mm +- 20 %, 2500 kg/m^3,
mu = 0.4) rained behind the gate of a channel 7.5 d wide (L0 = 20 d; 1,918 grains, a = 0.6
at the assumed packing), packed loose (settled at grain friction 1) or dense (settled
frictionless), then collapsed at mu = 0.4; `densetall`: the dense column with 2,326
grains, as tall as the loose one settles. Immersed in a liquid of 1000 kg/m^3 and 0.1 Pa s
(a sphere's Stokes number sqrt(rho_p (rho_p - rho_f) g d^3) / (18 sqrt(2) eta) = 0.21: the
viscous regime of the experiments; the mixture coupling, dt = 2.5e-4), or dry (dt = 1e-4).
`rods`: rods of aspect 3 (3 spheres of 2 mm) poured lying at mu = 0.4 in a channel 10 d
wide, immersed or dry. Writes OUT_DIR/collapse.json (per run: settled packing fraction
and a, runout, H_inf/L0, the front at 0.1, 0.3 and 0.5 s after the gate, the time to 90 %
of the runout, the orientation fit; per case: means and spreads over the seeds) and
collapse.png (the front L(t) after the gate's opening and the deposits' height profiles).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import numpy as np

COMMON = ["--aspect", "1", "--spheres", "1", "--size-spread", "0.2", "--diameter", "0.002", "--L0", "0.04",
          "--width", "0.015", "--column-aspect", "0.6", "--mu", "0.4", "--mu-wall", "0.4", "--frame-every", "0.05"]
# dt: B dt / m stays below 1 in the packed column (`grainwarp.fluid.COUPLING_LIMIT`: 0.87 measured)
# (settling up to 12 s: with the rest test's speed (`--rest-speed`, 0.02 u_t for 99 % of the
# grains) the frictionless column consolidates for 7 s and more; earlier runs: 4 s and the
# energy test alone, which opened the gate at 3.25 s)
FLUID = ["--fluid-density", "1000", "--fluid-viscosity", "0.1", "--fluid-cell", "2.4", "--dt", "2.5e-4",
         "--settle-max", "12", "--run-max", "6"]
DRY = ["--dt", "1e-4", "--settle-max", "1.5", "--run-max", "2"]
PACK = {"loose": ["--prepare-mu", "1.0"], "dense": ["--prepare-mu", "0.0"]}
CASES = {f"{p}_{m}": COMMON + PACK[p] + (FLUID if m == "immersed" else DRY) for p in PACK for m in ("dry", "immersed")}
# the dense column at the loose one's settled height (a = 0.86: 2,326 grains instead of
# 1,918): the packing against the aspect ratio
TALL = [x for x in COMMON if x not in ("--column-aspect", "0.6")] + ["--grains", "2326"]
CASES.update({f"densetall_{m}": TALL + PACK["dense"] + (FLUID if m == "immersed" else DRY) for m in ("dry", "immersed")})
# rods of aspect 3 (3 spheres of 2 mm), poured at mu = 0.4 lying, in a channel 10 d wide:
# the runout and final orientation, immersed against dry
RODS = ["--aspect", "3", "--spheres", "3", "--diameter", "0.002", "--L0", "0.04", "--width", "0.02",
        "--column-aspect", "0.6", "--mu", "0.4", "--mu-wall", "0.4", "--frame-every", "0.05"]
# (rods sediment slowly in the confined liquid: with the gate holding it, 4 s of settling
# left the column still moving; 12 s)
ROD_FLUID = FLUID[:4] + ["--fluid-cell", "2.0", "--dt", "2.5e-4", "--settle-max", "12", "--run-max", "6"]
CASES.update({f"rods_{m}": RODS + (ROD_FLUID if m == "immersed" else DRY) for m in ("dry", "immersed")})
# the dry rods at the immersed column's settled height (a = 0.99: 1,002 rods instead of 886)
CASES["rodstall_dry"] = [x for x in RODS if x not in ("--column-aspect", "0.6")] + ["--grains", "1002"] + DRY
# variants: rolling resistance mu_r = 0.1 (docs/validation.md: the 2D deposit angle of 21
# degrees) throughout, settling and collapse (`_rr`); the rods' drag by their shape and
# orientation, Holzer and Sommerfeld (`_hs`)
for c in ("loose_immersed", "densetall_immersed", "loose_dry", "densetall_dry"):
    CASES[f"{c}_rr"] = CASES[c] + ["--mu-r", "0.1"]
CASES["rods_immersed_hs"] = CASES["rods_immersed"] + ["--fluid-drag", "holzer_sommerfeld"]
# the same spheres' columns (with mu_r = 0.1) 1.5 times as large in L0 and height, in the
# same channel and on the same grid: 9 fluid cells across the column's height instead of 6
# (`big`: 4,316 and 5,234 grains, 2.25 times the counts above)
for c, big in (("loose_immersed_rr", "loosebig_immersed_rr"), ("densetall_immersed_rr", "densetallbig_immersed_rr")):
    args = list(CASES[c])
    args[args.index("--L0") + 1] = "0.06"
    if "--grains" in args:
        args[args.index("--grains") + 1] = "5234"
    # (sedimentation and the collapse take longer in the taller column)
    args[args.index("--settle-max") + 1] = "18"
    args[args.index("--run-max") + 1] = "9"
    CASES[big] = args
# one packing in the other medium (`grainwarp collapse --column-from`): the immersed rods'
# settled columns collapsed dry, and the dry ones' collapsed immersed, so that what the
# flow does to the runout and the order is separated from what the column starts with;
# each seed's column from RUN_DIR/rods_immersed_sSEED.h5 or rods_dry_sSEED.h5 (--from-dir;
# default OUT_DIR)
FROM = {"rodsfromimmersed_dry": "rods_immersed", "rodsfromdry_immersed": "rods_dry"}
CASES["rodsfromimmersed_dry"] = RODS + DRY
CASES["rodsfromdry_immersed"] = RODS + ROD_FLUID
EARLY = (0.1, 0.3, 0.5, 1.0, 2.0)  # seconds after the gate at which the front's (L - L0) / L0 is reported


def l0_of(case):
    """The column's length L0 (m) that the case's command sets."""
    args = CASES[case]
    return float(args[args.index("--L0") + 1])


def path_of(out, case, seed):
    return os.path.join(out, f"{case}_s{seed}.h5")


def complete(path):
    import h5py

    if not os.path.exists(path):
        return False
    with h5py.File(path, "r") as f:
        return f.attrs.get("status") == "complete"


def run(out, case, seed, from_dir=None):
    path = path_of(out, case, seed)
    if complete(path):
        return path
    cmd = [sys.executable, "-m", "grainwarp.cli", "collapse", *CASES[case], "--seed", str(seed), "--out", path,
           "--quiet", "--overwrite"]
    if case in FROM:
        cmd += ["--column-from", path_of(from_dir or out, FROM[case], seed)]
    with open(path[:-3] + ".log", "w") as log:
        log.write(" ".join(cmd[1:]) + "\n")
        log.flush()
        env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")  # one core a run
        subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, check=False, env=env)
    return path


def measure(path, L0):
    """One run's settled column, deposit and front history (t after the gate, (L - L0) / L0)."""
    import h5py

    from grainwarp import analysis, runplots

    with h5py.File(path, "r") as f:
        res = {k: (v.item() if hasattr(v, "item") else v) for k, v in f["results"].attrs.items()}
        t = f["frames/time"][()]
        r = f["model/sphere_radius"][()]
        t_gate = float(res["settle_time"])
        after = np.flatnonzero(t >= t_gate - 1e-9)
        front = np.array([(analysis.deposit_extent(f["frames/sphere_x"][k].astype(np.float64), r)["front"] - L0) / L0
                          for k in after])
        final = f["frames/sphere_x"][after[-1]].astype(np.float64)
    runout = float(res["runout"])
    t_after = t[after] - t_gate
    reach = np.flatnonzero(front >= 0.9 * front[-1])
    early = {f"front_{int(round(100 * x)):03d}": float(np.interp(x, t_after, front)) for x in EARLY}
    # the front's speed over the run's last second (L0 per s): a deposit still creeping
    last = t_after >= t_after[-1] - 1.0 - 1e-9
    rate = float(np.polyfit(t_after[last], front[last], 1)[0]) if last.sum() > 2 else float("nan")
    return dict(**early, packing_fraction=float(res["packing_fraction"]), settled_a=float(res["column_aspect_H0_over_L0"]),
                runout=runout, H_inf_over_L0=float(res["H_inf_over_L0"]), t90=float(t_after[reach[0]]) if len(reach) else
                float("nan"), t_run=float(res.get("run_time", t_after[-1])), at_rest=bool(res.get("at_rest", False)),
                front_rate_end=rate, t_settle=t_gate,
                orientation_a_initial=float(res["orientation_a_initial"]),
                orientation_theta_star_initial=float(np.degrees(res["orientation_theta_star_initial"])),  # degrees
                orientation_a_final=float(res["orientation_a_final"]),
                orientation_theta_star_final=float(np.degrees(res["orientation_theta_star_final"])),
                time=t_after.tolist(), front=front.tolist(), profile=runplots.profile(final, r, L0, bins=60,
                                                                                         x_max=6.0).tolist())


def summarize(out, seeds, cases):
    rows = {}
    for case in cases:
        runs = {s: measure(path_of(out, case, s), l0_of(case)) for s in seeds if complete(path_of(out, case, s))}
        if not runs:
            continue
        stat = {}
        for k in ("packing_fraction", "settled_a", "runout", "H_inf_over_L0", "t90", "t_settle", "t_run",
                  "front_rate_end", "orientation_a_initial",
                  "orientation_theta_star_initial", "orientation_a_final", "orientation_theta_star_final") + tuple(f"front_{int(round(100 * x)):03d}" for x in EARLY):
            v = np.array([r[k] for r in runs.values()])
            stat[k] = dict(mean=float(np.mean(v)), std=float(np.std(v, ddof=1)) if len(v) > 1 else float("nan"),
                           n=len(v))
        rows[case] = dict(stat=stat, runs={str(s): r for s, r in runs.items()})
    return rows


def plot(rows, png):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    colors = {"loose": "C3", "dense": "C0", "densetall": "C1", "rods": "C2", "rodstall": "C4",
              "loosebig": "C6", "densetallbig": "C7", "rodsfromimmersed": "C8", "rodsfromdry": "C9"}
    for case, row in rows.items():
        pack, medium, *variant = case.split("_")
        style = "-" if medium == "immersed" else ":"
        tag = "".join({"rr": ", mu_r = 0.1", "hs": ", Holzer-Sommerfeld"}[v] for v in variant)
        color = "C5" if variant == ["hs"] else colors[pack]
        for k, (s, r) in enumerate(row["runs"].items()):
            label = (f"{pack} {medium}{tag} (phi = {row['stat']['packing_fraction']['mean']:.3f})" if k == 0 else None)
            ax[0].plot(r["time"], r["front"], style, color=color, lw=1.2, label=label)
            x = (np.arange(60) + 0.5) * 6.0 / 60
            ax[1].plot(x, r["profile"], style, color=color, lw=1.0, label=label)
    ax[0].set(xlabel="t after the gate opens (s)", ylabel="(L - L0) / L0", title="front")
    ax[0].set_xscale("symlog", linthresh=0.1)
    ax[1].set(xlabel="x / L0", ylabel="h / L0", title="deposit", xlim=(0, 4))
    ax[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(png, dpi=90)
    plt.close(fig)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("out")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--cases", nargs="+", default=[c for c in CASES if not c.startswith("rods") and not c.endswith(("_rr", "_hs"))], choices=list(CASES))
    p.add_argument("--plot-only", action="store_true")
    p.add_argument("--from-dir", default=None,
                   help="where the cases of FROM find the runs whose settled columns they start from (default OUT_DIR)")
    p.add_argument("--fluid-walls", choices=("on", "off"), default="on",
                   help="the immersed runs' --fluid-walls (on: the gate holds the liquid until it opens; the runs "
                        "of docs/immersed/collapse_gate_off.json were made before, with the fluid passing the gate)")
    a = p.parse_args()
    for c in CASES:
        if c.split("_")[1] == "immersed":
            CASES[c] = CASES[c] + ["--fluid-walls", a.fluid_walls]
    os.makedirs(a.out, exist_ok=True)
    if not a.plot_only:
        # immersed runs first (the longest), so that the pool ends with short dry ones
        todo = sorted(((c, s) for c in a.cases for s in a.seeds), key=lambda cs: ("immersed" not in cs[0], cs[1]))
        with ThreadPoolExecutor(a.jobs) as pool:
            list(pool.map(lambda cs: run(a.out, *cs, from_dir=a.from_dir), todo))
    rows = summarize(a.out, a.seeds, a.cases)
    with open(os.path.join(a.out, "collapse.json"), "w") as f:
        json.dump(dict(cases={c: CASES[c] for c in rows}, rows=rows), f, indent=1)
    plot(rows, os.path.join(a.out, "collapse.png"))
    for case, row in rows.items():
        s = row["stat"]
        print(f"{case:15s} n={s['runout']['n']} phi={s['packing_fraction']['mean']:.3f} a0={s['settled_a']['mean']:.3f} "
              f"runout={s['runout']['mean']:.3f}+-{s['runout']['std']:.3f} H/L0={s['H_inf_over_L0']['mean']:.3f} "
              f"t90={s['t90']['mean']:.3f}s L(0.3s)={s['front_030']['mean']:.3f} a_final={s['orientation_a_final']['mean']:.3f} "
              f"theta*={s['orientation_theta_star_final']['mean']:.1f}")


if __name__ == "__main__":
    main()
