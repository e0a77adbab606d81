"""Overlap recovery (Simulation(overlap_recovery=beta)) on the MigFlow comparison's lattice
columns (`grainwarp study migflow_compare`'s scene and measures: 1000 spheres or disks
rained for 0.05 s, then run to 0.3 s): the rain's deepest overlap, the settled floor
reaction's error, and sweeps per step in each phase, for each beta.

    python docs/bench/overlap_recovery.py [--setting gauss_seidel:1e-1:symmetric]
        [--betas 0,0.2,1] [--dims 2,3] [--out docs/bench/overlap_recovery.json]

The figures are counts and errors, not times (the run's times are printed too, but the
comparison's timing is `migflow_compare` on idle cores).
"""

import argparse
import json
import warnings


from grainwarp.studies import migflow_compare as mc


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--setting", default="gauss_seidel:1e-1:symmetric")
    p.add_argument("--betas", default="0,0.2,1")
    p.add_argument("--dims", default="2,3")
    p.add_argument("--column", type=int, default=1000)
    p.add_argument("--out", default="docs/bench/overlap_recovery.json")
    a = p.parse_args(argv)
    warnings.simplefilter("ignore")
    rows = []
    print("| dim | setting | beta | rain's deepest overlap / r | settled floor reaction error | sweeps/step rain | "
          "sweeps/step settled | ms/step rain | ms/step settled |\n|---|---|---|---|---|---|---|---|---|")
    for dim in (int(x) for x in a.dims.split(",")):
        for beta in (float(x) for x in a.betas.split(",")):
            text = f"{a.setting}:r{beta:g}"
            solver, rec = mc.parse_setting(text)
            got = mc.run_column(dim, a.column, [(text, solver, rec)], [])[0]
            row = dict(got, dim=dim, beta=beta)
            rows.append(row)
            print(f"| {dim}D | {a.setting} | {beta:g} | {row['rain_overlap']:.2e} | {row['error']:.2e} | "
                  f"{row['sweeps_rain']:.1f} | {row['sweeps_settled']:.1f} | {row['transient_ms']:.2f} | "
                  f"{row['settled_ms']:.2f} |", flush=True)
    with open(a.out, "w") as f:
        json.dump(dict(args=vars(a), rows=rows), f, indent=1)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
