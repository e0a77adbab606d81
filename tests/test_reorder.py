"""Re-sorting grains by cell (`Simulation.reorder`): the same contacts as a set, the warm
start carried over, the same physics to round-off, ensembles sorted scene by scene as
alone, checkpoints of a re-sorted run, and bad orders refused."""

import numpy as np
import pytest
from conftest import DIMS, settling_pile

import grainwarp as gw
from grainwarp.checks import InputError
from grainwarp.reorder import cell_order, inverse
from grainwarp.scenes import ColumnSetup, column_collapse, column_ensemble, packed_column
from grainwarp.simulation import DETECTION_FIELDS


def pair_gaps(sim, model0):
    """{(sphere, partner) in the numbering of model0, sorted for sphere pairs: gap} of a
    fresh detection."""
    c = sim.detect()
    sph = model0.sphere_permutation(sim.body_id)  # current sphere -> build sphere
    S = model0.n_spheres
    out = {}
    for a, p, g in zip(c["sphere_a"], c["partner"], c["gap"]):
        a0 = int(sph[a])
        key = tuple(sorted((a0, int(sph[p])))) if p < S else (a0, int(p))
        assert key not in out
        out[key] = float(g)
    return out


@DIMS
def test_a_resorted_pile_finds_the_same_contacts_keeps_its_warm_start_and_its_physics(dim, rng):
    """A settling pile of rods and spheres, stepped into a mixed state, then renumbered at
    random and by cell: the same sphere pairs with the same gaps (bit for bit: the same
    positions), the next step needs the sweeps the unsorted run needs (the warm start moved
    with the numbers; dropping it costs several times more), and 60 steps on the grains are
    where the unsorted run puts them, to round-off."""
    ref = settling_pile(dim, rng)
    ref.step(400)
    model0 = ref.model
    x0_before, offsets_before = model0.x0.copy(), model0.sphere_offset.numpy().copy()
    sim = ref.fork(history=True)
    cold = ref.fork(history=True)
    cold.contacts.prev_partner.fill_(-1)
    cold.contacts.prev_sphere_count.zero_()
    shuffle = rng.permutation(model0.n_bodies)
    sim.reorder(shuffle)
    np.testing.assert_array_equal(sim.body_id, shuffle)
    order = sim.reorder()
    assert not np.array_equal(order, np.arange(model0.n_bodies))
    assert sim.model is not model0 and ref.model is model0  # the shared model untouched:
    np.testing.assert_array_equal(model0.x0, x0_before)
    np.testing.assert_array_equal(model0.sphere_offset.numpy(), offsets_before)
    assert not np.array_equal(sim.model.x0, x0_before)  # the run's own model is renumbered
    np.testing.assert_array_equal(sim.state_in_build_order()["x"], ref.state.numpy()["x"])
    assert pair_gaps(sim, model0) == pair_gaps(ref, model0)
    for s in (ref, sim, cold):
        s.step(1)
    it = [int(s.stats.iterations[-1]) for s in (ref, sim, cold)]
    assert abs(it[1] - it[0]) <= 1 and it[2] > 2 * it[0], it
    ref.step(60)
    sim.step(60)
    a, b = ref.state.numpy(), sim.state_in_build_order()
    scale = float(np.abs(a["x"]).max())
    assert np.abs(a["x"] - b["x"]).max() < 1e-4 * scale
    assert np.abs(a["v"] - b["v"]).max() < 1e-2 * max(float(np.abs(a["v"]).max()), 1e-3)
    np.testing.assert_array_equal(ref.stats.contacts, sim.stats.contacts)


def test_a_shuffled_packed_column_gets_its_locality_back():
    """Grains numbered at random (a long mixed flow): a contact's two spheres are about a
    third of the column apart in memory; after the re-sort about a layer apart, as in the
    column built in order, and every contact is still found."""
    b, walls, _ = packed_column(4000, width_rods=10, length_rods=10, shuffle=True)
    sim = gw.Simulation(b.finalize("cpu"), dt=2e-4, solver=gw.SolverSettings(tol=0.0, max_iter=5))
    b1, _, _ = packed_column(4000, width_rods=10, length_rods=10)
    built = gw.Simulation(b1.finalize("cpu"), dt=2e-4, solver=gw.SolverSettings(tol=0.0, max_iter=5))

    def spread(s):
        c = s.detect()
        pair = c["partner"] < s.model.n_spheres
        return np.median(np.abs(c["partner"][pair] - c["sphere_a"][pair])), int(pair.sum())

    before, n = spread(sim)
    sim.reorder()
    after, n_after = spread(sim)
    lattice, _ = spread(built)
    assert n_after == n
    assert before > 0.1 * sim.model.n_spheres and after < 3 * lattice and after < before / 20, (before, after, lattice)
    sim.step(3)  # and it steps
    assert np.isfinite(sim.state.numpy()["x"]).all()


