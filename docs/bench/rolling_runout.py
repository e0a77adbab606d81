"""Mean and spread of the runs of docs/bench/rolling_runout.sh (lines: mu_r seed JSON)."""
import json
import sys

import numpy as np

rows = {}
for line in open(sys.argv[1]):
    mu_r, seed, js = line.split(" ", 2)
    r = json.loads(js)
    rows.setdefault(mu_r, []).append((r["runout"], r["H_inf_over_L0"]))
print("| mu_r | runs | runout (L_inf - L0)/L0 mean +- std (min, max) | H_inf/L0 mean +- std |")
print("|---|---|---|---|")
for mu_r, v in rows.items():
    a = np.array(v)
    print(f"| {mu_r} | {len(a)} | {a[:, 0].mean():.2f} +- {a[:, 0].std(ddof=1):.2f} ({a[:, 0].min():.2f}, "
          f"{a[:, 0].max():.2f}) | {a[:, 1].mean():.3f} +- {a[:, 1].std(ddof=1):.3f} |")
