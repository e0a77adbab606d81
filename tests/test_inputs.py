"""Every bad input is refused where it enters, with an error that names the parameter, its
value and the valid range (the issue's cases that were accepted, truncated or ended in an
unrelated error); the command lines print one line and exit 2 before any work."""

import os
import subprocess
import sys

import numpy as np
import pytest

import grainwarp as gw
from grainwarp.checks import InputError


def one_sphere(**kw):
    b = gw.ModelBuilder()
    t = b.add_shape(gw.shapes.sphere(0.01), 1000.0)
    b.add_grain(t, (0, 0, 0.05))
    b.add_plane((0, 0, 1), (0, 0, 0))
    return b.finalize("cpu", **kw)


MODEL = None


def model():
    global MODEL
    if MODEL is None:
        MODEL = one_sphere()
    return MODEL


SIMULATION_CASES = [
    (dict(dt=0.0), "dt must be > 0, got 0"),
    (dict(dt=-1.0), "dt must be > 0"),
    (dict(dt=float("nan")), "dt must be a finite number"),
    (dict(dt="2e-4"), "dt must be a real number"),
    (dict(dt=1e-50), "underflows float32"),
    (dict(dt=1e-3, gravity=(0, 0, -9.81j)), "gravity must be real numbers"),
    (dict(dt=1e-3, gravity=(0, 0, -1e39)), "gravity overflows float32"),
    (dict(dt=1e-3, gravity=(0, -9.81)), r"gravity must have shape \(3,\)"),
    (dict(dt=1e-3, restitution=0.5), "used only with law='restitution'"),
    (dict(dt=1e-3, law="elastic"), "law must be one of"),
    (dict(dt=1e-3, restitution=1.5, law="restitution"), r"restitution must be in \[0, 1\]"),
    (dict(dt=1e-3, solver={"relaxation": 0.5}), "solver must be a SolverSettings, got dict"),
    (dict(dt=1e-3, solver=gw.SolverSettings(max_iter=2.7)), "max_iter must be an integer"),
    (dict(dt=1e-3, solver=gw.SolverSettings(tol=-1)), "tol must be >= 0"),
    (dict(dt=1e-3, solver=gw.SolverSettings(relaxation=0)), r"relaxation must be in \(0, 1\]"),
    (dict(dt=1e-3, solver=gw.SolverSettings(method="sor")), "method must be one of"),
    (dict(dt=1e-3, solver=gw.SolverSettings(mass_split="yes")), "mass_split must be True or False"),
    (dict(dt=1e-3, capacity=0), r"capacity must be in \[1, inf\], got 0"),
    (dict(dt=1e-3, capacity=-5), "capacity must be in"),
    (dict(dt=1e-3, alert=-0.1), "alert must be >= 0"),
    (dict(dt=1e-3, use_graph="no"), "use_graph must be True or False"),
]


@pytest.mark.parametrize("kwargs,match", SIMULATION_CASES, ids=[m for _, m in SIMULATION_CASES])
def test_simulation_refuses_bad_arguments(kwargs, match):
    with pytest.raises(InputError, match=match):
        gw.Simulation(model(), **kwargs)


def test_step_and_remove_wall_refuse_bad_arguments():
    sim = gw.Simulation(model(), dt=1e-3)
    for n, match in ((1.5, "n must be an integer"), (0, r"n must be in \[1, inf\]"), ("3", "n must be an integer")):
        with pytest.raises(InputError, match=match):
            sim.step(n)
    with pytest.raises(InputError, match=r"wall must be in \[0, 0\], got 3"):
        sim.remove_wall(3)
    with pytest.raises(InputError, match="wall must be an integer"):
        sim.remove_wall(0.5)
    assert sim.steps_done == 0
    sim.step(2.0)  # an integral float is a count
    assert sim.steps_done == 2


BUILDER_CASES = [
    (lambda b, t: b.add_shape(gw.shapes.sphere(0.01), 1e39), "density = 1e\\+39 overflows float32"),
    (lambda b, t: b.add_shape(gw.shapes.sphere(0.01), "heavy"), "density must be a real number"),
    (lambda b, t: b.add_shape(gw.shapes.sphere(0.01), -3), "density must be > 0"),
    (lambda b, t: b.add_grain(t, (0, 0, 1j)), "pos must be real numbers"),
    (lambda b, t: b.add_grain(t, ("a", 0, 0)), "pos must be real numbers"),
    (lambda b, t: b.add_grain(t, (0, 0, np.nan)), "pos must be finite"),
    (lambda b, t: b.add_grain(0.0, (0, 0, 0)), "template must be an id from add_shape"),
    (lambda b, t: b.add_grain(5, (0, 0, 0)), r"template must be in \[0, 0\], got 5"),
    (lambda b, t: b.add_plane((0, 0, 1), mu=np.nan), "mu must be a finite number"),
    (lambda b, t: b.add_plane((0, 0, 1), remove_at="soon"), "remove_at must be a real number"),
    (lambda b, t: gw.ModelBuilder(dim=4), r"dim must be in \[2, 3\]"),
]


@pytest.mark.parametrize("make,match", BUILDER_CASES, ids=[m for _, m in BUILDER_CASES])
def test_builder_refuses_bad_arguments(make, match):
    b = gw.ModelBuilder()
    t = b.add_shape(gw.shapes.sphere(0.01), 1000.0)
    with pytest.raises(InputError, match=match):
        make(b, t)


