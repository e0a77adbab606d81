"""Ensembles (ModelBuilder.combine): scene k of an ensemble gives the bits the same scene
gives alone, scenes never touch, each converges on its own; bad input is refused."""

import numpy as np
import pytest

import grainwarp as gw
from grainwarp.checks import InputError
from grainwarp.scenes import ColumnSetup, column_collapse, column_ensemble

KEYS = ("x", "q", "v", "w", "L")


def setup(dim, n=24, **kw):
    return ColumnSetup(n_grains=n, diameter=0.005, L0=0.05 if dim == 3 else 0.08, width=0.032, dim=dim, **kw)


def run(builder, walls, solver, steps=(150, 150), use_graph=True):
    """Settle, open every scene's gate, run on; the simulation."""
    sim = gw.Simulation(builder.finalize("cpu"), dt=2e-4, solver=solver, use_graph=use_graph)
    sim.step(steps[0])
    for w in walls:
        sim.remove_wall(w["gate"])
    sim.step(steps[1])
    return sim


SOLVERS = {
    "law": dict(tol=1e-3, max_iter=60),
    "change": dict(tol=1e-3, max_iter=60, stop="change"),
    "nesterov": dict(tol=1e-3, max_iter=60, method="nesterov"),
    # rolling resistance in the accelerated sweep, and each scene's own flow reference velocity
    "nesterov_flow": dict(tol=1e-2, max_iter=60, method="nesterov", reference="flow"),
}


@pytest.mark.parametrize("dim", [3, 2])
@pytest.mark.parametrize("solver", list(SOLVERS))
def test_each_scene_of_an_ensemble_gives_the_bits_it_gives_alone(dim, solver):
    """Three columns of other seeds in one model, stepped together, against each run alone:
    state and every per-step statistic (sweeps, contacts, residuals) equal bit for bit,
    while the scenes converge in different numbers of sweeps."""
    seeds = (3, 11, 5)
    cfg = setup(dim, mu_r=0.1 if solver in ("law", "nesterov_flow") else 0.0)
    b, walls = column_ensemble(cfg, seeds)
    sim = run(b, walls, gw.SolverSettings(**SOLVERS[solver]))
    assert sim.model.n_scenes == 3
    sweeps = []
    for k, seed in enumerate(seeds):
        b1, w1 = column_collapse(ColumnSetup(**{**vars(cfg), "seed": seed}))
        alone = run(b1, [w1], gw.SolverSettings(**SOLVERS[solver]))
        got, want = sim.scene_state(k), alone.state.numpy()
        for key in KEYS:
            np.testing.assert_array_equal(got[key], want[key], err_msg=f"scene {k} {key}")
        a, e = sim.stats.scene(k).arrays(), alone.stats.arrays()
        for name in e:
            np.testing.assert_array_equal(a[name], e[name], err_msg=f"scene {k} stats {name}")
        sweeps.append(e["iterations"])
        assert e["contacts"].max() > 20
    # the scenes did converge on their own: their sweep counts differ on some steps
    assert np.any(sweeps[0] != sweeps[1]) or np.any(sweeps[1] != sweeps[2])
    merged = sim.stats.summary()
    assert merged["scenes"] == 3 and merged["iterations_max"] == max(int(s.max()) for s in sweeps)


