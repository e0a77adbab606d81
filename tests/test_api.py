"""Bad input, determinism, contact-capacity regrowth, shapes, HDF5 output, the main job."""

import os
import sys

import h5py
import numpy as np
import pytest

import grainwarp as gw
from grainwarp.scenes import ColumnSetup, column_collapse

EXAMPLES = os.path.join(os.path.dirname(__file__), "..", "examples")


def one_sphere_builder():
    b = gw.ModelBuilder()
    t = b.add_shape(gw.shapes.sphere(0.01), 1000.0)
    return b, t


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize("radius", [0.0, -1.0, np.nan])
def test_bad_radius(radius):
    with pytest.raises(ValueError, match="radius"):
        gw.shapes.sphere(radius)
    with pytest.raises(ValueError, match="radii"):
        gw.shapes.Shape(np.zeros((1, 3)), np.array([radius]))


def test_bad_shapes():
    with pytest.raises(ValueError, match="at least one sphere"):
        gw.shapes.Shape(np.zeros((0, 3)), np.zeros(0))
    with pytest.raises(ValueError, match="shape"):
        gw.shapes.Shape(np.zeros((2, 3)), np.ones(3))
    with pytest.raises(ValueError, match="aspect_ratio"):
        gw.shapes.rod(0.5, 0.01)
    with pytest.raises(ValueError, match="diameter"):
        gw.shapes.rod(3.0, -0.01)
    with pytest.raises(ValueError, match="overlap"):
        gw.shapes.rod(3.0, 0.01, overlap=1.0)


@pytest.mark.parametrize("density", [0.0, -5.0, np.inf])
def test_bad_density(density):
    b = gw.ModelBuilder()
    with pytest.raises(ValueError, match="density"):
        b.add_shape(gw.shapes.sphere(0.01), density)


def test_bad_friction():
    with pytest.raises(ValueError, match="mu"):
        gw.ModelBuilder(mu=-0.1)
    b, t = one_sphere_builder()
    with pytest.raises(ValueError, match="mu"):
        b.add_plane((0, 0, 1), mu=-1.0)
    with pytest.raises(ValueError, match="mu"):
        b.add_box((0, 0, 0), (1, 1, 1), mu=np.nan)


@pytest.mark.parametrize("field,value", [("pos", (np.nan, 0, 0)), ("pos", (np.inf, 0, 0)),
                                         ("vel", (0, np.nan, 0)), ("omega", (0, 0, np.inf))])
def test_non_finite_state(field, value):
    b, t = one_sphere_builder()
    kw = {"pos": (0, 0, 0), field: value}
    with pytest.raises(ValueError, match=field):
        b.add_grain(t, **kw)
    assert b.n_bodies == 0  # nothing half-added


def test_zero_quaternion_and_shapes_of_arrays():
    b, t = one_sphere_builder()
    with pytest.raises(ValueError, match="quat"):
        b.add_grain(t, (0, 0, 0), quat=(0, 0, 0, 0))
    with pytest.raises(ValueError, match="vel has 1 rows but pos has 2"):
        b.add_grains(t, np.zeros((2, 3)), vel=np.zeros((1, 3)))
    with pytest.raises(ValueError, match="template"):
        b.add_grain(7, (0, 0, 0))


def test_empty_scene_and_bad_dt():
    b, t = one_sphere_builder()
    with pytest.raises(ValueError, match="empty"):
        b.finalize("cpu")
    b.add_grain(t, (0, 0, 0.5))
    model = b.finalize("cpu")
    for dt in (0.0, -1e-3, np.nan):
        with pytest.raises(ValueError, match="dt"):
            gw.Simulation(model, dt=dt)
    with pytest.raises(ValueError, match="relaxation"):
        gw.Simulation(model, dt=1e-3, solver=gw.SolverSettings(relaxation=1.5))
    with pytest.raises(ValueError, match="law"):
        gw.Simulation(model, dt=1e-3, law="elastic")


def test_overlapping_start_positions():
    b, t = one_sphere_builder()
    b.add_grain(t, (0, 0, 0))
    b.add_grain(t, (0.0199, 0, 0))  # 0.1 mm overlap = 1% of r: within tolerance
    b.finalize("cpu")
    b.add_grain(t, (0.0, 0.015, 0))  # 5 mm overlap with grain 0
    with pytest.raises(ValueError, match="overlap"):
        b.finalize("cpu")
    b2, t2 = one_sphere_builder()
    b2.add_grain(t2, (0, 0, 0.005))
    b2.add_plane((0, 0, 1))
    with pytest.raises(ValueError, match="wall"):
        b2.finalize("cpu")


def test_failed_run_leaves_no_file(tmp_path):
    from grainwarp.io import RunWriter

    b, t = one_sphere_builder()
    b.add_grain(t, (0, 0, 0.5))
    model = b.finalize("cpu")
    path = str(tmp_path / "run.h5")
    with RunWriter(path, model, {"a": 1}) as w:
        w.frame(model.state().numpy())
    assert os.path.exists(path)
    size = os.path.getsize(path)
    with pytest.raises(RuntimeError):
        with RunWriter(path, model, {"a": 2}) as w:
            w.frame(model.state().numpy())
            raise RuntimeError("interrupted")
    assert os.path.getsize(path) == size and not os.path.exists(path + ".partial")
    with h5py.File(path) as f:
        assert f.attrs["a"] == 1


