"""The 2D mode: planar shapes, detection, the engine's analytic checks in 2D, the 2D
fclib problems through the engine's own stages, and the planar main job."""

import os

import h5py
import numpy as np
import pytest

import grainwarp as gw
from grainwarp import shapes2d
from grainwarp.model import rotate_2d_np

G = 9.81
DATA = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data", "fclib")


# ---------------------------------------------------------------------- shapes
def test_union_of_two_disks_is_disk_area_minus_lens():
    r, d = 0.01, 0.012
    A, com, J = shapes2d.union_mass_properties_2d([[0, 0], [d, 0]], [r, r])
    lens = 2 * r * r * np.arccos(d / (2 * r)) - 0.5 * d * np.sqrt(4 * r * r - d * d)
    assert abs(A - (2 * np.pi * r * r - lens)) < 1e-12 * A
    np.testing.assert_allclose(com, [d / 2, 0], atol=1e-15)
    # the sum of two disks would count the lens twice
    A_sum = shapes2d.cluster_mass_properties_2d([[0, 0], [d, 0]], [r, r])[0]
    assert A_sum - A == pytest.approx(lens, rel=1e-9)


def test_dense_rod_of_disks_tends_to_the_stadium():
    r, span = 1.0, 2.0
    # stadium: a 2r x span rectangle and two half disks
    area = np.pi * r * r + 2 * r * span
    half = np.pi * r * r / 2 * span**2 / 4 + span * 2 / 3 * r**3 + np.pi * r**4 / 4
    polar = 2 * half + span * 2 * r * (span**2 + 4 * r * r) / 12
    errs = []
    for n in (5, 20, 80):
        s = shapes2d.rod_2d(1 + span / (2 * r), 2 * r, n_disks=n)
        errs.append((abs(s.area - area) / area, abs(s.polar_moment - polar) / polar))
        assert s.mass_method.startswith("union")
    errs = np.array(errs)
    assert np.all(np.diff(errs, axis=0) < 0), errs  # converges as disks are added
    assert errs[-1].max() < 2e-4


def test_union_matches_monte_carlo(rng):
    c = rng.uniform(-1, 1, (6, 2))
    r = rng.uniform(0.4, 0.9, 6)
    A, com, J = shapes2d.union_mass_properties_2d(c, r)
    n = 400_000
    p = rng.uniform(-2, 2, (n, 2))
    inside = (np.linalg.norm(p[:, None] - c[None], axis=2) < r).any(1)
    frac = inside.mean()
    assert abs(A - 16 * frac) < 4 * 16 * np.sqrt(frac * (1 - frac) / n)
    pin = p[inside]
    np.testing.assert_allclose(com, pin.mean(0), atol=4 * pin.std(0).max() / np.sqrt(len(pin)))
    np.testing.assert_allclose(J / A, np.cov(pin.T), atol=6e-3)


def test_disjoint_disks_use_the_cluster_sum_and_agree_with_the_union():
    c = np.array([[0.0, 0.0], [0.03, 0.0], [0.0, 0.025]])
    r = np.array([0.01, 0.008, 0.012])
    s = shapes2d.disk_cluster(c, r)
    assert s.mass_method == "cluster-sum"
    A, com, J = shapes2d.union_mass_properties_2d(c, r)
    assert s.area == pytest.approx(A, rel=1e-12)
    np.testing.assert_allclose(s.second_moment, J, rtol=1e-10, atol=1e-18)


@pytest.mark.parametrize("bad", [dict(centers=[[0, 0]], radii=[-1.0]), dict(centers=np.zeros((0, 2)), radii=[]),
                                 dict(centers=[[0, 0, 0]], radii=[1.0]), dict(centers=[[np.nan, 0]], radii=[1.0])])
def test_bad_planar_shapes(bad):
    with pytest.raises(ValueError, match="radii|centers|empty"):
        shapes2d.Shape2D(**bad)


