"""A dry step's CPU time, this tree against another: the main job's default column, 100
warm-up steps, then the median of 3 timings of 300 steps (one process per tree)."""
import json
import os
import sys
import tempfile
import time

import numpy as np
import warp as wp

wp.config.quiet = True
from grainwarp import collapse
a = collapse.parse(["--out", os.path.join(tempfile.mkdtemp(), "unused.h5"), "--quiet"])  # nothing is written
sim, _ = collapse.build(a)
sim.step(100)
ts = []
for _ in range(3):
    t = time.perf_counter(); sim.step(300); ts.append((time.perf_counter() - t) / 300)
print(json.dumps(dict(tree=sys.argv[1] if len(sys.argv) > 1 else "this", ms_per_step=1e3 * float(np.median(ts)), all=ts,
                      x=float(sim.state.body_x.numpy().sum()))))
