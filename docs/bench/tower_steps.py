"""The 40-sphere tower's first steps, step by step, against the float64 solution of each
step's own problem (`towers.step_reference`) and against (mass above) g dt: the figures of
BENCHMARKS.md's "The towers' worst first steps".

    python docs/bench/tower_steps.py [--dims 3] [--settings gauss_seidel:1e-3,nesterov:1e-2,nesterov:1e-4]
        [--out docs/bench/tower_steps.json]

Per setting (migflow_compare's METHOD:TOL[...] syntax; r = 5 mm, dt = 1e-4 s): the
float32 gaps of the placed tower (in m and in g dt^2) and the first step's solution
against k m g dt; over steps 3..200 the steps below and at the cap, the error against
their own solutions (mean and max of each), and the worst steps.
"""

import argparse
import json
import warnings

import numpy as np

from grainwarp.studies import towers
from grainwarp.studies.migflow_compare import DT, R, parse_setting


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dims", default="3")
    p.add_argument("--n", type=int, default=40)
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--settings", default="gauss_seidel:1e-3,nesterov:1e-2,nesterov:1e-4")
    p.add_argument("--out", default="docs/bench/tower_steps.json")
    a = p.parse_args(argv)
    warnings.simplefilter("ignore")
    out = []
    g_dt2 = towers.G * DT**2
    for dim in (int(x) for x in a.dims.split(",")):
        for text in a.settings.split(","):
            solver, _ = parse_setting(text)
            sim = towers.tower(dim, a.n, solver, dt=DT, r=R)
            steps, gap = [], None
            for k in range(a.steps):
                ref = towers.step_reference(sim)
                if k == 0:
                    gap = sim.contact_arrays(("gap",))["gap"].astype(np.float64)
                sim.step(1)
                steps.append(dict(step=k + 1, error=towers.impulse_error(sim, a.n), solver=towers.solver_error(sim, ref),
                                  reference=towers.reference_error(sim, ref), sweeps=int(sim.stats.iterations[-1])))
            later = steps[2:]
            capped = np.array([s["sweeps"] >= solver.max_iter for s in later])
            err = np.array([s["solver"] for s in later])
            row = dict(dim=dim, setting=text, gap_min=float(gap.min()), gap_max=float(gap.max()),
                       gap_min_g_dt2=float(gap.min() / g_dt2), gap_max_g_dt2=float(gap.max() / g_dt2),
                       open_contacts=int((gap > 0).sum()), contacts=len(gap),
                       first_step_reference_error=steps[0]["reference"], capped=int(capped.sum()),
                       solver_error_uncapped_mean=float(err[~capped].mean()) if (~capped).any() else None,
                       solver_error_uncapped_max=float(err[~capped].max()) if (~capped).any() else None,
                       solver_error_capped_mean=float(err[capped].mean()) if capped.any() else None,
                       worst=sorted(later, key=lambda s: -s["solver"])[:5], steps=steps)
            out.append(row)
            print(json.dumps({k: v for k, v in row.items() if k != "steps"}), flush=True)
    with open(a.out, "w") as f:
        json.dump(dict(args=vars(a), rows=out), f, indent=1)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