@pytest.mark.parametrize("dim", [3, 2])
def test_each_scene_of_a_resorted_ensemble_gives_the_bits_it_gives_resorted_alone(dim):
    """Scenes keep their bodies (each sorted from its own corner), so scene k of a
    re-sorted ensemble and the same column re-sorted alone take the same steps bit for
    bit; an order that moves a body to another scene is refused."""
    cfg = ColumnSetup(n_grains=24, diameter=0.005, L0=0.05 if dim == 3 else 0.08, width=0.032, dim=dim)
    solver = gw.SolverSettings(tol=1e-3, max_iter=60)
    seeds = (3, 11)
    b, walls = column_ensemble(cfg, seeds)
    ens = gw.Simulation(b.finalize("cpu"), dt=2e-4, solver=solver)
    ens.step(150)
    ens.reorder()
    for w in walls:
        ens.remove_wall(w["gate"])
    ens.step(100)
    n0 = ens.model.scene_bodies(0).stop
    for k, seed in enumerate(seeds):
        b1, w1 = column_collapse(ColumnSetup(**{**vars(cfg), "seed": seed}))
        alone = gw.Simulation(b1.finalize("cpu"), dt=2e-4, solver=solver)
        alone.step(150)
        alone.reorder()
        alone.remove_wall(w1["gate"])
        alone.step(100)
        got = ens.scene_state(k)
        for key in ("x", "q", "v", "w"):
            np.testing.assert_array_equal(got[key], alone.state.numpy()[key], err_msg=f"scene {k} {key}")
        np.testing.assert_array_equal(ens.body_id[ens.model.scene_bodies(k)] - k * n0, alone.body_id)
    bad = np.arange(ens.model.n_bodies)
    bad[[0, n0]] = bad[[n0, 0]]
    with pytest.raises(InputError, match="order must keep each scene's bodies"):
        ens.reorder(bad)
    with pytest.raises(InputError, match="order must be a permutation"):
        ens.reorder(np.zeros(ens.model.n_bodies, dtype=int))


@DIMS
def test_a_resorted_run_checkpoints_and_resumes_with_the_same_bits(dim, tmp_path):
    """Re-sort, checkpoint, load (rebuilding the model from the file, or reusing the model
    the run was built with): the loaded run keeps the numbering and takes the steps the
    re-sorted run takes, bit for bit."""
    setup = ColumnSetup(n_grains=40, diameter=0.005, L0=0.05 if dim == 3 else 0.08, width=0.032, dim=dim)
    b, walls = column_collapse(setup)
    model0 = b.finalize("cpu")
    sim = gw.Simulation(model0, dt=2e-4, solver=gw.SolverSettings(tol=1e-3, max_iter=60))
    sim.step(200)
    sim.reorder()
    sim.remove_wall(walls["gate"])
    sim.step(20)
    path = tmp_path / "r.ckpt.h5"
    sim.save_checkpoint(path)
    loaded = [gw.Simulation.load_checkpoint(path), gw.Simulation.load_checkpoint(path, model=model0)]
    sim.step(50)
    for other in loaded:
        np.testing.assert_array_equal(other.body_id, sim.body_id)
        other.step(50)
        for key in ("x", "q", "v", "w"):
            np.testing.assert_array_equal(other.state.numpy()[key], sim.state.numpy()[key])


def test_cell_order_sorts_by_the_slowest_axis_last_and_keeps_ties_in_order():
    b, _, _ = packed_column(200, width_rods=4, length_rods=5, shuffle=True)
    model = b.finalize("cpu")
    x = model.x0
    order = cell_order(model, x, 0.011)
    cells = np.floor((x[order] - x.min(0)) / 0.011).astype(int)
    key = (cells[:, 2] * 10**6 + cells[:, 1]) * 10**3 + cells[:, 0]
    assert np.all(np.diff(key) >= 0)
    same = np.diff(key) == 0
    assert np.all(np.diff(order)[same] > 0)
    back = model.permuted(order).permuted(inverse(order))
    for name in ("body_inv_mass", "body_sphere_start", "sphere_body", "sphere_offset", "sphere_radius"):
        np.testing.assert_array_equal(getattr(back, name).numpy(), getattr(model, name).numpy())
    np.testing.assert_array_equal(back.x0, model.x0)


@DIMS
def test_a_resorted_column_with_rolling_resistance_keeps_its_moment_warm_start(dim, rng):
    """With rolling resistance the warm start also holds each contact's moment impulse; a
    random renumbering (many pairs swap owner: impulse and moment negated) leaves the next
    step's sweeps those of the unsorted run, and its moments those of the unsorted run to
    round-off."""
    setup = ColumnSetup(n_grains=40, diameter=0.005, L0=0.05 if dim == 3 else 0.08, width=0.032, dim=dim, mu_r=0.2)
    b, _ = column_collapse(setup)
    ref = gw.Simulation(b.finalize("cpu"), dt=2e-4, solver=gw.SolverSettings(tol=1e-4, max_iter=300))
    ref.step(400)
    sim = ref.fork(history=True)
    sim.reorder(rng.permutation(ref.model.n_bodies))
    ref.step(1)
    sim.step(1)
    assert abs(int(sim.stats.iterations[-1]) - int(ref.stats.iterations[-1])) <= 1
    def moments(s):
        c = s.contact_arrays(("sphere_a", "partner"))
        sph = ref.model.sphere_permutation(s.body_id)
        M = s.contacts.M.numpy()[: c["sphere_a"].shape[0]]
        S = ref.model.n_spheres
        out = {}
        for a, p, m in zip(c["sphere_a"], c["partner"], M):
            a0, p0 = int(sph[a]), (int(sph[p]) if p < S else int(p))
            out[(a0, p0) if p >= S or a0 < p0 else (p0, a0)] = np.asarray(m) * (1 if p >= S or a0 < p0 else -1)
        return out
    ma, mb = moments(ref), moments(sim)
    assert ma.keys() == mb.keys()
    scale = max(float(np.max(np.abs(np.asarray(list(ma.values()))))), 1e-30)
    assert max(float(np.max(np.abs(ma[k] - mb[k]))) for k in ma) < 1e-3 * scale
