"""`grainwarp bench` JSONs of a change and of its baseline side by side (measured in one
device call on one card, ideally alternated: before, after, before, after): per stage and
per whole step, the median of each side, the ratio of the medians and each side's spread.

    grainwarp study bench_compare BEFORE.json AFTER.json [--markdown]
    grainwarp study bench_compare b1.json,b2.json,b3.json a1.json,a2.json,a3.json

Ratios are after / before of the time (stages) and of steps/s (whole steps): a stage
ratio above 1 and a step ratio below 1 are losses. The spread, (max - min) / median over
one side's repeats, is the noise the ratio has to be read against.
"""

import argparse
import json

import numpy as np

from ..checks import Parser


def _quantities(run: dict) -> dict:
    """(grains, quantity) -> value for one bench JSON (unshuffled sizes)."""
    out = {}
    for s in run["sizes"]:
        if s["shuffled"]:
            continue
        n = s["n_grains"]
        for k, v in s["stages"].items():
            out[(n, f"{k} (us)")] = 1e6 * v["seconds"]
        for phase in ("settled", "collapsing"):
            out[(n, f"{phase} steps/s")] = s[phase]["steps_per_second"]
    return out


def compare(befores: list, afters: list) -> list:
    """Rows (grains, quantity, before, after, ratio, spread_before, spread_after) for the
    quantities every file holds; before/after are medians over the files of each side."""
    qb = [_quantities(r) for r in befores]
    qa = [_quantities(r) for r in afters]
    keys = [k for k in qb[0] if all(k in q for q in qb + qa)]
    rows = []
    for k in keys:
        b = np.array([q[k] for q in qb])
        a = np.array([q[k] for q in qa])
        mb, ma = float(np.median(b)), float(np.median(a))
        rows.append(dict(grains=k[0], quantity=k[1], before=mb, after=ma, ratio=ma / mb,
                         spread_before=float(np.ptp(b) / mb), spread_after=float(np.ptp(a) / ma)))
    return rows


def main(argv=None):
    p = Parser(prog="grainwarp study bench_compare", description=__doc__,
               formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("before", help="the baseline's JSON (or comma-separated JSONs of repeats)")
    p.add_argument("after", help="the change's JSON (or comma-separated JSONs of repeats)")
    p.add_argument("--markdown", action="store_true", help="print a Markdown table")
    a = p.parse_args(argv)
    befores, afters = [], []
    for names, runs in ((a.before, befores), (a.after, afters)):
        for name in names.split(","):
            with open(name) as f:
                runs.append(json.load(f))
    rows = compare(befores, afters)
    print(f"before: {befores[0]['name']} {befores[0]['date']} ({len(befores)} runs); "
          f"after: {afters[0]['name']} {afters[0]['date']} ({len(afters)} runs)")
    if a.markdown:
        print("| grains | quantity | before | after | ratio | spread before | spread after |\n"
              "|---|---|---|---|---|---|---|")
        for r in rows:
            print(f"| {r['grains']:,} | {r['quantity']} | {r['before']:.4g} | {r['after']:.4g} | {r['ratio']:.3f} | "
                  f"{100 * r['spread_before']:.1f} % | {100 * r['spread_after']:.1f} % |")
    else:
        for r in rows:
            print(f"{r['grains']:>9,} {r['quantity']:28s} {r['before']:12.4g} {r['after']:12.4g} {r['ratio']:7.3f} "
                  f"{100 * r['spread_before']:6.1f} % {100 * r['spread_after']:6.1f} %")
    return dict(rows=rows)
