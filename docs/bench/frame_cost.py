"""What one frame of the main job costs: the host copy of the contacts, the network
measures, writing and flushing the frame (single-writer HDF5, ParaView fields), a
checkpoint, against 100 settled steps. The settled 300-rod column of the main job.

    python docs/bench/frame_cost.py
"""
import os
import sys
import tempfile
import time
import warnings

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "tests"))
warnings.simplefilter("ignore")

from conftest import small_column  # noqa: E402

from grainwarp import analysis  # noqa: E402
from grainwarp.io import RunWriter  # noqa: E402


def best(fn, n=10):
    t = time.perf_counter()
    for _ in range(n):
        out = fn()
    return (time.perf_counter() - t) / n * 1e3, out


sim, _ = small_column(3, n=300)
sim.step(1500)
st = sim.state.numpy()
ms_c, c = best(sim.contact_arrays)
ms_n, net = best(lambda: analysis.network_measures(sim.model, st, c, sim.dt))
d = tempfile.mkdtemp()
with RunWriter(os.path.join(d, "a.h5"), sim.model, {"a": 1}) as w:
    ms_f, _ = best(lambda: w.frame(st, 1, None, net))
ms_k, _ = best(lambda: sim.save_checkpoint(os.path.join(d, "c.h5")))
t = time.perf_counter()
sim.step(100)
ms_s = (time.perf_counter() - t) * 1e3
print(f"{len(c['gap'])} contacts: contact_arrays {ms_c:.1f} ms, network measures {ms_n:.1f} ms, frame write + flush "
      f"{ms_f:.1f} ms, checkpoint {ms_k:.1f} ms; 100 settled steps {ms_s:.0f} ms")