def test_scenes_at_one_place_never_touch():
    """The same column twice at the same place (same seed): without the scene filter every
    grain would overlap its twin; with it each copy moves exactly as the column alone, and
    no contact joins bodies of two scenes."""
    cfg = setup(3, n=20)
    b, walls = column_ensemble(cfg, (7, 7))
    sim = gw.Simulation(b.finalize("cpu"), dt=2e-4, solver=gw.SolverSettings(tol=1e-3, max_iter=60))
    sim.step(200)
    a, c = sim.scene_state(0), sim.scene_state(1)
    for key in KEYS:
        np.testing.assert_array_equal(a[key], c[key])
    con = sim.contact_arrays(("body_a", "body_b", "partner"))
    n = sim.model.scene_bodies(0).stop
    grains = con["body_b"] >= 0
    assert grains.sum() > 10
    assert np.all((con["body_a"][grains] < n) == (con["body_b"][grains] < n))
    walls_hit = con["partner"][~grains] - sim.model.n_spheres
    assert np.all((con["body_a"][~grains] < n) == (walls_hit < sim.model.scene_walls(0).stop))
    alone = gw.Simulation(column_collapse(ColumnSetup(**{**vars(cfg), "seed": 7}))[0].finalize("cpu"), dt=2e-4,
                          solver=gw.SolverSettings(tol=1e-3, max_iter=60))
    alone.step(200)
    np.testing.assert_array_equal(a["x"], alone.state.numpy()["x"])


def test_the_contact_list_does_not_depend_on_the_grid():
    """Each sphere's contacts come in partner order, so a grid of other cell counts (an
    ensemble's) lists the same contacts in the same order."""
    b, _ = column_collapse(setup(3, n=40))
    sim = gw.Simulation(b.finalize("cpu"), dt=2e-4)
    sim.step(150)
    ref = sim.detect()
    for g in (8, 31):
        sim.scratch.set_grid_shape((g, g, g), sim.device)
        sim.scratch.launch.clear()
        got = sim.detect()
        for k in ref:
            np.testing.assert_array_equal(got[k], ref[k])
    sa, p = ref["sphere_a"], ref["partner"]
    pairs = p < sim.model.n_spheres
    same = (sa[1:] == sa[:-1]) & pairs[1:] & pairs[:-1]
    assert np.all(p[1:][same] > p[:-1][same])


def test_a_scene_that_diverges_is_named():
    """A non-finite velocity in one scene stops the batch and names that scene."""
    b, walls = column_ensemble(setup(2, n=12), (1, 2, 3))
    sim = gw.Simulation(b.finalize("cpu"), dt=2e-4)
    sim.step(5)
    v = sim.state.body_v.numpy()
    v[sim.model.scene_bodies(2).start] = np.nan
    sim.state.body_v.assign(v)
    with pytest.raises(FloatingPointError, match="in scene 2"):
        sim.step(5)
    assert sim.steps_done == 5


def test_bad_ensembles_are_refused():
    b3, _ = column_collapse(setup(3, n=4))
    b2, _ = column_collapse(setup(2, n=4))
    with pytest.raises(InputError, match="builders"):
        gw.ModelBuilder.combine([])
    with pytest.raises(InputError, match=r"builders\[1\].dim"):
        gw.ModelBuilder.combine([b3, b2])
    with pytest.raises(InputError, match=r"builders\[1\].mu "):
        gw.ModelBuilder.combine([b3, gw.ModelBuilder(mu=0.1)])
    with pytest.raises(InputError, match=r"builders\[1\] must be a ModelBuilder"):
        gw.ModelBuilder.combine([b3, "b"])
    with pytest.raises(InputError, match=r"builders\[0\] has no grains"):
        gw.ModelBuilder.combine([gw.ModelBuilder(), b3])
    with pytest.raises(InputError, match="seeds"):
        column_ensemble(setup(3, n=4), 5)
    with pytest.raises(InputError, match="seeds"):
        column_ensemble(setup(3, n=4), [])
    with pytest.raises(InputError, match=r"seeds\[1\]"):
        column_ensemble(setup(3, n=4), [1, 2.5])
    both = gw.ModelBuilder.combine([b3, b3])
    with pytest.raises(InputError, match="ensemble"):
        both.add_plane((0, 0, 1))
    with pytest.raises(InputError, match="ensemble"):
        gw.ModelBuilder.combine([both, b3])
    model = both.finalize("cpu")
    with pytest.raises(InputError, match="ensemble"):
        gw.Simulation(model, dt=1e-4, solver=gw.SolverSettings(method="gauss_seidel"))
    with pytest.raises(InputError, match="scene"):
        model.scene_bodies(2)
    sim = gw.Simulation(model, dt=1e-4)
    with pytest.raises(InputError, match="scene"):
        sim.scene_state(-1)
    with pytest.raises(InputError, match="scene"):
        sim.stats.scene(2)


