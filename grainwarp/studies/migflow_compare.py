"""grainwarp against MigFlow's NSCD solver (queue-driven Gauss-Seidel, one CPU thread) on
the same scenes, in one run: time per step against accuracy.

    pip install "grainwarp[compare]"      # migflow
    grainwarp study migflow_compare [--scenes tower,column] [--dims 3,2] [--tower 40]
        [--column 1000] [--out results/migflow_compare]

Scenes (r = 5 mm spheres or disks of density 2500, mu 0.5, dt 1e-4 s, gravity 9.81):

- tower: --tower touching spheres on a floor, 1000 steps from rest; accuracy: the worst
  relative error of the contact impulses against (mass above) g dt at the end, and the same
  error after each of the first 200 steps (its mean and maximum over steps 3..200: the
  spheres start touching and at rest, so (mass above) g dt is every step's exact solution
  up to round-off of the positions; taken in a second, untimed run of the same
  deterministic scene; for grainwarp also the error against the float64 solution of each
  step's own problem, `towers.step_reference`, and that solution's distance from (mass
  above) g dt: grainwarp's float32 positions leave gaps of a few 1e-9 m, which the
  quasi-inelastic law may close within a step, so its first steps' exact solutions are
  not (mass above) g dt); time: the first 200 steps (transient, impulses
  building up) and the last 200 (settled); grainwarp's rows also give the transient's mean
  sweeps per step and how many of steps 3..200 stopped at the sweep cap (MigFlow: -1);
- column: --column spheres on a square lattice with 2 % gaps in a box of 12 x 12 (2D: 40
  wide), rained for 0.05 s (transient: the grains land and rearrange), then run to 0.3 s
  (settled); accuracy: the floor's reaction over the last 50 steps against the grains'
  weight (relative error of its mean), and for the rain the deepest interpenetration
  (sphere-sphere, floor, walls, from the positions every 10 steps, in r: the quantity
  MigFlow's tolerance bounds), time: each phase.

grainwarp runs its settings (`--gw`: METHOD:TOL[:ORDER][:rFRACTION][:cCAP], stop="law",
CAP sweeps (default 200), rFRACTION the Simulation's overlap_recovery, e.g.
gauss_seidel:1e-3:symmetric:r1:c1000; for the column also A+B, A's setting for the
rain, then the run forked (`Simulation.fork`, the same state) to B's solver and recovery
for the settled phase, e.g. gauss_seidel:5e-1:symmetric:r1:c1000+gauss_seidel:1e-1:symmetric;
the step captured as a CPU graph); MigFlow its tolerances (`--mf`: the interpenetration tolerance
of `ParticleProblem.iterate`, in units of r). Prints one table per scene and dimension and
writes OUT.json.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from ..checks import Parser
from ..builder import ModelBuilder
from ..shapes import sphere
from ..shapes2d import disk
from ..simulation import Simulation, SolverSettings
from . import towers

R, RHO, MU, DT, G = 0.005, 2500.0, 0.5, 1e-4, 9.81


def _migflow():
    try:
        from migflow import scontact
    except ImportError as e:  # an optional extra
        raise RuntimeError("this study needs MigFlow: pip install 'grainwarp[compare]' (migflow)") from e
    return scontact


def mass(dim: int) -> float:
    return RHO * (4.0 / 3.0 * np.pi * R**3 if dim == 3 else np.pi * R**2)


def lattice(dim: int, n: int) -> tuple[np.ndarray, float]:
    """n centres on a square lattice 12 (2D: 40) wide with 2 % gaps; returns them and the
    box width."""
    side = 12 if dim == 3 else 40
    pitch = 2.04 * R
    k = np.arange(n)
    layer = side**2 if dim == 3 else side
    pos = np.zeros((n, dim))
    pos[:, 0] = (k % side + 0.5) * pitch
    if dim == 3:
        pos[:, 1] = ((k // side) % side + 0.5) * pitch
    pos[:, -1] = (k // layer + 0.5) * pitch + 0.02 * R
    return pos, side * pitch


# ---------------------------------------------------------------------- grainwarp side
def gw_scene(scene: str, dim: int, n: int, solver: SolverSettings, overlap_recovery: float = 0.0) -> Simulation:
    if scene == "tower":
        sim = towers.tower(dim, n, solver, dt=DT, r=R)
        return sim.fork(overlap_recovery=overlap_recovery) if overlap_recovery else sim
    pos, width = lattice(dim, n)
    b = ModelBuilder(dim=dim, mu=MU)
    t = b.add_shape(sphere(R) if dim == 3 else disk(R), RHO)
    b.add_grains(t, pos)
    up = np.eye(dim)[-1]
    (b.add_plane if dim == 3 else b.add_line)(up, np.zeros(dim), mu=MU)
    for axis in range(dim - 1):
        e = np.eye(dim)[axis]
        (b.add_plane if dim == 3 else b.add_line)(e, np.zeros(dim), mu=MU)
        (b.add_plane if dim == 3 else b.add_line)(-e, width * e, mu=MU)
    return Simulation(b.finalize("cpu"), dt=DT, solver=solver, overlap_recovery=overlap_recovery)


def gw_floor_force(sim: Simulation) -> float:
    c = sim.contact_arrays(("partner", "normal", "P"))
    floor = c["partner"] == sim.model.n_spheres  # wall 0 is the floor
    return float(np.sum(c["P"][floor, 0])) / sim.dt


# ---------------------------------------------------------------------- MigFlow side
class MigFlowScene:
    def __init__(self, scene: str, dim: int, n: int, tol: float):
        sc = _migflow()
        self.p = p = sc.ParticleProblem(dim)
        self.dim, self.tol, self.m = dim, tol, mass(dim)
        up = np.eye(dim)[-1]
        if scene == "tower":
            pos, width = np.array([(R + 2 * R * k) * up for k in range(n)]), 0.1
            lo = -width
        else:
            pos, width = lattice(dim, n)
            lo = 0.0
        for x in pos:
            p.add_particle(x, R, self.m)
        hi = width
        top = pos[:, -1].max() + 4 * R
        if dim == 3:
            def rect(a, b, c, d, tag):
                p.add_boundary_triangle(a, b, c, tag)
                p.add_boundary_triangle(a, c, d, tag)
            rect((lo, lo, 0), (hi, lo, 0), (hi, hi, 0), (lo, hi, 0), "floor")
            if scene == "column":
                rect((0, 0, 0), (0, 0, top), (0, hi, top), (0, hi, 0), "wall")
                rect((hi, 0, 0), (hi, hi, 0), (hi, hi, top), (hi, 0, top), "wall")
                rect((0, 0, 0), (hi, 0, 0), (hi, 0, top), (0, 0, top), "wall")
                rect((0, hi, 0), (0, hi, top), (hi, hi, top), (hi, hi, 0), "wall")
        else:
            p.add_boundary_segment((lo, 0), (hi, 0), "floor")
            if scene == "column":
                p.add_boundary_segment((0, top), (0, 0), "wall")
                p.add_boundary_segment((hi, 0), (hi, top), "wall")
        p.set_friction_coefficient(MU)
        self.g = np.zeros(dim)
        self.g[-1] = -G

    def step(self, k: int = 1):
        p = self.p
        for _ in range(k):
            p.iterate(DT, self.m * np.tile(self.g, (p.n_particles(), 1)), tol=self.tol)

    def floor_force(self) -> float:
        return float(abs(np.asarray(self.p.get_boundary_forces("floor"))[-1]))

    def tower_error(self, n: int) -> float:
        """Worst relative error of the sphere-sphere reactions against (mass above) g and of
        the floor's (summed over its triangles) against n m g."""
        c = self.p.contacts()
        reaction = np.abs(c["reaction"][:, -1])
        pp = c["contact_type"] == 0
        lower = np.min(c["o"][pp], axis=1)
        above = (n - 1 - lower) * self.m * G
        err = np.abs(reaction[pp] - above) / above
        floor = abs(float(np.sum(reaction[~pp])) - n * self.m * G) / (n * self.m * G)
        return float(max(err.max(), floor))


