"""Is the immersed deposit's creep the solver's? (docs/immersed.md, section 5.4)

    python docs/bench/immersed_creep.py RUN_DIR CASE SEED LABEL [grainwarp collapse solver options]

Restarts the final deposit of a run of docs/bench/immersed_collapse.py (RUN_DIR/CASE_sSEED.h5;
its grains' positions and velocities, the fluid at rest, the gate gone, mu 0.4) and steps it
1 s, printing and writing RUN_DIR/creep_CASE_sSEED_LABEL.json: the front (L - L0) / L0, the
99th percentile and the largest grain speed every 0.1 s, the sweeps and law residuals."""
import json
import sys
import time
import warnings

import h5py
import numpy as np
warnings.simplefilter("ignore")
import os
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import immersed_collapse as ic
from grainwarp import collapse, analysis

run_dir, case, seed, label = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]
extra = sys.argv[5:]
src = os.path.join(run_dir, f"{case}_s{seed}.h5")
args = [x for x in ic.CASES[case]]
i = args.index("--prepare-mu"); del args[i:i + 2]
a = collapse.parse(args + ["--seed", str(seed), "--out", os.path.join(run_dir, f"creep_unused_{label}.h5"),
                           "--overwrite"] + extra)
sim, walls = collapse.build(a)
with h5py.File(src) as f:
    assert np.array_equal(f["model/template"][()], np.asarray(sim.model.body_template)), "another model"
    x, q, v, w = (f[f"final/{k}"][()] for k in "xqvw")
    r = f["model/sphere_radius"][()]
sim.remove_wall(walls["gate"])
st = sim.state
st.body_x.assign(x.astype(np.float32)); st.body_q.assign(q.astype(np.float32))
st.set_velocities(sim.model, v=v, w=w)  # w with its angular momentum (the step starts from body_L)
L0 = 0.04
def measure():
    s = sim.state_in_build_order()
    sx = sim.model.sphere_world(s["x"], s["q"])
    front = (analysis.deposit_extent(sx, sim.model.sphere_radius.numpy())["front"] - L0) / L0
    sp = np.linalg.norm(s["v"], axis=1)
    return front, float(np.percentile(sp, 99)), float(sp.max())
out = []
t0 = time.perf_counter()
out.append((0.0,) + measure())
for k in range(10):
    sim.step(int(round(0.1 / a.dt)))
    out.append((round(0.1 * (k + 1), 2),) + measure())
wall = time.perf_counter() - t0
summ = sim.stats.summary()
res = dict(case=case, seed=seed, label=label, extra=extra, wall=wall, history=out,
           unconverged=int(summ["unconverged_steps"]), steps=int(summ["steps"]),
           iterations_mean=float(summ["iterations_mean"]), law_residual_median=float(np.median(sim.stats.arrays()["law_residual"])))
print(json.dumps(res))
with open(os.path.join(run_dir, f"creep_{case}_s{seed}_{label}.json"), "w") as fh:
    json.dump(res, fh)
