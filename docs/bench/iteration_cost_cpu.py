"""One Jacobi iteration's cost in the CPU graph of the settled main-job column (300 rods): the slope
of the step time between 20 and 120 fixed sweeps, stop="change" and stop="law", and stop="law"
without its law-residual launch.  python docs/bench/iteration_cost_cpu.py 300"""
import time, sys
import warp as wp
from grainwarp.scenes import ColumnSetup, column_collapse
from grainwarp.simulation import Simulation, SolverSettings
from grainwarp import stages
n=int(sys.argv[1])
b, _ = column_collapse(ColumnSetup(n_grains=n, diameter=0.005, L0=0.05, width=0.032, dim=3))
base = Simulation(b.finalize("cpu"), dt=2e-4, solver=SolverSettings(tol=1e-3, max_iter=100, stop="change"))
base.step(1500)
print("contacts", base.stats.contacts[-1], "capacity", base.contacts.capacity)
def per(stop, k, steps=10, **kw):
    f = base.fork(solver=SolverSettings(tol=0.0, max_iter=k, stop=stop, **kw)); f.step(3)
    t=time.perf_counter(); f.step(steps); return (time.perf_counter()-t)/steps
for stop in ("change","law"):
    a, b2 = per(stop, 20), per(stop, 120)
    print(stop, f"{1e6*(b2-a)/100:.1f} us/iter, fixed {1e3*(a-20*(b2-a)/100):.2f} ms")
orig = stages.law_residual
stages.law_residual = lambda *a, **k: None
a, b2 = per("law", 20), per("law", 120)
print("law without law_residual launch", f"{1e6*(b2-a)/100:.1f} us/iter")
stages.law_residual = orig