def max_overlap(x: np.ndarray, width: float) -> float:
    """Deepest interpenetration of the lattice column's spheres (disks) with each other,
    the floor and the side walls (0 .. width on every horizontal axis), from positions."""
    from scipy.spatial import cKDTree

    x = np.asarray(x, dtype=np.float64)
    worst = float(np.max(R - x[:, -1]))
    for axis in range(x.shape[1] - 1):
        worst = max(worst, float(np.max(R - x[:, axis])), float(np.max(x[:, axis] + R - width)))
    pairs = cKDTree(x).query_pairs(2 * R, output_type="ndarray")
    if len(pairs):
        d = np.linalg.norm(x[pairs[:, 0]] - x[pairs[:, 1]], axis=1)
        worst = max(worst, float(np.max(2 * R - d)))
    return max(worst, 0.0)


# ---------------------------------------------------------------------- runs
def timed(fn, steps: int) -> float:
    t = time.perf_counter()
    fn(steps)
    return 1e3 * (time.perf_counter() - t) / steps


def _done(rows: list, row: dict):
    """Keep a finished row and print it at once (a long scene's rows would otherwise
    appear only when all of its codes have run)."""
    rows.append(row)
    print("finished: " + json.dumps(row), flush=True)


def transient_errors(make, step, error, steps: int = 200, reference=None, solver_error=None) -> dict:
    """The tower's worst impulse error after each of the first `steps` steps of a fresh
    scene (untimed): its mean and maximum over steps 3..steps (the first two are the
    timings' warm-up). With `reference(scene)` (the exact solution of the step about to
    run) and `solver_error(scene, ref)`, also the error against that solution
    (transient_solver_error_*) and the solution's own distance from (mass above) g dt
    (transient_reference_error_*): grainwarp's float32 gaps make the two differ."""
    scene, errors, solver, ref_errors = make(), [], [], []
    for _ in range(steps):
        ref = reference(scene) if reference else None
        step(scene)
        errors.append(error(scene))
        if ref is not None:
            solver.append(solver_error(scene, ref))
            ref_errors.append(towers.reference_error(scene, ref))
    out = {}
    for name, values in (("transient_error", errors), ("transient_solver_error", solver),
                         ("transient_reference_error", ref_errors)):
        if values:
            e = np.asarray(values[2:])
            out.update({f"{name}_mean": float(e.mean()), f"{name}_max": float(e.max())})
    return out


