"""What one frame's network measures cost on the main job's settled 300-rod column (CPU):
the host version (contacts copied, NumPy) against the device reduction, alternated.
    python docs/bench/network_cost.py"""
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "tests"))
from conftest import small_column  # noqa: E402

from grainwarp import analysis  # noqa: E402

sim, _ = small_column(3, n=300, max_iter=100)
sim.step(1500)
host = lambda: analysis.network_measures(sim.model, sim.state.numpy(), sim.contact_arrays(), sim.dt)  # noqa: E731
dev = lambda: analysis.device_network_measures(sim)[0]  # noqa: E731
host(), dev()
t = {"host": [], "device": []}
for _ in range(20):
    for name, f in (("host", host), ("device", dev)):
        s = time.perf_counter()
        f()
        t[name].append(time.perf_counter() - s)
n = int(sim.contacts.count.numpy()[0])
print(f"{n} contacts: host {1e3 * np.median(t['host']):.2f} ms, device {1e3 * np.median(t['device']):.2f} ms per frame "
      f"(median of 20, alternated)")
