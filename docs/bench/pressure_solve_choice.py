"""The pressure solve: matrix-free against an assembled `warp.sparse` (or SciPy) matrix (issue 17).

    python docs/bench/pressure_solve_choice.py OUT.json [grains ...]     (default 1e4 1e5)

The scene of docs/gpu/fluid_cost.py (spheres of 1 mm at solid fraction 0.3 in water, cells
of 2 d) stepped 5 times; then the step's own pressure problem A phi = b (b of the last
step) solved from phi = 0 to the run's relative tolerance by:

- `warp_matrix_free`: Warp's `cg` on the matrix-free operator (`kernels/fluid_step.poisson_matvec`),
  Jacobi preconditioner: the GPU's production path;
- `warp_bsr`: Warp's `cg` on the matrix assembled as a `warp.sparse` BSR matrix each solve
  (`FluidRun.assemble`; its assembly timed apart), the same preconditioner;
- on the CPU also `scipy_matrix_free` (SciPy's cg, one Warp launch of the matrix-free
  operator per product: the CPU's path before f59a0c3), `scipy_csr` (SciPy's cg on the
  matrix assembled by `FluidRun.assemble`, its assembly timed apart) and
  `scipy_csr_in_step` (the CPU's path since f59a0c3, `FluidRun._host_cg`: the kernel
  refills the CSR arrays, assembly included).

Each: the median wall time of 3 solves, the iterations, and the solution's largest
difference from the matrix-free one. The device is the first CUDA device if there is one.
"""

import json
import os
import sys
import time

import numpy as np
import warp as wp
import warp.optim.linear as wpl

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "gpu"))
from fluid_cost import copy_bandwidth, scene  # noqa: E402

from grainwarp.simulation import Simulation  # noqa: E402


def median_time(fn, device, reps=3):
    out, res = [], None
    for _ in range(reps):
        wp.synchronize_device(device)
        t = time.perf_counter()
        res = fn()
        wp.synchronize_device(device)
        out.append(time.perf_counter() - t)
    return float(np.median(out)), res


def warp_cg(fr, A, device):
    """Warp's cg from phi = 0 on A (a LinearOperator or a BSR matrix); (phi, iterations)."""
    x = wp.zeros(fr.cells, dtype=float, device=device)
    M = wpl.LinearOperator((fr.cells, fr.cells), float, device, fr._precondition)
    it, _, _ = wpl.cg(A, fr.rhs, x, tol=fr.spec.tol, atol=1e-30, maxiter=fr.spec.max_iter, M=M, check_every=10)
    return x, int(it.numpy()[0]) if isinstance(it, wp.array) else int(it)


def measure(n, device):
    m, grains, cells = scene(n, device, hd=2)
    sim = Simulation(m, 1e-4)
    sim.step(5)
    fr = sim.scratch.fluid
    row = dict(grains=grains, cells=list(cells), n_cells=fr.cells, tol=fr.spec.tol)
    op = wpl.LinearOperator((fr.cells, fr.cells), float, device, fr._matvec)
    t, (x_free, it) = median_time(lambda: warp_cg(fr, op, device), device)
    ref = x_free.numpy().astype(np.float64)
    scale = float(np.abs(ref).max())
    row["warp_matrix_free"] = dict(seconds=t, iterations=it)
    t_asm, A = median_time(lambda: fr.assemble("warp"), device)
    t, (x_bsr, it) = median_time(lambda: warp_cg(fr, A, device), device)
    row["warp_bsr"] = dict(seconds=t, assembly_seconds=t_asm, iterations=it,
                           max_difference=float(np.abs(x_bsr.numpy() - ref).max() / scale))
    if not wp.get_device(device).is_cuda:
        from scipy.sparse import diags
        from scipy.sparse.linalg import LinearOperator, cg

        b = fr.rhs.numpy()
        M = diags(fr.inv_diag.numpy().copy())
        with wp.ScopedDevice(device):
            hx, hz = wp.zeros(fr.cells, dtype=float), wp.zeros(fr.cells, dtype=float)

        def matvec(v):  # one Warp launch of the matrix-free operator per product
            hx.numpy()[:] = v.ravel()
            fr._matvec(hx, hz, hz, 1.0, 0.0)
            return hz.numpy().copy()

        def scipy_cg(A):
            count = [0]
            sol, _ = cg(A, b, x0=np.zeros_like(b), rtol=fr.spec.tol, atol=0.0, maxiter=fr.spec.max_iter, M=M,
                        callback=lambda _: count.__setitem__(0, count[0] + 1))
            return sol, count[0]

        free = LinearOperator((fr.cells, fr.cells), matvec=matvec, dtype=np.float32)
        t, (sol, it) = median_time(lambda: scipy_cg(free), device)
        row["scipy_matrix_free"] = dict(seconds=t, iterations=it, max_difference=float(np.abs(sol - ref).max() / scale))
        t_asm, C = median_time(lambda: fr.assemble("scipy"), device)
        t, (sol, it) = median_time(lambda: scipy_cg(C), device)
        row["scipy_csr"] = dict(seconds=t, assembly_seconds=t_asm, iterations=it,
                                max_difference=float(np.abs(sol - ref).max() / scale))
        phi = fr.phi.numpy()

        def production():  # the CPU's step: the kernel-filled CSR arrays, FluidRun._host_cg
            phi[:] = 0.0
            return fr._host_cg()

        t, res = median_time(production, device)
        row["scipy_csr_in_step"] = dict(seconds=t, iterations=int(res[0]),
                                        max_difference=float(np.abs(phi - ref).max() / scale))
    return row


def main(path, sizes):
    device = "cuda:0" if wp.get_cuda_device_count() else "cpu"
    out = dict(device=str(wp.get_device(device)), name=wp.get_device(device).name, date=time.strftime("%Y-%m-%d"),
               copy_bandwidth=copy_bandwidth(device, 1 << 24), rows=[])
    for n in sizes:
        try:
            out["rows"].append(measure(n, device))
        except Exception as e:  # a size that fails is recorded, the others still run
            out["rows"].append(dict(grains=n, error=f"{type(e).__name__}: {e}"))
        print(json.dumps(out["rows"][-1]), flush=True)
        with open(path, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main(sys.argv[1], [int(float(s)) for s in sys.argv[2:]] or [10**4, 10**5])
