"""Towers of touching spheres (2D: disks) on a floor, the textbook check of a contact
solver: the k-th contact from the top carries k m g dt. For each dimension, height and
stopping setting: the worst relative impulse error after the run, the sweeps per step,
the law residual and the change between sweeps the steps reported, and the time per step.

    grainwarp study towers [--sizes 40,80] [--steps 2000] [--settings change:1e-4,law:1e-3,law:1e-3:nesterov]
"""

import argparse
import time

import numpy as np

from ..checks import Parser
from ..builder import ModelBuilder
from ..shapes import sphere
from ..shapes2d import disk
from ..simulation import Simulation, SolverSettings

G = 9.81


def tower(dim: int, n: int, solver: SolverSettings, dt: float = 1e-4, r: float = 0.005, device="cpu",
          mass_ratio: float = 1.0):
    """n touching spheres (disks) of radius r on a floor, numbered from the bottom;
    mass_ratio != 1: every second one (from the second) that many times denser."""
    b = ModelBuilder(dim=dim, mu=0.5)
    shape = sphere(r) if dim == 3 else disk(r)
    light = b.add_shape(shape, 2500.0)
    heavy = b.add_shape(shape, 2500.0 * mass_ratio) if mass_ratio != 1.0 else light
    up = np.eye(dim)[-1]
    for k in range(n):
        b.add_grain(heavy if k % 2 else light, (r + 2 * r * k) * up)
    (b.add_plane if dim == 3 else b.add_line)(up, np.zeros(dim), mu=0.5)
    return Simulation(b.finalize(device), dt=dt, solver=solver)


def impulse_error(sim: Simulation, n: int) -> float:
    """Worst |P_n - M g dt| / (M g dt) over the tower's contacts, M the mass above the
    contact (k m for the k-th contact from the top of a uniform tower); bodies are
    numbered from the bottom."""
    expect = _scale(sim, n)
    return float(np.max(np.abs(sim.contact_arrays(("P",))["P"][:, 0] - expect) / expect))


def step_reference(sim: Simulation) -> np.ndarray:
    """The normal impulses that solve, in float64, the problem of the step about to run
    (`assemble.assemble`: the engine's own gaps, normals and free velocities), in the
    contact order of that step. Towers only: every contact on the tower's axis, so the
    tangential rows carry nothing and the problem is the normal LCP
    W_nn P + q_n >= 0, P >= 0, complementary. W_nn is symmetric positive definite here
    (a chain standing on the floor), so the LCP is the bound-constrained minimum of
    P^T W P / 2 + q^T P, solved exactly by the active-set NNLS of scipy on the Cholesky
    factor. The first steps of a tower placed touching are not k m g dt: float32 round-off
    of the positions leaves gaps of a few 1e-9 m, and the quasi-inelastic law lets a gap
    d close at d / dt within the step, a sizeable share of g dt when dt is small."""
    from scipy.linalg import cholesky, solve_triangular
    from scipy.optimize import nnls

    from ..assemble import assemble

    p = assemble(sim)
    d = p.dim
    W = p.W[::d, ::d].toarray()
    q = p.q[::d]
    L = cholesky(W, lower=False)  # W = L^T L
    P, _ = nnls(L, -solve_triangular(L, q, trans="T"), maxiter=50 * len(q))
    return P


def _scale(sim: Simulation, n: int | None = None) -> np.ndarray:
    """(mass above) g dt of each contact of the last step, in its order (n: the tower's
    bodies, numbered from the bottom; default all the model's)."""
    c = sim.contact_arrays(("body_a", "body_b"))
    n = sim.model.n_bodies if n is None else n
    lower = np.where(c["body_b"] < 0, -1, np.minimum(c["body_a"], c["body_b"]))
    m = sim.model.body_mass_host[:n].astype(np.float64)
    above = np.concatenate([np.cumsum(m[::-1])[::-1], [0.0]])  # above[k] = mass of bodies k .. n-1
    return above[lower + 1] * G * sim.dt


def solver_error(sim: Simulation, ref: np.ndarray) -> float:
    """Worst |P_n - ref| / ((mass above) g dt) over the last step's contacts: the step's
    distance from the exact solution of its own problem (ref from `step_reference` before
    the step)."""
    P = sim.contact_arrays(("P",))["P"][:, 0].astype(np.float64)
    if len(P) != len(ref):
        raise ValueError(f"the step had {len(P)} contacts, its reference {len(ref)}")
    return float(np.max(np.abs(P - ref) / _scale(sim)))


def reference_error(sim: Simulation, ref: np.ndarray) -> float:
    """Worst |ref - (mass above) g dt| / ((mass above) g dt): how far the step's exact
    solution lies from the textbook one."""
    s = _scale(sim)
    return float(np.max(np.abs(ref - s) / s))


def main(argv=None):
    p = Parser(prog="grainwarp study towers", description=__doc__,
               formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sizes", default="40,80", help="tower heights (spheres)")
    p.add_argument("--dims", default="3,2")
    p.add_argument("--steps", type=int, default=2000, help="steps of dt = 1e-4 s")
    p.add_argument("--settings", default="change:1e-4,law:1e-2,law:1e-3,law:1e-4",
                   help="comma-separated STOP:TOL[:METHOD] (SolverSettings.stop, tol and method)")
    p.add_argument("--max-iter", type=int, default=200)
    p.add_argument("--last", type=int, default=200, help="steps the per-step figures are taken over")
    p.add_argument("--device", default="cpu")
    a = p.parse_args(argv)
    rows = []
    print("| dim | spheres | stop | tol | method | worst impulse error | sweeps/step (max) | law residual max | change max "
          "| ms/step |\n|---|---|---|---|---|---|---|---|---|---|")
    for dim in (int(x) for x in a.dims.split(",")):
        for n in (int(x) for x in a.sizes.split(",")):
            for item in a.settings.split(","):
                stop, tol, *method = item.split(":")
                method = method[0] if method else "jacobi"
                sim = tower(dim, n, SolverSettings(tol=float(tol), max_iter=a.max_iter, stop=stop, method=method),
                            device=a.device)
                t0 = time.perf_counter()
                sim.step(a.steps)
                ms = 1e3 * (time.perf_counter() - t0) / a.steps
                s = sim.stats.summary(last=min(a.last, a.steps))
                row = dict(dim=dim, n=n, stop=stop, tol=float(tol), method=method, error=impulse_error(sim, n),
                           sweeps=s["iterations_mean"], sweeps_max=s["iterations_max"],
                           law_residual=s["law_residual_max"], change=s["residual_max"], ms_per_step=ms)
                rows.append(row)
                print(f"| {dim}D | {n} | {stop} | {float(tol):g} | {method} | {row['error']:.2e} | {row['sweeps']:.1f} "
                      f"({row['sweeps_max']}) | {row['law_residual']:.2e} | {row['change']:.1e} | {ms:.2f} |", flush=True)
    return dict(rows=rows)