# ---------------------------------------------------------------- determinism and capacity
def small_column(n=60, capacity=None):
    setup = ColumnSetup(n_grains=n, diameter=0.005, L0=0.05, width=0.032)
    b, walls = column_collapse(setup)
    model = b.finalize("cpu")
    return gw.Simulation(model, dt=2e-4, solver=gw.SolverSettings(tol=1e-3, max_iter=50), capacity=capacity), walls


def test_same_scene_twice_is_bit_identical():
    out = []
    for _ in range(2):
        sim, walls = small_column()
        sim.step(250)
        sim.remove_wall(walls["gate"])
        sim.step(100)
        out.append((sim.state.numpy(), sim.stats.arrays()))
    for k in ("x", "q", "v", "w"):
        np.testing.assert_array_equal(out[0][0][k], out[1][0][k])
    for k in out[0][1]:
        np.testing.assert_array_equal(out[0][1][k], out[1][1][k])
    assert out[0][1]["contacts"].max() > 20


def test_capacity_regrowth_drops_nothing():
    big, _ = small_column(capacity=100000)
    small, _ = small_column(capacity=8)
    big.step(300)
    small.step(300)
    assert small.contacts.capacity > 8
    for k in ("x", "q", "v", "w"):
        np.testing.assert_array_equal(big.state.numpy()[k], small.state.numpy()[k])
    np.testing.assert_array_equal(big.stats.contacts, small.stats.contacts)


# ---------------------------------------------------------------- shapes
def test_shape_mass_properties():
    s = gw.shapes.sphere(0.02)
    assert np.isclose(s.volume, 4 / 3 * np.pi * 0.02**3)
    np.testing.assert_allclose(s.inertia, np.eye(3) * 0.4 * s.volume * 0.02**2, rtol=1e-12)
    # two overlapping spheres: lens subtracted once
    r, dd = 1.0, 1.0
    rod = gw.shapes.rod(1.5, 2.0, n_spheres=2)  # centres 1 apart, radius 1
    lens = np.pi * (4 * r + dd) * (2 * r - dd) ** 2 / 12
    assert np.isclose(rod.volume, 2 * 4 / 3 * np.pi - lens, rtol=1e-10)
    # a dense rod of spheres tends to the capsule
    cap = gw.shapes.rod(4.0, 1.0, n_spheres=200)
    L, R = 3.0, 0.5
    assert np.isclose(cap.volume, np.pi * R**2 * L + 4 / 3 * np.pi * R**3, rtol=1e-4)
    ix = np.pi * R**4 * L / 2 + 8 / 15 * np.pi * R**5
    assert np.isclose(cap.inertia[0, 0], ix, rtol=1e-3)
    # separate spheres: sums with the parallel-axis term
    cl = gw.shapes.Shape(np.array([[-1.0, 0, 0], [1.0, 0, 0]]), np.array([0.5, 0.5]))
    v1 = 4 / 3 * np.pi * 0.125
    assert np.isclose(cl.inertia[1, 1], 2 * (0.4 * v1 * 0.25 + v1 * 1.0))


def test_template_principal_frame():
    c = np.array([[0.0, 0, 0], [0.02, 0.02, 0.0], [0.0, 0.0, 0.03]])
    shape = gw.shapes.Shape(c, np.array([0.01, 0.007, 0.005]))
    b = gw.ModelBuilder()
    t = b.add_shape(shape, 1000.0)
    q = np.array([0.1, 0.2, 0.3, 0.9])
    b.add_grain(t, (1.0, 2.0, 3.0), quat=q)
    model = b.finalize("cpu")
    # the world sphere centres equal the shape placed by (pos, quat)
    from grainwarp.model import quat_rotate_np

    qn = q / np.linalg.norm(q)
    expect = np.array([1.0, 2.0, 3.0]) + quat_rotate_np(np.tile(qn, (3, 1)), c)
    sim = gw.Simulation(model, dt=1e-3)
    gw.stages.detect(*sim.stage_args)
    np.testing.assert_allclose(sim.scratch.sphere_x.numpy(), expect, atol=1e-6)
    # inertia of the template is diagonal in its principal frame
    tm = model.templates[t]
    R = np.linalg.eigh(shape.inertia)[1]
    assert np.allclose(np.sort(tm.inertia), np.sort(np.linalg.eigvalsh(shape.inertia)) * 1000.0)
    assert R.shape == (3, 3)


# ---------------------------------------------------------------- main job
def test_column_collapse_example_runs(tmp_path):
    sys.path.insert(0, EXAMPLES)
    import column_collapse as cc

    out = str(tmp_path / "col.h5")
    res = cc.main(["--grains", "40", "--settle-max", "0.05", "--run-max", "0.05", "--frame-every", "0.01",
                   "--out", out, "--quiet"])
    assert np.isfinite(res["runout"]) and res["steps"] == 500
    with h5py.File(out) as f:
        assert f["frames/x"].shape[1:] == (40, 3) and f["frames/x"].shape[0] == 11
        assert f["frames/sphere_x"].shape[1:] == (120, 3)
        assert len(f["stats/iterations"]) == 500
        assert f.attrs["grains"] == 40 and "runout" in f["results"].attrs
        assert f["final/q"].shape == (40, 4)
    assert os.path.getsize(str(tmp_path / "col.png")) > 10000


def test_host_snapshots_do_not_alias_the_live_state():
    b, t = one_sphere_builder()
    b.add_grain(t, (0, 0, 0.5))
    sim = gw.Simulation(b.finalize("cpu"), dt=1e-3)
    before = sim.state.numpy()
    sim.step(10)
    assert before["x"][0, 2] == 0.5 and sim.state.numpy()["x"][0, 2] < 0.5
