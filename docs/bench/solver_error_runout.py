"""How much of the main job's runout is solver error: each seed's column prepared once with
the main job's defaults, then collapsed from that same settled column (`--column-from`)
with the main job's solver (the change test, tol 1e-3, cap 100: most collapse steps end at
the cap) and with a converged one (the law residual at tol 1e-2 of the flow reference,
accelerated Jacobi, cap 1000: 99 % of the steps converge on this column, BENCHMARKS.md).
The difference per seed is the solver's share; the spread over seeds is the packing's.

    python docs/bench/solver_error_runout.py [--seeds 0-7] [--out docs/bench/solver_error_runout.json]
        [--work results/solver_error_runout] [-- extra collapse options]
    python docs/bench/solver_error_runout.py --merge A.json B.json --out C.json   # seeds run apart, one table

Both collapses start from the placed column (at rest, no warm start), so the comparison
is between them; the prepared run's own runout (continuing from its settling) is listed
too.
"""

import argparse
import json
import os
import subprocess
import sys

import h5py
import numpy as np

CONVERGED = ["--stop", "law", "--tol", "1e-2", "--reference", "flow", "--method", "nesterov", "--max-iter", "1000"]
KEYS = ("runout", "H_inf_over_L0", "collapse_unconverged_fraction", "collapse_iterations_mean",
        "collapse_wall_per_simulated_second", "collapse_steps", "orientation_a_final")


def collapse(out, extra):
    cmd = [sys.executable, "-m", "grainwarp.cli", "collapse", "--quiet", "--overwrite", "--out", out, *extra]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    with h5py.File(out, "r") as f:
        r = dict(f["results"].attrs)
    return {k: float(r[k]) for k in KEYS if k in r}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", default="0-7")
    p.add_argument("--out", default="docs/bench/solver_error_runout.json")
    p.add_argument("--work", default="results/solver_error_runout")
    p.add_argument("--merge", nargs="+", default=None, help="finished JSON files of this script: one table of their rows")
    p.add_argument("extra", nargs="*", help="options for every collapse (after --)")
    a = p.parse_args(argv)
    if a.merge:
        docs = [json.load(open(x)) for x in a.merge]
        rows = sorted((r for d in docs for r in d["rows"]), key=lambda r: r["seed"])
        return write(a.out, dict(args=[d["args"] for d in docs], converged=CONVERGED, rows=rows))
    lo, _, hi = a.seeds.partition("-")
    seeds = list(range(int(lo), int(hi or lo) + 1))
    os.makedirs(a.work, exist_ok=True)
    rows = []
    for s in seeds:
        base = [*a.extra, "--seed", str(s)]
        prep = os.path.join(a.work, f"prepared_{s}.h5")
        row = dict(seed=s, prepared=collapse(prep, base))
        row["default"] = collapse(os.path.join(a.work, f"default_{s}.h5"), [*base, "--column-from", prep])
        row["converged"] = collapse(os.path.join(a.work, f"converged_{s}.h5"), [*base, "--column-from", prep, *CONVERGED])
        rows.append(row)
        print(json.dumps(row), flush=True)
    write(a.out, dict(args=vars(a), converged=CONVERGED, rows=rows))


def _stats(v) -> dict:
    v = np.asarray(v, dtype=float)
    sd = float(v.std(ddof=1)) if len(v) > 1 else 0.0
    return dict(mean=float(v.mean()), std=sd, sem=sd / np.sqrt(len(v)))


def summarise(rows):
    summary = {}
    for run in ("prepared", "default", "converged"):
        for k in KEYS:
            v = [r[run][k] for r in rows if k in r[run]]
            if v:
                summary[f"{run}_{k}"] = _stats(v)
    d = np.array([r["converged"]["runout"] - r["default"]["runout"] for r in rows])
    summary["runout_converged_minus_default"] = dict(_stats(d), mean_abs=float(np.abs(d).mean()))
    summary["seeds"] = len(rows)
    return summary


def write(path, doc):
    doc["summary"] = summarise(doc["rows"])
    with open(path, "w") as f:
        json.dump(doc, f, indent=1)
    print(json.dumps(doc["summary"], indent=1))


if __name__ == "__main__":
    main()