def test_an_ensemble_resumes_from_its_checkpoint_bit_for_bit(tmp_path):
    """2N steps against N, checkpoint, load, N: the same bits and per-scene statistics."""
    b, walls = column_ensemble(setup(2, n=16), (4, 9))
    model = b.finalize("cpu")
    solver = gw.SolverSettings(tol=1e-3, max_iter=60)
    whole = gw.Simulation(model, dt=2e-4, solver=solver)
    whole.step(120)
    half = gw.Simulation(model, dt=2e-4, solver=solver)
    half.step(60)
    half.save_checkpoint(tmp_path / "e.h5")
    again = gw.Simulation.load_checkpoint(tmp_path / "e.h5")
    assert again.model.n_scenes == 2
    again.step(60)
    for key in KEYS:
        np.testing.assert_array_equal(again.state.numpy()[key], whole.state.numpy()[key])
    for k in range(2):
        a, e = again.stats.scene(k).arrays(), whole.stats.scene(k).arrays()
        for name in e:
            np.testing.assert_array_equal(a[name], e[name])


def test_a_scenes_contacts_and_measures_are_those_it_has_alone():
    """contact_arrays(scene=k) numbers bodies, spheres and walls as the scene alone does;
    the network measures of the scene equal those of the scene run alone."""
    cfg = setup(3, n=24)
    b, walls = column_ensemble(cfg, (2, 8))
    sim = gw.Simulation(b.finalize("cpu"), dt=2e-4, solver=gw.SolverSettings(tol=1e-3, max_iter=60))
    sim.step(200)
    alone = gw.Simulation(column_collapse(ColumnSetup(**{**vars(cfg), "seed": 8}))[0].finalize("cpu"), dt=2e-4,
                          solver=gw.SolverSettings(tol=1e-3, max_iter=60))
    alone.step(200)
    got, want = sim.contact_arrays(scene=1), alone.contact_arrays()
    assert set(got) == set(want) and len(want["P"]) > 20
    for k in want:
        np.testing.assert_array_equal(got[k], want[k], err_msg=k)
    from grainwarp import analysis

    ms = analysis.network_measures(sim.model, sim.scene_state(1), got, sim.dt, scene=1)
    ma = analysis.network_measures(alone.model, alone.state.numpy(), want, alone.dt)
    for k in ("z", "fabric_anisotropy", "nematic_S", "orientation_a"):
        assert ms[k] == ma[k], k


def test_replicate_builds_scenes_from_one_description():
    """ModelBuilder.replicate(scene, n, seeds): the scenes' extras and first walls, and the
    seeds refused when they do not match n."""
    def scene(seed):
        return column_collapse(setup(2, n=6, seed=seed))

    b, walls, first = gw.ModelBuilder.replicate(scene, 3, seeds=[5, 6, 7])
    model = b.finalize("cpu")
    assert model.n_scenes == 3 and first == [0, 3, 6] and walls[1]["gate"] == 2
    assert [model.scene_walls(k) for k in range(3)] == [slice(0, 3), slice(3, 6), slice(6, 9)]
    assert model.wall_host[first[2] + walls[2]["gate"]]["name"] == "gate"
    with pytest.raises(InputError, match=r"seeds must hold n = 3"):
        gw.ModelBuilder.replicate(scene, 3, seeds=[1, 2])
    with pytest.raises(InputError, match=r"seeds\[0\]"):
        gw.ModelBuilder.replicate(scene, 1, seeds=[-1])
    with pytest.raises(InputError, match="scene must be a function"):
        gw.ModelBuilder.replicate("column", 2)
    with pytest.raises(InputError, match="n must be"):
        gw.ModelBuilder.replicate(scene, 0)