def test_masses_that_leave_float32_are_refused_at_finalize():
    b = gw.ModelBuilder()
    t = b.add_shape(gw.shapes.sphere(1.0), 1e37)  # mass 4e37: its moments overflow float32
    b.add_grain(t, (0, 0, 2))
    with pytest.raises(InputError, match="leaves float32's range"):
        b.finalize("cpu")


def run_cli(*args, cwd=None):
    p = subprocess.run([sys.executable, "-m", "grainwarp.cli", *args], capture_output=True, text=True, timeout=120,
                       cwd=cwd)
    return p.returncode, p.stderr.strip()


@pytest.mark.parametrize("args,match", [
    (["collapse", "--grains", "0"], "--grains: must be in [1, 1000000000], got 0"),
    (["collapse", "--dt", "-1"], "--dt: must be > 0, got -1"),
    (["collapse", "--device", "tpu"], "--device: 'tpu' is not a Warp device"),
    (["collapse", "--diameter", "nan"], "--diameter: must be a finite number > 0, got nan"),
    (["collapse", "--max-iter", "2.7"], "--max-iter: must be an integer"),
    (["collapse", "--out", "."], "is a directory"),
    (["collapse", "--floor-grain", "0.004"], "they shape a glued floor; add --floor glued"),
    (["collapse", "--floor", "glued", "--floor-length", "0.01"], "--floor-length: 0.01 m is shorter than the column"),
    (["collapse", "--width", "0.004"], "--width: 0.004 m holds no grain of length 0.015 m"),
    (["collapse", "--width", "0.006", "--orientation", "given"],
     "--width: 0.006 m holds no grain of length 0.015 m lying in the flow plane (--orientation given) on the rain "
     "lattice (at least 0.006623 m)"),
    (["collapse", "--dim", "2", "--L0", "0.01"], "--L0: 0.01 m holds no grain of length 0.015 m"),
    (["collapse", "--grains", "100000000"], "need about 1.2e+03 GB; cpu has"),
    (["collapse", "--out", os.path.abspath(__file__)], "exists; give --overwrite to replace it"),
    (["collapse", "--rain", "packed"], "--rain: rain 'packed' needs the rods' orientation 'flow', 'across' or "
     "'standing' (an axis of the lattice), got 'lying'"),
    (["collapse", "--rain", "packed", "--orientation", "across", "--width", "0.02"], "--rain: rain 'packed': width"),
    (["collapse", "--gate-speed", "2"], "--gate-speed: 2 m/s lifts a gate; add --gate lift"),
    (["collapse", "--restitution", "0.5"], "--restitution: 0.5 needs --law restitution"),
    (["collapse", "--orientation-a", "0.5"], "they shape the given P(theta); add --orientation given"),
    (["collapse", "--orientation", "given", "--orientation-a", "1.2"], "--orientation-a: must be in [0, 1], got 1.2"),
    (["collapse", "--orientation", "given", "--orientation-theta", "180"], "--orientation-theta: must be in [0, 180)"),
    (["collapse", "--law", "restitution", "--restitution", "1.5"], "--restitution: must be in [0, 1], got 1.5"),
    (["collapse", "--order", "symmetric"], "--order: symmetric is a Gauss-Seidel sweep order; add --method gauss_seidel"),
    (["bench", "--sizes", "abc"], "--sizes: 'abc' is not an integer"),
    (["bench", "--steps", "0"], "--steps: must be in [1, inf], got 0"),
    (["fclib", "x.dat", "--tol", "-1"], "--tol: must be >= 0"),
])
def test_command_lines_refuse_bad_values_in_one_line(args, match, tmp_path):
    # in a fresh folder: the default --out (results/column_collapse.h5) of a main job run in
    # the checkout must not stand in the way
    code, err = run_cli(*args, cwd=tmp_path)
    assert code == 2 and match in err and len(err.splitlines()) == 1 and "Traceback" not in err
    assert not os.path.exists(tmp_path / "results" / "column_collapse.h5.partial")


@pytest.mark.parametrize("centers,radii,match", [
    ([[0, 0, 1j]], [0.1], "centers must be real numbers"),  # was: the imaginary part dropped
    ([["a", 0, 0]], [0.1], "centers must be real numbers"),
    ([[0, 0, 0]], [np.inf], "radii must be finite"),
    ([[0, 0, 0]], [-0.1], "radii must be > 0"),
])
def test_shapes_refuse_bad_spheres(centers, radii, match):
    with pytest.raises(ValueError, match=match):
        gw.shapes.Shape(centers, radii)


def test_long_rods_are_cheap_and_huge_shapes_refused():
    """rod(n_spheres=10000) ran for minutes (an all-pairs breakpoint loop); its mass
    properties now come from the profile's envelope. Beyond the limit: refused."""
    with pytest.warns(RuntimeWarning, match="10000 spheres"):
        r = gw.shapes.rod(aspect_ratio=10000, diameter=0.002, n_spheres=10000)  # touching spheres end to end
    np.testing.assert_allclose(r.volume, 10000 * 4 / 3 * np.pi * 0.001**3, rtol=1e-12)
    with pytest.raises(InputError, match="at most 100000"):
        gw.shapes.rod(aspect_ratio=2e5, diameter=0.002, n_spheres=100001)
