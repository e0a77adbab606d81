"""Find the first unresolved local solve in a 100-sphere column (the main job with single
spheres, gate opened at step 1500) and print its local problem: the case quoted in
BENCHMARKS, "Unresolved local solves in sphere columns". Run it on a tree before 50688a5
(after it, none is found):  PYTHONPATH=/tmp/wt_ens python docs/bench/find_unresolved.py [seed]
"""
import sys, numpy as np, warp as wp
import grainwarp as gw
from grainwarp import stages
from grainwarp.scenes import ColumnSetup, column_collapse
from grainwarp.kernels.enums import Code, PATH_NAMES
UNRES = PATH_NAMES.index("unresolved")
seed = int(sys.argv[1]) if len(sys.argv) > 1 else 0
setup = ColumnSetup(n_grains=100, aspect_ratio=1.0, n_spheres=1, diameter=0.005, L0=0.05, width=0.032, seed=seed)
b, walls = column_collapse(setup)
sim = gw.Simulation(b.finalize("cpu"), dt=2e-4, solver=gw.SolverSettings(tol=1e-3, max_iter=100, stop="change"), use_graph=False)
opened = False
for step in range(6000):
    prev = sim.fork()
    sim.step(1)
    if not opened and step == 1500:
        sim.remove_wall(walls["gate"])
        opened = True
    if sim.stats.unresolved[-1] > 0:
        print("unresolved at step", step, "count", sim.stats.unresolved[-1], "iters", sim.stats.iterations[-1])
        break
else:
    print("none"); sys.exit()
# replay the step on prev with per-sweep snapshots
s = prev
args = s.stage_args
stages.clear_step_stats(*args); stages.detect(*args); stages.free_velocities(*args); stages.prepare_contacts(*args)
stages.begin_solve(*args); stages.gather(*args)
c = s.contacts
for it in range(100):
    v, w, P = s.state.body_v.numpy().copy(), s.state.body_w.numpy().copy(), c.P.numpy().copy()
    stages.iteration(*args)
    code = c.code.numpy()[: c.count.numpy()[0]]
    bad = np.nonzero((code & Code.PATH_MASK) == UNRES)[0]
    if len(bad):
        k = bad[0]
        n = c.normal.numpy()[k]; t = c.tangent.numpy()[k]
        F = np.stack([n, t, np.cross(n, t)], 1)
        ba, bb = c.body_a.numpy()[k], c.body_b.numpy()[k]
        ra, rb = c.r_a.numpy()[k], c.r_b.numpy()[k]
        ub = (v[bb] + np.cross(w[bb], rb)) if bb >= 0 else 0
        ua = v[ba] + np.cross(w[ba], ra)
        U = F.T @ (ub - ua)
        Ws = c.blocks("Ws")[k]; W = c.blocks("W")[k]
        bias = c.bias.numpy()[k]; mu = c.mu.numpy()[k]
        q = U.astype(np.float64) - Ws @ P[k] + np.array([bias, 0, 0]) * 1.0
        print("sweep", it, "contact", k, "bodies", ba, bb, "gap", c.gap.numpy()[k], "ill_posed", bool(code[k] & Code.ILL_POSED), "newton iters", code[k] >> Code.ITER_SHIFT)
        np.set_printoptions(precision=9)
        print("Ws", repr(Ws)); print("W", repr(W)); print("q", repr(q)); print("mu", mu, "P_old", P[k], "P_new", c.P.numpy()[k])
        np.savez("/tmp/unres_case.npz", Ws=Ws, q=q, mu=mu, P_old=P[k])
        break
    if s.scratch.iter_state.numpy()[1]:
        print("converged without unresolved in replay at sweep", it); break