def parse_setting(text: str) -> tuple:
    """METHOD:TOL[:ORDER][:rFRACTION][:cCAP] -> (SolverSettings with stop="law" and max_iter
    CAP, default 200; overlap_recovery)."""
    method, tol, *rest = text.split(":")
    recovery = [float(x[1:]) for x in rest if x.startswith("r")]
    cap = [int(x[1:]) for x in rest if x.startswith("c") and x[1:].isdigit()]
    order = [x for x in rest if not x.startswith("r") and not (x.startswith("c") and x[1:].isdigit())]
    return (SolverSettings(method=method, tol=float(tol), max_iter=cap[0] if cap else 200, stop="law",
                           order=order[0] if order else "color"),
            recovery[0] if recovery else 0.0)


def run_tower(dim: int, n: int, gw_settings, mf_tols) -> list:
    rows = []
    for text, solver, rec, *_ in gw_settings:
        sim = gw_scene("tower", dim, n, solver, rec)
        sim.step(2)  # the eager step and the capture, outside the timing
        first = timed(sim.step, 198)
        sim.step(600)
        last = timed(sim.step, 200)
        row = dict(code="grainwarp", setting=text, transient_ms=first, settled_ms=last,
                   error=towers.impulse_error(sim, n), sweeps=float(np.mean(sim.stats.iterations[-200:])),
                   transient_sweeps=float(np.mean(sim.stats.iterations[2:200])),
                   transient_capped=int(np.sum(np.asarray(sim.stats.iterations[2:200]) >= solver.max_iter)))
        row.update(transient_errors(lambda: gw_scene("tower", dim, n, solver, rec), lambda s: s.step(1),
                                    lambda s: towers.impulse_error(s, n), reference=towers.step_reference,
                                    solver_error=towers.solver_error))
        _done(rows, row)
    for tol in mf_tols:
        mf = MigFlowScene("tower", dim, n, tol * R)
        mf.step(2)
        first = timed(mf.step, 198)
        mf.step(600)
        last = timed(mf.step, 200)
        row = dict(code="MigFlow", setting=f"tol {tol:g} r", transient_ms=first, settled_ms=last,
                   error=mf.tower_error(n), sweeps=float("nan"), transient_sweeps=float("nan"),
                   transient_capped=-1)
        row.update(transient_errors(lambda: MigFlowScene("tower", dim, n, tol * R), lambda s: s.step(1),
                                    lambda s: s.tower_error(n)))
        _done(rows, row)
    return rows


