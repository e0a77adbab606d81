"""The coloured Gauss-Seidel on the CPU: ms per step of the 1000-disk lattice rain (tol 0.1 g dt,
490 steps) and the final positions (saved to ARGV[1]), for a before/after of one tree against
another:

    git worktree add /tmp/old ebb7440
    for r in 1 2 3 4; do (cd /tmp/old && PYTHONPATH=/tmp/old python $OLDPWD/docs/bench/gs_color_rain.py /tmp/x_old.npy)
        python docs/bench/gs_color_rain.py /tmp/x_new.npy; done
"""
import sys, time, warnings, numpy as np
warnings.simplefilter("ignore")
import warp as wp
wp.config.quiet=True
import grainwarp
from grainwarp.studies import migflow_compare as mc
from grainwarp.simulation import SolverSettings
sim=mc.gw_scene("column",2,1000,SolverSettings(method="gauss_seidel",tol=0.1,max_iter=200,stop="law"))
sim.step(2)
t=time.perf_counter(); sim.step(490); dt=time.perf_counter()-t
x=sim.state.body_x.numpy()
np.save(sys.argv[1], x)
print(grainwarp.__file__, f"{1e3*dt/490:.3f} ms/step rain", np.asarray(sim.stats.iterations).sum())
