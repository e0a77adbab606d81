"""The engine's 3D local solver on 2,000 random problems of each family of
grainwarp.reference, written to an .npz; with two files, their comparison (bit-identical
share, paths). Run it in each tree:

    (cd /tmp/wt_ens && PYTHONPATH=/tmp/wt_ens python $OLDPWD/docs/bench/local_solver_old_new.py /tmp/old.npz)
    python docs/bench/local_solver_old_new.py /tmp/new.npz
    python docs/bench/local_solver_old_new.py /tmp/old.npz /tmp/new.npz
"""
import sys

import numpy as np

KINDS = ("spheres", "clumps", "rods", "grazing")

if len(sys.argv) == 3:
    a, b = np.load(sys.argv[1]), np.load(sys.argv[2])
    for kind in KINDS:
        pa, pb, ka, kb = a[kind + "_P"], b[kind + "_P"], a[kind + "_path"], b[kind + "_path"]
        diff = np.linalg.norm(pa - pb, axis=1) / np.maximum(np.linalg.norm(pa, axis=1), 1e-300)
        print(f"{kind}: bit-identical {np.all(pa == pb, axis=1).mean():.4f}, max relative difference {diff.max():.3g}, "
              f"paths before {np.bincount(ka, minlength=5).tolist()} after {np.bincount(kb, minlength=5).tolist()}, "
              f"ill-posed among the unresolved after {int(b[kind + '_ill'][kb == 4].sum())}")
else:
    from grainwarp import local, reference

    rng = np.random.default_rng(5)
    out = {}
    for kind in KINDS:
        W, q, mu = reference.random_problems(rng, 2000, kind)
        r = local.solve_3d(W, q, mu)
        out[kind + "_P"], out[kind + "_path"], out[kind + "_ill"] = r.P, r.path, r.ill_posed
    np.savez(sys.argv[1], **out)
