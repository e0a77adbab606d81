"""Before/after of the CPU's cell list (kernels/cells.py) in one run: the MigFlow
comparison's towers and lattice columns (grainwarp.studies.migflow_compare's scenes and
measures) stepped with Warp's HashGrid (the CPU's search before) and with the cell list,
one after the other in this process, and MigFlow beside them; then the detection stage
alone on settled lattice columns.

    python docs/bench/cell_list.py [--out docs/bench/cell_list.json] [--column 1000]
        [--gw gauss_seidel:3:symmetric,gauss_seidel:1e-3] [--mf 1e-4]

Both searches give the same bits (tests/test_detection.py), so the rows of a setting differ
in time only; the accuracy columns are printed to show it.
"""

import argparse
import json
import time
import warnings

import warp as wp

from grainwarp import stages
from grainwarp.simulation import SolverSettings
from grainwarp.studies import migflow_compare as mc


def settings(text):
    return [(item, *mc.parse_setting(item)) for item in text.split(",")]


def detect_ms(dim, n, repeats=50):
    """ms per detection of a lattice column after 100 steps, for each search (alternated)."""
    sims = {}
    for cells in (False, True):
        stages.CELL_LIST_ON_CPU = cells
        sims[cells] = mc.gw_scene("column", dim, n, SolverSettings(method="gauss_seidel", tol=0.1, stop="law"))
        sims[cells].step(100)
    best = {False: float("inf"), True: float("inf")}
    for _ in range(3):
        for cells, sim in sims.items():
            stages.detect(*sim.stage_args)
            t = time.perf_counter()
            for _ in range(repeats):
                stages.detect(*sim.stage_args)
            wp.synchronize_device(sim.device)
            best[cells] = min(best[cells], 1e3 * (time.perf_counter() - t) / repeats)
    return {"hash_grid": best[False], "cell_list": best[True], "contacts": int(sims[True].contacts.count.numpy()[0])}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="docs/bench/cell_list.json")
    p.add_argument("--column", type=int, default=1000)
    p.add_argument("--tower", type=int, default=40)
    p.add_argument("--gw", default="gauss_seidel:3:symmetric,gauss_seidel:1e-3")
    p.add_argument("--mf", default="1e-4")
    p.add_argument("--detect-sizes", default="1000,10000")
    a = p.parse_args(argv)
    warnings.simplefilter("ignore")
    wp.config.quiet = True
    gws, mfs = settings(a.gw), [float(t) for t in a.mf.split(",") if t]
    rows = []
    for dim in (2, 3):
        for scene, run, n in (("tower", mc.run_tower, a.tower), ("column", mc.run_column, a.column)):
            for cells in (False, True):
                stages.CELL_LIST_ON_CPU = cells
                for r in run(dim, n, gws, []):
                    rows.append(dict(r, scene=scene, dim=dim, search="cell_list" if cells else "hash_grid"))
            for r in run(dim, n, [], mfs):
                rows.append(dict(r, scene=scene, dim=dim, search="-"))
    detect = {f"{dim}D {n}": detect_ms(dim, int(n)) for dim in (2, 3) for n in a.detect_sizes.split(",")}
    stages.CELL_LIST_ON_CPU = True
    for dim in (2, 3):
        for scene in ("tower", "column"):
            print(f"\n{scene} {dim}D")
            print("| code | setting | search | ms/step transient | ms/step settled | error |")
            print("|---|---|---|---|---|---|")
            for r in rows:
                if r["dim"] == dim and r["scene"] == scene:
                    print(f"| {r['code']} | {r['setting']} | {r['search']} | {r['transient_ms']:.3f} | "
                          f"{r['settled_ms']:.3f} | {r['error']:.2e} |")
    print("\ndetection stage alone (ms): | column | hash grid | cell list | contacts |")
    for k, v in detect.items():
        print(f"| {k} | {v['hash_grid']:.3f} | {v['cell_list']:.3f} | {v['contacts']} |")
    with open(a.out, "w") as f:
        json.dump(dict(rows=rows, detect=detect), f, indent=1)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