def test_template_stored_in_principal_frame():
    # a rod drawn at 30 degrees: the template's long axis is x, the grain keeps its pose
    ang = np.deg2rad(30.0)
    xs = np.linspace(-0.01, 0.01, 3)
    c = np.stack([xs * np.cos(ang), xs * np.sin(ang)], 1) + [0.1, 0.2]
    s = shapes2d.disk_cluster(c, np.full(3, 0.005))
    b = gw.ModelBuilder(dim=2)
    t = b.add_shape(s, 1000.0)
    tm = b.templates[t]
    assert abs(tm.offsets[:, 1]).max() < 1e-12
    assert tm.q_principal[0] == pytest.approx(ang)
    b.add_grain(t, (0.0, 0.0), angle=0.0)
    model = b.finalize("cpu")
    world = model.sphere_world(model.x0, model.q0)
    np.testing.assert_allclose(world, c, atol=1e-7)
    assert model.body_inertia.numpy()[0] == pytest.approx(1000.0 * s.polar_moment, rel=1e-6)


def test_builder_checks_dimensions():
    b = gw.ModelBuilder(dim=2)
    with pytest.raises(TypeError, match="Shape2D"):
        b.add_shape(gw.shapes.sphere(0.01), 1000.0)
    t = b.add_shape(shapes2d.disk(0.01), 1000.0)
    with pytest.raises(ValueError, match="pos"):
        b.add_grain(t, (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="angle"):
        b.add_grains(t, np.zeros((1, 2)), quat=np.array([[0, 0, 0, 1.0]]))
    with pytest.raises(ValueError, match="normal"):
        b.add_line((0, 0, 1))
    with pytest.raises(ValueError, match="lo"):
        b.add_box((0, 0, 0), (1, 1, 1))
    with pytest.raises(ValueError, match="vel"):
        b.add_grains(t, np.zeros((2, 2)) + [[0, 0], [0.1, 0]], vel=np.zeros((3, 2)))
    with pytest.raises(TypeError, match="Shape "):
        gw.ModelBuilder(dim=3).add_shape(shapes2d.disk(0.01), 1000.0)
    with pytest.raises(ValueError, match="dim"):
        gw.ModelBuilder(dim=4)
    b.add_grain(t, (0.0, 0.0))
    with pytest.raises(ValueError, match="overlap"):
        b.add_grain(t, (0.015, 0.0))
        b.finalize("cpu")
    model = gw.ModelBuilder(dim=2)
    model.add_grain(model.add_shape(shapes2d.disk(0.01), 1.0), (0.0, 0.0))
    with pytest.raises(ValueError, match="gravity"):
        gw.Simulation(model.finalize("cpu"), dt=1e-4, gravity=(0, 0, -G))


# ---------------------------------------------------------------------- detection
def brute_force_2d(model, alert):
    sx = model.sphere_world(model.x0, model.q0)
    sb = model.sphere_body.numpy()
    r = model.sphere_radius.numpy().astype(np.float64)
    n = len(r)
    pairs = {}
    for i in range(n):
        d = np.linalg.norm(sx[i + 1:] - sx[i], axis=1) - r[i] - r[i + 1:]
        for j in np.nonzero(d < alert)[0] + i + 1:
            if sb[j] != sb[i]:
                pairs[(i, int(j))] = d[j - i - 1]
    for w, wall in enumerate(model.wall_host):
        if wall["kind"] == 0:
            d = sx @ wall["normal"] - wall["offset"] - r
        else:
            cl = np.clip(sx, wall["lo"], wall["hi"])
            inside = np.minimum(sx - wall["lo"], wall["hi"] - sx).min(1)  # centre inside: nearest face
            d = np.where(inside > 0, -inside, np.linalg.norm(sx - cl, axis=1)) - r
        for i in np.nonzero(d < alert)[0]:
            pairs[(int(i), n + w)] = d[i]
    return pairs, sx, r


def test_detection_matches_brute_force_2d(rng):
    b = gw.ModelBuilder(dim=2, mu=0.3)
    ts = []
    for k in (1, 2, 4):
        ts.append(b.add_shape(shapes2d.disk_cluster(rng.normal(scale=0.01, size=(k, 2)), rng.uniform(0.003, 0.008, k)), 1.0))
    n = 300
    pos = rng.uniform(-0.2, 0.05, size=(n, 2))  # negative coordinates on purpose
    for i in range(n):
        b.add_grain(ts[i % 3], pos[i], angle=rng.uniform(0, 2 * np.pi))
    b.add_line((0, 1), (0, -0.18))
    b.add_line((1, 0), (-0.19, 0))
    b.add_box((-0.1, -0.1), (-0.05, -0.06))
    model = b.finalize("cpu", overlap_tol=np.inf)
    alert = 0.003
    sim = gw.Simulation(model, dt=1e-4, alert=alert, capacity=16)  # tiny: regrowth exercised
    c = sim.detect()
    found = list(zip(c["sphere_a"].tolist(), c["partner"].tolist()))
    assert len(set(found)) == len(found), "duplicate contacts (a z layer visited twice?)"
    ref, sx, r = brute_force_2d(model, alert)
    assert len(ref) > 300
    for pair in set(found) ^ set(ref):
        assert abs(ref.get(pair, alert) - alert) < 1e-6, f"pair {pair} missed or spurious"
    for k, pair in enumerate(found):
        if pair in ref:
            assert abs(c["gap"][k] - ref[pair]) < 1e-6
    pa = c["partner"] < model.n_spheres
    i, j = c["sphere_a"][pa], c["partner"][pa]
    d = sx[j] - sx[i]
    np.testing.assert_allclose(c["normal"][pa], d / np.linalg.norm(d, axis=1)[:, None], atol=2e-5)
    assert c["normal"].shape[1] == 2 and c["W"].shape[1:] == (2, 2)


# ---------------------------------------------------------------------- physics
def flat_pair(r=(0.006, 0.004), spread=0.02):
    """Two unequal disks whose bottoms touch y = 0: the centre of mass is off the middle of
    the contacts, so W_nt != 0 (a coupled 2D contact problem)."""
    r = np.asarray(r)
    return shapes2d.disk_cluster(np.stack([[-spread, spread], r], 1), r, name="flat2")


def on_line(shape, mu=0.5, y=0.0):
    b = gw.ModelBuilder(dim=2, mu=mu)
    t = b.add_shape(shape, 2500.0)
    b.add_grain(t, (0.0, y))
    b.add_line((0, 1), (0, 0), mu=mu)
    return b.finalize("cpu")


@pytest.mark.parametrize("shape", [shapes2d.disk(0.01), flat_pair()], ids=["disk", "flat2"])
def test_rest_on_a_line_without_drift(shape):
    model = on_line(shape, y=0.01 if shape.name == "disk" else 0.0)
    sim = gw.Simulation(model, dt=1e-4, solver=gw.SolverSettings(tol=1e-6, max_iter=200))
    x0 = sim.state.numpy()["x"].copy()
    sim.step(2000)
    st = sim.state.numpy()
    assert np.abs(st["x"] - x0).max() < 1e-6 * shape.radii.min()
    assert abs(st["q"][0] - model.q0[0]) < 1e-6
    assert np.abs(st["v"]).max() < 1e-5 and abs(st["w"][0]) < 1e-4
    s = sim.stats.arrays()
    assert np.all(s["contacts"] == len(shape.radii)) and np.all(s["separate"] == 0)


def incline_2d(theta_deg, mu, steps=1500, dt=1e-4):
    th = np.deg2rad(theta_deg)
    sim = gw.Simulation(on_line(flat_pair(), mu=mu), dt=dt, gravity=(G * np.sin(th), -G * np.cos(th)),
                        solver=gw.SolverSettings(tol=1e-6, max_iter=300))
    vs = []
    for _ in range(steps // 100):
        sim.step(100)
        vs.append(sim.state.numpy()["v"][0].copy())
    return sim, np.array(vs), th


@pytest.mark.parametrize("mu", [0.3, 0.6])
def test_incline_threshold_2d(mu):
    sim, vs, _ = incline_2d(np.degrees(np.arctan(mu)) - 3.0, mu)
    assert np.abs(vs).max() < 1e-5, "sticks below tan(theta) = mu"
    sim, vs, th = incline_2d(np.degrees(np.arctan(mu)) + 6.0, mu)
    a_ref = G * (np.sin(th) - mu * np.cos(th))
    t = (np.arange(len(vs)) + 1) * 100 * sim.dt
    a = np.polyfit(t[2:], vs[2:, 0], 1)[0]
    assert abs(a - a_ref) < 0.01 * a_ref, (a, a_ref)
    assert np.abs(vs[:, 1]).max() < 1e-4 and abs(sim.state.numpy()["w"][0]) < 1e-3  # slides flat
    W = sim.contact_arrays()["W"]
    assert np.abs(W[:, 0, 1]).max() > 0.05 * W[:, 0, 0].max(), "the flat pair must couple n and t"


def angular_momentum_2d(model, st):
    m = model.body_mass_host
    I = model.body_inertia.numpy().astype(np.float64)
    x, v = st["x"].astype(np.float64), st["v"].astype(np.float64)
    return float(np.sum(I * st["w"] + m * (x[:, 0] * v[:, 1] - x[:, 1] * v[:, 0])))


def test_collision_conserves_momentum_2d():
    b = gw.ModelBuilder(dim=2, mu=0.4)
    t1 = b.add_shape(flat_pair(), 2500.0)
    t2 = b.add_shape(shapes2d.rod_2d(3.0, 0.012, n_disks=3), 1500.0)
    b.add_grain(t1, (-0.04, 0.0), vel=(1.0, 0.1), omega=5.0)
    b.add_grain(t2, (0.04, 0.004), angle=0.6, vel=(-0.5, 0.0), omega=-2.0)
    model = b.finalize("cpu")
    sim = gw.Simulation(model, dt=1e-4, gravity=(0, 0), solver=gw.SolverSettings(tol=1e-6, max_iter=500))
    m = model.body_mass_host[:, None]
    st = sim.state.numpy()
    p0, L0, E0 = np.sum(m * st["v"], 0), angular_momentum_2d(model, st), sim.kinetic_energy()
    sim.step(800)
    st = sim.state.numpy()
    s = sim.stats.arrays()
    assert (s["separate"] < s["contacts"]).any(), "the grains must have collided"
    assert np.linalg.norm(np.sum(m * st["v"], 0) - p0) < 1e-5 * np.linalg.norm(p0)
    # no rotation-update error in the plane: L is conserved to float32 round-off
    assert abs(angular_momentum_2d(model, st) - L0) < 1e-5 * abs(L0)
    assert sim.kinetic_energy() < E0 * (1 + 1e-6)


def settling_pile_2d(rng, steps=1000):
    b = gw.ModelBuilder(dim=2, mu=0.5)
    ts = b.add_shape(shapes2d.disk(0.005), 2500.0)
    tr = b.add_shape(shapes2d.rod_2d(2.5, 0.008, n_disks=3), 2500.0)
    pos = np.stack(np.meshgrid(np.arange(4), np.arange(6), indexing="ij"), -1).reshape(-1, 2) * 0.024
    pos = pos + 0.0125 + rng.uniform(-0.001, 0.001, pos.shape)
    for i, p in enumerate(pos):
        b.add_grain(ts if i % 2 else tr, p, angle=rng.uniform(0, np.pi), vel=rng.normal(scale=0.1, size=2))
    b.add_line((0, 1), (0, 0), mu=0.5)
    b.add_line((1, 0), (0, 0), mu=0.3)
    b.add_line((-1, 0), (0.097, 0), mu=0.3)
    return gw.Simulation(b.finalize("cpu"), dt=2e-4, solver=gw.SolverSettings(tol=1e-5, max_iter=300))


def test_settling_pile_never_gains_energy_2d(rng):
    sim = settling_pile_2d(rng)
    m = sim.model.body_mass_host

    def energy():
        return sim.kinetic_energy() + float(np.sum(m * G * sim.state.numpy()["x"][:, 1]))

    E = [energy()]
    for _ in range(100):
        sim.step(10)
        E.append(energy())
    E = np.array(E)
    scale = float(np.sum(m)) * G * 0.005
    assert E[-1] < E[0] - 0.5 * scale, "the pile must have fallen and dissipated"
    assert np.max(np.diff(E)) < 1e-4 * scale, f"energy rose by {np.max(np.diff(E)) / scale:.2e} m g d"
    summ = sim.stats.summary()
    assert summ["path_unresolved"] == 0 and summ["ill_posed_total"] == 0


def test_same_2d_scene_twice_is_bit_identical():
    runs = []
    for _ in range(2):
        sim = settling_pile_2d(np.random.default_rng(7))
        sim.step(300)
        runs.append(sim.state.numpy())
    for k in ("x", "q", "v", "w"):
        np.testing.assert_array_equal(runs[0][k], runs[1][k])


def test_delassus_blocks_match_the_assembled_h_m_h(rng):
    """The engine's 2x2 blocks (with W_nt) equal the diagonal blocks of H M^-1 H^T."""
    from grainwarp import assemble

    sim = settling_pile_2d(rng)
    sim.step(300)
    p = assemble.assemble(sim)
    Wd = p.W.toarray()
    blocks = np.stack([Wd[2 * c: 2 * c + 2, 2 * c: 2 * c + 2] for c in range(p.n_contacts)])
    W = sim.contacts.W.numpy()[: p.n_contacts].astype(np.float64)
    np.testing.assert_allclose(W, blocks, rtol=1e-4, atol=1e-6 * np.abs(blocks).max())
    assert np.abs(blocks[:, 0, 1]).max() > 1e-3 * np.abs(blocks[:, 0, 0]).max()
    # the engine's sweep solves this problem: its impulses from the step are near a solution
    # of the assembled problem once the step converged tightly
    sim.solver.tol = 1e-7
    sim.solver.max_iter = 3000
    gw.stages.solve(*sim.stage_args)
    P = sim.contacts.P.numpy()[: p.n_contacts].astype(np.float64).ravel()
    assert gw.fclib.error(p, P) < 1e-5


def test_restitution_and_gate_2d():
    b = gw.ModelBuilder(dim=2, mu=0.0)
    t = b.add_shape(shapes2d.disk(0.01), 2500.0)
    b.add_grain(t, (0, 0.0101), vel=(0, -1.0))
    b.add_line((0, 1), mu=0.0)
    sim = gw.Simulation(b.finalize("cpu"), dt=1e-5, gravity=(0, 0), law="restitution", restitution=0.5)
    sim.step(200)
    assert abs(sim.state.numpy()["v"][0, 1] - 0.5) < 1e-4
    b = gw.ModelBuilder(dim=2, mu=0.3)
    t = b.add_shape(shapes2d.disk(0.005), 2500.0)
    b.add_grain(t, (0.0, 0.005))
    b.add_line((0, 1), mu=0.0)
    gate = b.add_line((-1, 0), (0.00501, 0), mu=0.0)
    b.add_box((0.05, 0.0), (0.06, 0.02), mu=0.0)
    sim = gw.Simulation(b.finalize("cpu"), dt=1e-4, gravity=(2.0, -G))
    sim.step(300)
    assert sim.state.numpy()["x"][0, 0] < 1e-4
    sim.remove_wall(gate)
    sim.step(3000)
    assert abs(sim.state.numpy()["x"][0, 0] - 0.045) < 1e-5, "stopped by the box"


# ---------------------------------------------------------------------- fclib through the engine
@pytest.mark.skipif(not os.path.isdir(DATA), reason="shared fclib data not present")
def test_global_2d_fclib_problem_through_the_engine_stages():
    from grainwarp import fclib, fclib_engine

    p = fclib.load(os.path.join(DATA, "gfc2d_granularflowonwall_00069_00350.dat"))
    res = fclib_engine.solve_global_2d(p, gw.SolverSettings(tol=1e-7, max_iter=5000, warm_start=False))
    assert res["reconstruction_error"] < 1e-12  # the file's H is exactly a rigid-body one
    assert res["error"] < 1e-6, res["error"]
    assert res["paths"][3:].sum() == 0
    # INDEX.md's reference solution has 19 separated, 47 sticking, 3 sliding contacts
    assert tuple(res["paths"][:3]) == (19, 47, 3)
    # the engine's reactions agree with Gauss-Seidel on the condensed problem
    gs = fclib.solve(p, method="gauss_seidel", tol=1e-7, max_iter=2000, check_every=5)
    np.testing.assert_allclose(res["r"], gs.r, atol=1e-4 * np.abs(gs.r).max())
    # the plain relaxed sweep (no mass splitting) through the same stages
    relaxed = fclib_engine.solve_global_2d(p, gw.SolverSettings(tol=1e-7, max_iter=5000, warm_start=False,
                                                                mass_split=False, relaxation=0.5))
    assert relaxed["error"] < 1e-6 and relaxed["iterations"] < 5000


@pytest.mark.skipif(not os.path.isdir(DATA), reason="shared fclib data not present")
@pytest.mark.parametrize("name", ["FrictionContactProblem00071.dat", "fc2d_granularflowonwall_02020_00213.dat"])
def test_local_2d_fclib_problems_with_the_engine_local_solver(name):
    """Local problems carry no bodies: they go through the assembled Jacobi sweep, which
    calls the engine's own 2D closed-form solver (`solve_local`)."""
    from grainwarp import fclib

    p = fclib.load(os.path.join(DATA, name))
    res = fclib.solve(p, method="jacobi_scaled", tol=1e-4, max_iter=6000, check_every=10)  # 4350 sweeps on the 2020 one
    assert res.error <= 1e-4, res.error


def test_planar_rotation_helper():
    v = np.array([[1.0, 0.0], [0.0, 2.0]])
    np.testing.assert_allclose(rotate_2d_np(np.array([np.pi / 2, np.pi / 2]), v), [[0, 1], [-2, 0]], atol=1e-15)


# ---------------------------------------------------------------------- main job
def test_planar_column_collapse_main_job(tmp_path):
    import importlib.util

    path = os.path.join(os.path.dirname(__file__), "..", "examples", "column_collapse.py")
    spec = importlib.util.spec_from_file_location("column_collapse", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path / "c2.h5"
    res = mod.main(["--dim", "2", "--grains", "24", "--L0", "0.05", "--settle-max", "0.3", "--run-max", "0.1",
                    "--quiet", "--out", str(out)])
    assert res["H0"] > 0 and np.isfinite(res["runout"]) and res["orientation_n"] == 24
    with h5py.File(out) as f:
        assert f["model"].attrs["dim"] == 2
        assert f["frames/x"].shape[1:] == (24, 2) and f["frames/q"].shape[1:] == (24,)
        assert f["frames/sphere_x"].shape[2] == 3 and np.all(f["frames/sphere_x"][:, :, 2] == 0)
        assert f["final/w"].shape == (24,)
        assert "runout" in f["results"].attrs
    assert os.path.exists(tmp_path / "c2.png")