def run_column(dim: int, n: int, gw_settings, mf_tols) -> list:
    weight = n * mass(dim) * G
    n_rain, n_total = int(round(0.05 / DT)), int(round(0.3 / DT))
    rows = []

    _, width = lattice(dim, n)

    def measure(code, setting, stepper, floor, positions, switch=None, sweeps=None):
        stepper(2)  # grainwarp: the eager step and the graph capture, outside the timing
        spent, worst, done = 0.0, 0.0, 2
        while done < n_rain:  # the rain, timed in chunks; the overlap checked between them
            k = min(10, n_rain - done)
            t = time.perf_counter()
            stepper(k)
            spent += time.perf_counter() - t
            done += k
            worst = max(worst, max_overlap(positions(), width))
        rain = 1e3 * spent / (n_rain - 2)
        extra = {}
        if sweeps is not None:  # grainwarp: the sweeps per step of each phase
            extra["sweeps_rain"] = float(np.mean(sweeps()[2:n_rain]))
            extra["sweeps_rain_max"] = int(np.max(sweeps()[2:n_rain]))
        if switch is not None:  # A+B: the settled phase's own setting from here on
            switch()
        stepper(n_total - n_rain - 50)
        forces = []
        t = time.perf_counter()
        for _ in range(50):
            stepper(1)
            forces.append(floor())
        settled = 1e3 * (time.perf_counter() - t) / 50
        if sweeps is not None:
            extra["sweeps_settled"] = float(np.mean(sweeps()[-50:]))
        _done(rows, dict(code=code, setting=setting, transient_ms=rain, settled_ms=settled,
                         error=abs(float(np.mean(forces)) - weight) / weight, rain_overlap=worst / R, **extra))

    for text, solver, rec, *then in gw_settings:
        run = {"sim": gw_scene("column", dim, n, solver, rec)}
        switch = None
        if then and then[0] is not None:
            solver2, rec2 = then[0]

            def switch(run=run, solver2=solver2, rec2=rec2):
                run["sim"] = run["sim"].fork(solver=solver2, overlap_recovery=rec2)
        measure("grainwarp", text, lambda k: run["sim"].step(k), lambda: gw_floor_force(run["sim"]),
                lambda: run["sim"].state.body_x.numpy(), switch, lambda: run["sim"].stats.iterations)
    for tol in mf_tols:
        mf = MigFlowScene("column", dim, n, tol * R)
        measure("MigFlow", f"tol {tol:g} r", mf.step, mf.floor_force, lambda: np.asarray(mf.p.position()))
    return rows


def main(argv=None):
    p = Parser(prog="grainwarp study migflow_compare", description=__doc__,
               formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenes", default="tower,column")
    p.add_argument("--dims", default="3,2")
    p.add_argument("--tower", type=int, default=40)
    p.add_argument("--column", type=int, default=1000, help="spheres (disks) of the lattice column")
    p.add_argument("--gw", default="jacobi:1e-3,gauss_seidel:1e-3,gauss_seidel:1e-4",
                   help="grainwarp METHOD:TOL[:ORDER][:rFRACTION][:cCAP] settings (stop='law', CAP sweeps, default 200; ORDER: "
                        "SolverSettings.order of gauss_seidel, color or symmetric); the column also takes A+B: "
                        "A for the rain, then the run forked (Simulation.fork) to B's solver and recovery")
    p.add_argument("--mf", default="1e-4,1e-5,1e-6", help="MigFlow tolerances, in r")
    p.add_argument("--out", default=None)
    a = p.parse_args(argv)
    _migflow()
    gw_settings = []
    for item in a.gw.split(","):
        first, *then = item.split("+")
        if len(then) > 1 or (then and "tower" in a.scenes.split(",")):
            p.error(f"--gw {item!r}: A+B (setting A for the rain, B from the end of the rain on) is one '+' "
                    f"and --scenes column only")
        gw_settings.append((item, *parse_setting(first), parse_setting(then[0]) if then else None))
    mf_tols = [float(x) for x in a.mf.split(",")]
    results = {}
    for scene in a.scenes.split(","):
        for dim in (int(x) for x in a.dims.split(",")):
            n = a.tower if scene == "tower" else a.column
            rows = (run_tower if scene == "tower" else run_column)(dim, n, gw_settings, mf_tols)
            results[f"{scene}{dim}d"] = rows
            what = ("worst impulse error at the end | transient error mean | max | against each step's "
                    "float64 solution, mean | max" if scene == "tower"
                    else "floor reaction error | rain's deepest overlap / r")
            print(f"\n{scene} {dim}D, {n} spheres\n\n| code | setting | ms/step transient | ms/step settled | {what} |"
                  "\n|---|---|---|---|---|" + ("---|---|---|---|" if scene == "tower" else "---|"))
            for r in rows:
                solver = (f" {r['transient_solver_error_mean']:.2e} | {r['transient_solver_error_max']:.2e} |"
                          if "transient_solver_error_mean" in r else " - | - |")
                extra = (f" {r['rain_overlap']:.2e} |" if "rain_overlap" in r else
                         f" {r['transient_error_mean']:.2e} | {r['transient_error_max']:.2e} |" + solver)
                print(f"| {r['code']} | {r['setting']} | {r['transient_ms']:.3f} | {r['settled_ms']:.3f} | "
                      f"{r['error']:.2e} |{extra}", flush=True)
    if a.out:
        os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
        with open(a.out + ".json", "w") as f:
            json.dump(dict(args=vars(a), results=results), f, indent=1)
        print(f"\nwrote {a.out}.json")
    return results
