"""Immersed grains (grainwarp.fluid): the fluid at rest, the porosity, the momentum
exchange, one settling sphere against Stokes, determinism, and bad input."""

import os

import numpy as np
import pytest
import warp as wp

from grainwarp import fluid as gf
from grainwarp.kernels import fluid_coupling as kc
from grainwarp import shapes
from grainwarp.builder import ModelBuilder
from grainwarp.checks import InputError
from grainwarp.simulation import Simulation
from grainwarp.union import solid_fraction

from conftest import G, requires_cuda

RHO_S, RHO_F = 2500.0, 1000.0


def immersed(grains, h, n, sides=None, mu_f=1e-3, rho_f=RHO_F, drag="di_felice", floor=True, shape=None,
             device="cpu", **fluid):
    """A model of `shape` grains (default a sphere of diameter 2 mm) at the given
    positions in a fluid box of n cells of width h from the origin."""
    b = ModelBuilder(mu=0.3)
    t = b.add_shape(shape or shapes.sphere(1e-3), RHO_S)
    for x in grains:
        b.add_grain(t, x)
    if floor:
        b.add_plane([0, 0, 1], [0, 0, 0])
    b.add_fluid(rho_f, mu_f, h, [0, 0, 0], list(np.asarray(n) * h), sides=sides, drag=drag, **fluid)
    return b.finalize(device)


def test_fluid_at_rest_is_hydrostatic_and_a_resting_grain_weighs_its_buoyant_weight():
    """Open top: p = rho_f g (H - z) at the cell centres, the fluid stays at rest, and a
    sphere resting on the floor presses on it with (m - rho_f V) g dt per step."""
    h, n = 0.006, (4, 4, 6)
    d = 2e-3
    m = immersed([[0.012, 0.012, d / 2]], h, n, sides={"z_hi": "open"})
    sim = Simulation(m, 1e-3)
    sim.step(30)
    fr = sim.scratch.fluid
    f = fr.fields()
    z = fr.cell_centres()[..., 2]
    p_exact = RHO_F * G * (n[2] * h - z)
    assert np.max(np.abs(f["p"] - p_exact)) < 1e-4 * RHO_F * G * n[2] * h
    assert np.max(np.abs(f["u"])) < 1e-5 * G * 1e-3  # (measured 1.1e-6 g dt: the pressure solve's tolerance)
    V = np.pi * d**3 / 6
    c = sim.contact_arrays(("body_b", "P"))
    floor = c["body_b"] < 0
    assert floor.sum() == 1
    np.testing.assert_allclose(c["P"][floor][0, 0], (RHO_S - RHO_F) * V * G * 1e-3, rtol=2e-3)
    assert sim.stats.fluid["unconverged_solves"] == 0


def test_closed_box_pressure_gradient_is_hydrostatic():
    h, n = 0.006, (3, 3, 5)
    m = immersed([[0.009, 0.009, 1e-3]], h, n)
    sim = Simulation(m, 1e-3)
    sim.step(10)
    p = sim.scratch.fluid.fields()["p"]
    np.testing.assert_allclose(np.diff(p, axis=2), -RHO_F * G * h, rtol=1e-4)
    assert np.max(np.abs(np.diff(p, axis=0))) < 1e-5 * RHO_F * G * h


def _rods(rng, count, box, d=1e-3, aspect=4, spheres=5):
    """Non-overlapping rods of overlapping spheres at random positions and orientations
    inside box (lo, hi)."""
    rod = shapes.rod(aspect, d, spheres)
    lo, hi = np.asarray(box[0]), np.asarray(box[1])
    reach = 0.5 * aspect * d
    placed, quats = [], []
    for _ in range(100 * count):
        if len(placed) == count:
            break
        x = rng.uniform(lo + reach, hi - reach)
        if all(np.linalg.norm(x - y) > 2 * reach + 1e-4 for y in placed):
            placed.append(x)
            q = rng.normal(size=4)
            quats.append(q / np.linalg.norm(q))
    assert len(placed) == count, "the box is too small for that many rods"
    return rod, np.array(placed), np.array(quats)


def test_porosity_counts_overlaps_once_and_integrates_to_the_grains_union_volume(rng):
    h, L = 0.004, 0.024
    rod, x, q = _rods(rng, 40, ([0, 0, 0], [L] * 3), spheres=9)
    b = ModelBuilder(mu=0.3)
    t = b.add_shape(rod, RHO_S)
    b.add_grains(t, x, quat=q)
    b.add_fluid(RHO_F, 1e-3, h, [0, 0, 0], [L] * 3)
    sim = Simulation(b.finalize("cpu"), 1e-4)
    sim.step(1)
    eps = sim.scratch.fluid.fields()["eps"]
    solid = float(np.sum(1.0 - eps)) * h**3
    tmpl = sim.model.templates[0]
    union = 40 * tmpl.mass / tmpl.density
    assert abs(solid - union) < 1e-6 * union
    # the union volume itself, by an independent voxel count of the spheres' union
    sx = sim.model.sphere_world(sim.model.x0, sim.model.q0)
    r = sim.model.sphere_radius.numpy()
    voxel = float(np.sum(solid_fraction(sx, r, [0, 0, 0], [L] * 3, (48, 48, 48), sub=4))) * (L / 48) ** 3
    assert abs(voxel - union) < 0.01 * union
    assert np.sum(4 / 3 * np.pi * r**3) > 1.5 * union  # the spheres' own volumes overlap


def test_porosity_is_continuous_as_a_grain_crosses_a_cell_face():
    """A sphere moved across a cell face in steps of h / 50: no cell's porosity jumps by
    more than the kernel's slope allows (V / V_cell / 50), where a nearest-cell count
    would jump by V / V_cell at the face."""
    h, n = 0.006, (4, 4, 4)
    m = immersed([[0.009, 0.009, 0.009]], h, n, floor=False)  # y, z at a cell centre
    sim = Simulation(m, 1e-4, gravity=(0, 0, 0))
    fr = sim.scratch.fluid
    V = np.pi * (2e-3) ** 3 / 6
    prev, jumps = None, []
    for x in np.linspace(0.009, 0.015, 51):  # from the centre of cell 1 to the centre of cell 2
        sim.state.body_x.assign(np.array([[x, 0.009, 0.009]], np.float32))
        from grainwarp import stages

        stages.sphere_positions(*sim.stage_args)
        gf.porosity(fr, sim.scratch.sphere_x)
        e = fr.eps.numpy().copy()
        if prev is not None:
            jumps.append(np.max(np.abs(e - prev)))
        prev = e
    assert max(jumps) < 1.05 * V / h**3 / 50
    assert max(jumps) > 0.9 * V / h**3 / 50  # it does move


@pytest.mark.parametrize("coupling", ["mixture", "set_i"])
def test_drag_impulse_on_the_grains_is_deposited_opposite_in_the_fluid(coupling):
    """No gravity, a rod moving through a fluid at rest: the grain's momentum change over
    a step equals minus what the fluid receives, to the float32 round-off of the velocities
    it is measured from, and the integer deposit holds the same total to its quantum."""
    h, n = 0.006, (5, 5, 5)
    rod = shapes.rod(4, 1e-3, 5)
    b = ModelBuilder(mu=0.3)
    t = b.add_shape(rod, RHO_S)
    b.add_grain(t, [0.015, 0.015, 0.015], vel=[0.05, -0.02, 0.03], omega=[3.0, 1.0, -2.0])
    b.add_fluid(RHO_F, 1e-3, h, [0, 0, 0], [0.03] * 3, coupling=coupling)
    sim = Simulation(b.finalize("cpu"), 1e-4, gravity=(0, 0, 0))
    fr = sim.scratch.fluid
    m = sim.model.body_mass_host[0]
    for _ in range(3):
        v0 = sim.state.body_v.numpy()[0].astype(np.float64)
        fr.exchange_sum.zero_()
        from grainwarp import fluid, stages

        args = sim.stage_args
        stages.clear_step_stats(*args)
        stages.reference_velocity(*args)
        stages.detect(*args)
        stages.free_velocities(*args)
        fluid.couple(*args)
        stages.prepare_contacts(*args)
        stages.solve(*args)
        stages.finish(*args)
        fluid.exchange(*args)
        # the grain's momentum change less its pressure force (Set I: the fluid carries
        # -eps grad p itself; only the drag is exchanged)
        pressure = 1e-4 * fr.sphere_pressure.numpy().astype(np.float64).sum(axis=0)
        dp_grain = m * (sim.state.body_v.numpy()[0].astype(np.float64) - v0) - pressure
        to_fluid = fr.exchange_sum.numpy()[0]
        assert np.linalg.norm(dp_grain) > 1e-9
        ulp = m * 4 * np.finfo(np.float32).eps * np.max(np.abs(v0))  # of m (v1 - v0) in float32
        np.testing.assert_allclose(to_fluid, -dp_grain, rtol=0, atol=ulp)
        assert ulp < 1e-3 * np.linalg.norm(dp_grain)
        q = RHO_F * h**3 / float(gf.kg.MOM_UNITS)
        deposited = fr.exchange.numpy()[:3].sum(axis=1) * q
        np.testing.assert_allclose(deposited, to_fluid, rtol=0, atol=5 * 8 * q)
        fluid.advance(*args)


@pytest.mark.parametrize("coupling", ["set_i", "mixture"])
def test_the_coupling_stiffness_is_the_step_over_the_drag_response_time(coupling):
    """stats.fluid["max_coupling"] is dt B / m: for a Stokes sphere 18 mu dt / (rho_s d^2),
    over eps^2 with the mixture coupling (its drag beta / eps^2); only set I, whose explicit
    pressure force diverges past about 1 in a packed bed, warns above fluid.COUPLING_LIMIT,
    once, naming the dt that would meet it."""
    import warnings

    h, n, d, mu = 0.006, (3, 3, 4), 2e-3, 0.5
    for dt in (1e-4, 4e-3):
        sim = Simulation(immersed([[0.009, 0.009, 0.012]], h, n, mu_f=mu, drag="stokes", sides={"z_hi": "open"},
                                  coupling=coupling), dt)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            sim.step(3)
        e = float(sim.scratch.fluid.sphere_eps.numpy()[0]) if coupling == "mixture" else 1.0
        assert e < 1.0 if coupling == "mixture" else e == 1.0
        expected = 18 * mu * dt / (RHO_S * d**2) / e**2
        assert sim.stats.fluid["max_coupling"] == pytest.approx(expected, rel=1e-5)
        said = [str(w.message) for w in caught if "dt B / m" in str(w.message)]
        warn = coupling == "set_i" and expected > gf.COUPLING_LIMIT
        assert len(said) == int(warn)
        if warn:
            assert f"{dt * gf.COUPLING_LIMIT / expected:.3g}" in said[0]


@pytest.mark.parametrize("coupling", ["mixture", "set_i"])
def test_a_sphere_settles_at_the_stokes_velocity(coupling):
    """Creeping flow (Re about 0.007), cells 10 diameters wide: the settling velocity is
    the Stokes velocity (rho_s - rho_f) g d^2 / (18 mu) within 3 % (docs/immersed.md: the
    error against h / d), with either coupling."""
    d, mu, rho_f = 2e-3, 1.0, 1260.0
    h, n = 10 * d, (6, 6, 8)
    m = immersed([[3 * h, 3 * h, 6 * h]], h, n, mu_f=mu, rho_f=rho_f, drag="stokes", coupling=coupling)
    sim = Simulation(m, 1e-3)
    sim.step(150)
    u = -sim.state.body_v.numpy()[0, 2]
    u_stokes = (RHO_S - rho_f) * G * d**2 / (18 * mu)
    assert abs(u / u_stokes - 1) < 0.03
    assert u / u_stokes > 1.0  # the fluid it drags along (docs/immersed.md)


def _stirring_rods(device="cpu", steps=30, use_graph=None, seed=5, **fluid):
    """12 rods (seed's random placement) settling onto a floor in water for `steps` steps
    of 2e-4 s, in a box of 3 x 3 x 4 cells of 6 mm with an open top: the simulation."""
    rod, x, q = _rods(np.random.default_rng(seed), 12, ([0, 0, 0.004], [0.018, 0.018, 0.018]))
    b = ModelBuilder(mu=0.3)
    t = b.add_shape(rod, RHO_S)
    b.add_grains(t, x, quat=q)
    b.add_plane([0, 0, 1], [0, 0, 0])
    b.add_fluid(RHO_F, 1e-3, 0.006, [0, 0, 0], [0.018, 0.018, 0.024], sides={"z_hi": "open"}, **fluid)
    sim = Simulation(b.finalize(device), 2e-4, **({} if use_graph is None else dict(use_graph=use_graph)))
    sim.step(steps)
    return sim


def test_immersed_runs_are_bit_for_bit_repeatable(rng):
    rod, x, q = _rods(rng, 12, ([0, 0, 0.004], [0.018, 0.018, 0.018]))

    def run():
        b = ModelBuilder(mu=0.3)
        t = b.add_shape(rod, RHO_S)
        b.add_grains(t, x, quat=q)
        b.add_plane([0, 0, 1], [0, 0, 0])
        b.add_fluid(RHO_F, 1e-3, 0.006, [0, 0, 0], [0.018, 0.018, 0.024], sides={"z_hi": "open"})
        sim = Simulation(b.finalize("cpu"), 2e-4)
        sim.step(40)
        return sim.state.body_x.numpy().copy(), sim.scratch.fluid.vel.numpy().copy()

    (x1, v1), (x2, v2) = run(), run()
    assert np.array_equal(x1, x2) and np.array_equal(v1, v2)
    assert np.max(np.abs(v1)) > 0  # the grains stirred the fluid


@pytest.mark.parametrize("change, match", [
    (dict(rho_f=0.0), "Fluid.density"),
    (dict(mu_f=-1.0), "Fluid.viscosity"),
    (dict(h=0.003, n=(6, 6, 6)), "Fluid.spacing = 0.003 is below 2 grain diameters"),
    (dict(sides={"top": "open"}), "unknown side 'top'"),
    (dict(sides={"z_hi": "porous"}), "z_hi"),
    (dict(every=1.5), "Fluid.every"),
    (dict(inflow={"z_lo": 0.1}), "not an inflow side"),
    (dict(drag="newton"), "Fluid.drag"),
])
def test_bad_fluid_input_names_the_parameter(change, match):
    kw = dict(h=0.006, n=(3, 3, 3))
    kw.update(change)
    h = kw.pop("h")
    with pytest.raises(InputError, match=match):
        m = immersed([[0.009, 0.009, 0.009]], h, kw.pop("n"), **kw)
        Simulation(m, 1e-3)


def test_fluid_box_must_contain_the_grains_and_hold_whole_cells():
    with pytest.raises(InputError, match="must contain the grains; sphere 0"):
        Simulation(immersed([[0.0005, 0.009, 0.009]], 0.006, (3, 3, 3)), 1e-3)
    b = ModelBuilder()
    with pytest.raises(InputError, match="whole number"):
        b.add_fluid(RHO_F, 1e-3, 0.006, [0, 0, 0], [0.02, 0.018, 0.018])
    with pytest.raises(InputError, match="3D only"):
        ModelBuilder(dim=2).add_fluid(RHO_F, 1e-3, 0.006, [0, 0, 0], [0.018] * 3)


def test_the_pressure_solves_cap_follows_the_grid():
    """Default cap: max(400, 10 x the longest side), since the CG's iterations grow with the
    grid's side (306 at 41^3 cells, more than 400 at 61^3 on an H100); a cap given is kept,
    and a bad one is refused by name."""
    from grainwarp.fluid import Fluid

    def cap(n, **kw):
        return Fluid(RHO_F, 1e-3, 0.01, (0, 0, 0), tuple(0.01 * k for k in n), **kw).check().max_iter

    assert cap((9, 9, 9)) == 400 and cap((61, 61, 61)) == 610 and cap((10, 10, 120)) == 1200
    assert cap((61, 61, 61), max_iter=50) == 50
    with pytest.raises(InputError, match="Fluid.max_iter"):
        cap((9, 9, 9), max_iter=0)
    assert immersed([[0.009, 0.009, 0.009]], 0.006, (3, 3, 3)).fluid.max_iter == 400  # through add_fluid


def test_explicit_viscous_limit_is_refused_with_the_numbers():
    with pytest.raises(InputError, match="nu dt_f / h"):
        Simulation(immersed([[0.009, 0.009, 0.009]], 0.006, (3, 3, 3), mu_f=100.0), 1e-3)


def test_fluid_every_k_steps_matches_its_own_dt():
    """every = 2: the fluid's step is 2 dt, and after an odd number of grain steps (the
    fluid stepped on every second one) its pressure is hydrostatic."""
    h, n = 0.006, (3, 3, 4)
    sim = Simulation(immersed([[0.009, 0.009, 1e-3]], h, n, sides={"z_hi": "open"}, every=2), 5e-4)
    sim.step(9)
    z = sim.scratch.fluid.cell_centres()[..., 2]
    np.testing.assert_allclose(sim.scratch.fluid.fields()["p"], RHO_F * G * (n[2] * h - z), rtol=1e-4)
    assert sim.scratch.fluid.dt == pytest.approx(1e-3)


@requires_cuda
def test_cuda_immersed_graph_equals_eager():
    def run(use_graph):
        sim = _stirring_rods("cuda:0", use_graph=use_graph)
        return sim.state.body_x.numpy().copy(), sim.scratch.fluid.vel.numpy().copy()

    (x1, v1), (x2, v2) = run(True), run(False)
    np.testing.assert_allclose(x1, x2, rtol=0, atol=1e-6)
    np.testing.assert_allclose(v1, v2, rtol=0, atol=1e-6)


def test_immersed_run_writes_its_fluid_fields_to_hdf5_with_an_xdmf_grid(tmp_path):
    """RunWriter stores eps, p and u per frame (x fastest) and the sidecar has a fluid grid
    of the cells' dimensions whose cell data are those datasets."""
    import xml.etree.ElementTree as ET

    import h5py

    from grainwarp.io import RunWriter

    h, n = 0.006, (3, 4, 5)
    sim = Simulation(immersed([[0.009, 0.012, 0.009]], h, n, sides={"z_hi": "open"}), 1e-3)
    path = str(tmp_path / "immersed.h5")
    with RunWriter(path, sim.model, {"case": "immersed"}) as w:
        for _ in range(2):
            sim.step(5)
            st = sim.state.numpy()
            w.frame(st, step=sim.steps_done, fluid=sim.scratch.fluid.fields())
        with pytest.raises(InputError, match="has a fluid"):
            w.frame(st, step=sim.steps_done)
        w.finish(st, {}, {})
    f_last = sim.scratch.fluid.fields()
    with h5py.File(path, "r") as f:
        assert f["fluid/eps"].shape == (2, 5, 4, 3) and f["fluid/u"].shape == (2, 5, 4, 3, 3)
        np.testing.assert_array_equal(f["fluid/p"][1], f_last["p"].transpose(2, 1, 0))
        np.testing.assert_array_equal(f["fluid/u"][1], f_last["u"].transpose(2, 1, 0, 3))
        assert f["fluid/solid"].shape == (2, 5, 4, 3) and f["fluid/solid"].dtype == np.uint8
    root = ET.parse(w.sidecar).getroot()
    fluid = [g for g in root.iter("Grid") if g.get("Name") == "fluid" and g.get("GridType") == "Uniform"]
    assert len(fluid) == 2
    assert fluid[0].find("Topology").get("Dimensions") == "6 5 4"
    names = [a.get("Name") for a in fluid[1].findall("Attribute")]
    assert names == ["porosity", "pressure", "velocity", "solid"]
    assert "immersed.h5:/fluid/u" in ET.tostring(fluid[1], encoding="unicode")


def test_the_main_job_runs_an_immersed_column_and_writes_the_fluid(tmp_path, monkeypatch):
    """`grainwarp collapse --fluid-density 1000`: the column settles and collapses in water,
    the output holds the fluid's frames beside the grains'; stopped by SIGTERM-like
    interruption and resumed, it ends with the uninterrupted run's bits."""
    import h5py

    from grainwarp import collapse

    out = str(tmp_path / "wet.h5")
    args = ["--grains", "30", "--aspect", "2", "--spheres", "2", "--diameter", "0.004", "--L0", "0.03",
            "--width", "0.016", "--settle-max", "0.02", "--run-max", "0.02", "--frame-every", "0.01",
            "--fluid-density", "1000", "--out", out, "--quiet"]
    with pytest.warns(RuntimeWarning, match="did not come to rest within --settle-max = 0.02 s"):
        res = collapse.main(args)
    assert np.isfinite(res["runout"]) and res["settled_at_rest"] is False
    with h5py.File(out) as f:
        assert f["results"].attrs["settled_at_rest"] == False  # noqa: E712 (an HDF5 attribute)
        frames = f["frames/time"].shape[0]
        assert f["fluid/eps"].shape[0] == frames and f["fluid/u"].shape[-1] == 3
        assert f["fluid/eps"][-1].min() < 0.95  # the column is in it
        assert f.attrs["fluid_density"] == 1000.0
        final = f["final/x"][()]
        fluid_last = f["fluid/u"][-1]
        # the gate (x = L0) holds the liquid while it stands: the cells wholly beyond it at rest
        h, nx = float(f["fluid"].attrs["spacing"]), int(f["fluid"].attrs["shape"][0])
        beyond = np.arange(nx) * h >= 0.03 - 1e-9
        standing = f["frames/wall_active"][()].all(axis=1)
        u = f["fluid/u"][()]
        assert standing.any() and (~standing).any()
        assert np.all(u[standing][..., beyond, :] == 0.0) and np.max(np.abs(u[standing][..., ~beyond, :])) > 0
        assert np.max(np.abs(u[~standing][..., beyond, :])) > 0  # open: the liquid follows the grains
        solid = f["fluid/solid"][()].astype(bool)
        assert solid[standing][..., beyond].all() and not solid[standing][..., ~beyond].any()
        assert not solid[~standing].any()
    # the same run checkpointed every frame, killed after its second checkpoint, resumed
    out2 = str(tmp_path / "wet2.h5")
    args2 = args + ["--checkpoint-every", "1"]
    args2[args2.index(out)] = out2
    calls = {"n": 0}
    real = collapse.save_checkpoint

    def save_then_stop(*a, **k):
        real(*a, **k)
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt

    monkeypatch.setattr(collapse, "save_checkpoint", save_then_stop)
    collapse.main(args2)
    assert calls["n"] >= 2  # it was stopped
    monkeypatch.setattr(collapse, "save_checkpoint", real)
    collapse.main(args2 + ["--resume"])
    with h5py.File(out2) as f:
        assert np.array_equal(f["final/x"][()], final)
        assert np.array_equal(f["fluid/u"][-1], fluid_last)
        assert f["fluid/u"].shape[0] == f["frames/time"].shape[0]


@pytest.mark.parametrize("law", sorted(gf.DRAGS))
def test_the_terminal_velocity_balances_the_buoyant_weight_by_each_law(law):
    """`fluid.terminal_velocity` (the immersed rest test's speed scale): the Stokes law's
    is (rho_s - rho_f) g d^2 / (18 mu); every law's drag at it equals the buoyant weight,
    and at Re << 1 every law's drag tends to Stokes' (Di Felice's (0.63 + 4.8 / sqrt(Re))^2
    to 23.04 / Re, 4 % below; Wen and Yu and the sphere's Holzer-Sommerfeld to 24 / Re)."""
    d, rho_s, rho, mu = 2e-3, 2500.0, 1000.0, 0.1
    u = gf.terminal_velocity(law, rho, mu, d, rho_s)
    weight = (rho_s - rho) * np.pi * d**3 / 6 * 9.81
    assert gf.drag_force(law, rho, mu, d, u) == pytest.approx(weight, rel=1e-12)
    stokes = (rho_s - rho) * 9.81 * d * d / (18 * mu)
    if law == "stokes":
        assert u == pytest.approx(stokes, rel=1e-12)
    creeping = gf.drag_force(law, rho, 10.0, d, 1e-6) / gf.drag_force("stokes", rho, 10.0, d, 1e-6)
    assert creeping == pytest.approx(23.04 / 24 if law == "di_felice" else 1.0, rel=2e-3)
    if law != "stokes":
        assert u < stokes  # inertia adds drag: Re of 0.56 to 0.6 here
    assert gf.terminal_velocity(law, rho, mu, d, 900.0) == 0.0  # a grain that floats does not settle


@wp.kernel
def _clear_fluid_drag(law: int, rho: float, mu: float, d: float, u: wp.array(dtype=float), out: wp.array(dtype=float)):
    i = wp.tid()
    out[i] = kc.drag_coefficient(law, rho, mu, d, 1.0, u[i]) * u[i]


def test_the_host_drag_law_is_the_kernels_in_the_clear_fluid():
    """`fluid.drag_force` (float64, host) against `kernels/fluid_coupling.drag_coefficient` at eps = 1
    (float32) for the three per-sphere laws, Re from 1e-3 to 2e3."""
    rho, mu, d = 1000.0, 1e-3, 1e-3
    u = np.geomspace(1e-6, 2.0, 25)
    for law in ("di_felice", "gidaspow", "stokes"):
        out = wp.zeros(len(u), dtype=float, device="cpu")
        wp.launch(_clear_fluid_drag, len(u), inputs=[gf.DRAGS[law], rho, mu, d, wp.array(u, dtype=float, device="cpu"),
                                                     out], device="cpu")
        ref = [gf.drag_force(law, rho, mu, d, x) for x in u]
        np.testing.assert_allclose(out.numpy(), ref, rtol=2e-5, err_msg=law)


def test_an_immersed_column_is_at_rest_only_once_its_grains_have_stopped(tmp_path):
    """In a viscous liquid the energy test alone (mean kinetic energy below rest m g d)
    opens the gate while grains still sediment: 16 spheres of 4 mm in 0.1 Pa s. With
    --rest-speed 0 the settling ended at 0.625 s with the 99th percentile of the grains'
    speeds at 2.5 mm/s (measured), above 0.02 u_t = 1.76 mm/s; with the default (0.02)
    it went on to 0.775 s (1.3 mm/s), the column a little denser."""
    import h5py

    from grainwarp import collapse
    from grainwarp.mainjob import phase_end

    assert phase_end(0.2, 1.0, 2.0, 9.0, 1e-3) == (True, True)
    assert phase_end(0.2, 1.0, 2.0, 9.0, 1e-3, 0.5, 0.4) == (False, False)
    assert phase_end(0.2, 1.0, 2.0, 9.0, 1e-3, 0.3, 0.4) == (True, True)
    res = {}
    for rs in ("0", "0.02"):
        out = str(tmp_path / f"rest{rs}.h5")
        res[rs] = collapse.main(["--grains", "16", "--aspect", "1", "--spheres", "1", "--diameter", "0.004",
                                 "--L0", "0.02", "--width", "0.012", "--dt", "5e-4", "--settle-max", "2",
                                 "--frame-every", "0.025", "--fluid-density", "1000", "--fluid-viscosity", "0.1",
                                 "--rest-speed", rs, "--settle-only", "--out", out, "--quiet"])
        with h5py.File(out) as f:
            assert f.attrs["rest_speed"] == float(rs)
            assert f["results"].attrs["rest_speed"] == res[rs]["rest_speed"]  # a number, 0 for no speed test
    u_t = gf.terminal_velocity("di_felice", 1000.0, 0.1, 0.004, 2500.0)
    limit = res["0.02"]["rest_speed"]
    assert res["0"]["rest_speed"] == 0.0 and limit == pytest.approx(0.02 * u_t, rel=1e-5)
    assert res["0"]["settled_at_rest"] and res["0.02"]["settled_at_rest"]
    assert res["0"]["grain_speed_p99_final"] > limit  # the energy test let a moving grain through
    assert res["0.02"]["grain_speed_p99_final"] < limit
    assert res["0.02"]["settle_time"] > res["0"]["settle_time"]


@pytest.mark.parametrize("extra, match", [(["--dim", "2"], "3D only"), (["--replicas", "2"], "one replica")])
def test_immersed_main_job_refuses_what_it_cannot_do(extra, match, tmp_path, capsys):
    from grainwarp import collapse

    with pytest.raises(SystemExit):
        collapse.parse(["--fluid-density", "1000", "--out", str(tmp_path / "x.h5")] + extra)
    assert match in capsys.readouterr().err


def _wet_rods_whole_and_half(rng):
    """Ten rods in a fluid box with an open top: (model, a run of 40 steps, one of 20)."""
    rod, x, q = _rods(rng, 10, ([0, 0, 0.004], [0.018, 0.018, 0.018]))
    b = ModelBuilder(mu=0.3)
    t = b.add_shape(rod, RHO_S)
    b.add_grains(t, x, quat=q)
    b.add_plane([0, 0, 1], [0, 0, 0])
    b.add_fluid(RHO_F, 1e-3, 0.006, [0, 0, 0], [0.018, 0.018, 0.024], sides={"z_hi": "open"})
    model = b.finalize("cpu")
    whole = Simulation(model, 2e-4)
    whole.step(40)
    half = Simulation(model, 2e-4)
    half.step(20)
    return model, whole, half


def test_an_immersed_checkpoint_goes_on_with_the_same_bits(rng, tmp_path):
    """2N steps, or N steps, a checkpoint, a Simulation loaded from it (from the file alone
    and with the build model) and N more: the same grains and the same fluid, bit for bit."""
    model, whole, half = _wet_rods_whole_and_half(rng)
    path = str(tmp_path / "wet.ckpt.h5")
    half.save_checkpoint(path)
    for again in (Simulation.load_checkpoint(path), Simulation.load_checkpoint(path, model=model)):
        again.step(20)
        assert np.array_equal(again.state.body_x.numpy(), whole.state.body_x.numpy())
        assert np.array_equal(again.scratch.fluid.vel.numpy(), whole.scratch.fluid.vel.numpy())
        assert np.array_equal(again.scratch.fluid.p.numpy(), whole.scratch.fluid.p.numpy())
        assert again.model.fluid.spacing == 0.006


def test_an_immersed_fork_carries_the_fluid_and_the_grains_own_masses(rng):
    """A fork of an immersed run at its own settings goes on with the uninterrupted run's
    bits (the fluid's fields carried over, the grains' own inverse masses, not the step's
    mobility); a fork at half the dt gives the fluid half the step and the same bodies."""
    model, whole, half = _wet_rods_whole_and_half(rng)
    fork = half.fork(history=True)
    np.testing.assert_array_equal(fork.scratch.fluid.inv_mass0.numpy(), model.body_inv_mass.numpy())
    fork.step(20)
    assert fork.steps_done == 40
    for name in ("body_x", "body_v", "body_q"):
        np.testing.assert_array_equal(getattr(fork.state, name).numpy(), getattr(whole.state, name).numpy())
    np.testing.assert_array_equal(fork.scratch.fluid.vel.numpy(), whole.scratch.fluid.vel.numpy())
    np.testing.assert_array_equal(fork.scratch.fluid.p.numpy(), whole.scratch.fluid.p.numpy())
    finer = half.fork(dt=1e-4)
    assert finer.scratch.fluid.dt == pytest.approx(1e-4)
    finer.step(40)
    assert np.abs(finer.state.body_x.numpy() - whole.state.body_x.numpy()).max() < 1e-4
    assert finer.stats.fluid["unconverged_solves"] == 0


def _holzer_sommerfeld(re, phi, cross):
    return (8 / (re * np.sqrt(cross)) + 16 / (re * np.sqrt(phi)) + 3 / (np.sqrt(re) * phi**0.75)
            + 0.42 * 10 ** (0.4 * (-np.log10(phi)) ** 0.2) / cross)


def test_grain_shape_factors_of_a_sphere_and_a_rod():
    """The equivalent ellipsoid of a sphere is the sphere (sphericity 1); a rod of aspect 3
    is a prolate one whose sphericity lies within 6 % of the spherocylinder's of the same
    aspect (0.840) and below it (the union of three spheres is waisted)."""
    b = ModelBuilder()
    b.add_shape(shapes.sphere(1e-3), RHO_S)
    b.add_shape(shapes.rod(3, 2e-3, 3), RHO_S)
    ax, phi, d = gf.grain_shape_factors(b.templates[0])
    np.testing.assert_allclose(ax, 1e-3, rtol=1e-6)
    assert phi == pytest.approx(1.0, abs=1e-6) and d == pytest.approx(2e-3, rel=1e-9)
    ax, phi, d = gf.grain_shape_factors(b.templates[1])
    assert ax[0] > 3 * ax[1] and ax[1] == pytest.approx(ax[2], rel=1e-6)
    assert 0.79 < phi < 0.840


def test_holzer_sommerfeld_drag_depends_on_the_grains_orientation_to_the_slip():
    """Two rods moving through a fluid at rest, one along its axis and one across it: the
    sum of each rod's sphere coefficients is the grain's Holzer-Sommerfeld coefficient at
    the crosswise sphericity of its equivalent ellipsoid's projection (a float64
    reference), and across is the larger."""
    from grainwarp import stages

    rod = shapes.rod(3, 2e-3, 3)
    b = ModelBuilder(mu=0.3)
    t = b.add_shape(rod, RHO_S)
    q_across = [0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4)]  # the axis (x) turned to y
    b.add_grain(t, [0.015, 0.015, 0.015], vel=[0.02, 0, 0])
    b.add_grain(t, [0.015, 0.045, 0.015], vel=[0.02, 0, 0], quat=q_across)
    b.add_fluid(RHO_F, 1e-3, 0.006, [0, 0, 0], [0.03, 0.06, 0.03], drag="holzer_sommerfeld", coupling="set_i")
    sim = Simulation(b.finalize("cpu"), 1e-4, gravity=(0, 0, 0))
    stages.sphere_positions(*sim.stage_args)
    gf.couple(*sim.stage_args)
    fr = sim.scratch.fluid
    beta = np.bincount(sim.model.sphere_body_host, fr.sphere_beta.numpy().astype(np.float64))
    e = fr.sphere_eps.numpy().astype(np.float64)
    ax, phi, d = gf.grain_shape_factors(b.templates[0])
    for k, n in ((0, [1.0, 0, 0]), (1, [0, 1.0, 0])):  # the slip in the rod's principal frame
        proj = np.pi * np.sqrt((ax[1] * ax[2] * n[0]) ** 2 + (ax[0] * ax[2] * n[1]) ** 2 + (ax[0] * ax[1] * n[2]) ** 2)
        cross = 0.25 * np.pi * d * d / proj
        ek = float(np.mean(e[sim.model.sphere_body_host == k]))
        re = RHO_F * ek * 0.02 * d / 1e-3
        chi = 3.7 - 0.65 * np.exp(-0.5 * (1.5 - np.log10(re)) ** 2)
        ref = 0.5 * _holzer_sommerfeld(re, phi, cross) * RHO_F * 0.25 * np.pi * d * d * ek ** (2 - chi) * 0.02
        assert beta[k] == pytest.approx(ref, rel=2e-3), (k, beta[k], ref)
    assert beta[1] > 1.3 * beta[0]


@pytest.mark.parametrize("coupling, stable", [("set_i", False), ("mixture", True)])
def test_a_packed_immersed_column_diverges_with_set_i_and_holds_with_the_mixture_coupling(coupling, stable, tmp_path):
    """The dense column of docs/immersed.md section 4 (1,918 spheres settled frictionless in
    a 0.1 Pa s liquid; tests/data/dense_immersed_column.npz, from that run's checkpoint at
    t = 2.5 s), fluid at rest, dt = 5e-4: set I's explicit pressure force diverges within
    0.05 s (measured: step 30, dt B / m = 3.6), the mixture coupling holds it for 0.1 s
    with no grain faster than 1 cm/s (measured 4 mm/s, dt B / m = 13.5)."""
    import warnings

    from grainwarp import collapse

    here = os.path.dirname(os.path.abspath(__file__))
    x = np.load(os.path.join(here, "data", "dense_immersed_column.npz"))["x"]
    a = collapse.parse(["--aspect", "1", "--spheres", "1", "--size-spread", "0.2", "--diameter", "0.002", "--L0", "0.04",
                        "--width", "0.015", "--column-aspect", "0.6", "--prepare-mu", "0", "--fluid-density", "1000",
                        "--fluid-viscosity", "0.1", "--fluid-cell", "2.4", "--fluid-coupling", coupling, "--dt", "5e-4",
                        "--out", str(tmp_path / "unused.h5")])
    sim, _ = collapse.build(a)
    assert sim.model.n_bodies == len(x)
    sim.state.body_x.assign(x)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if not stable:
            with pytest.raises(FloatingPointError):
                sim.step(100)
            return
        sim.step(200)
    assert np.abs(sim.state.body_v.numpy()).max() < 0.01
    assert sim.stats.fluid["max_coupling"] > 10


def test_a_resorted_immersed_run_keeps_its_physics(rng):
    """Two kinds of grain, 20 steps, a shuffled renumbering (`Simulation.reorder`), 20 more:
    the grains (in the build numbering) and the fluid as in the run never renumbered, to
    float32 round-off (the sums change order; without the fluid's per-grain constants
    renumbered the grains differ by 2.4e-5 m)."""
    rod, x, q = _rods(rng, 10, ([0, 0, 0.004], [0.018, 0.018, 0.018]))
    b = ModelBuilder(mu=0.3)
    t = b.add_shape(rod, RHO_S)
    t2 = b.add_shape(shapes.rod(2, 1.5e-3, 2), 1.5 * RHO_S)  # another mass, volume and shape
    b.add_grains(t, x[0::2], quat=q[0::2])
    b.add_grains(t2, x[1::2], quat=q[1::2])
    b.add_plane([0, 0, 1], [0, 0, 0])
    b.add_fluid(RHO_F, 1e-3, 0.006, [0, 0, 0], [0.018, 0.018, 0.024], sides={"z_hi": "open"},
                drag="holzer_sommerfeld")
    model = b.finalize("cpu")
    whole = Simulation(model, 2e-4)
    whole.step(40)
    moved = Simulation(model, 2e-4)
    moved.step(20)
    moved.reorder(np.random.default_rng(4).permutation(model.n_bodies))
    moved.step(20)
    np.testing.assert_allclose(moved.state_in_build_order()["x"], whole.state.body_x.numpy(), rtol=0, atol=1e-7)
    np.testing.assert_allclose(moved.scratch.fluid.vel.numpy(), whole.scratch.fluid.vel.numpy(), rtol=0, atol=1e-6)
    assert np.abs(moved.state_in_build_order()["x"] - model.x0).max() > 1e-5  # they moved


def test_warps_pressure_solve_the_gpus_code_path_gives_the_cpus_answer():
    """Fluid.solver = "warp" runs on the CPU the code path a CUDA device runs (Warp's
    conjugate gradient as a preallocated functor with its residual checked on the device,
    `kernels/fluid_step.solve_check`): 12 rods settling for 30 steps give the grains and the
    fluid of SciPy's solve to the solves' tolerance (measured: the same positions, the
    fluid's velocity within 3.0e-9 of its largest value, 3.5e-4 m/s; on the CPU Warp's loop,
    without a conditional graph node, runs all max_iter = 400 iterations where SciPy's
    stops at 14), and a solver that is not one is refused by name."""
    def run(solver):
        sim = _stirring_rods(solver=solver)
        assert sim.scratch.fluid.device_solve == (solver == "warp")
        return sim.state.body_x.numpy().copy(), sim.scratch.fluid.vel.numpy().copy(), sim.stats.fluid

    (x1, v1, s1), (x2, v2, s2) = run("warp"), run("scipy")
    assert s1["max_cg_iterations"] == 400 and s2["max_cg_iterations"] < 400 and not s1["unconverged_solves"]
    assert np.max(np.abs(v2)) > 1e-4  # the rods stir the fluid
    np.testing.assert_allclose(x1, x2, rtol=0, atol=1e-7)
    np.testing.assert_allclose(v1, v2, rtol=0, atol=1e-4 * np.max(np.abs(v2)))
    with pytest.raises(InputError, match="Fluid.solver"):
        ModelBuilder().add_fluid(RHO_F, 1e-3, 0.006, [0, 0, 0], [0.018] * 3, solver="cusparse")


def test_the_main_job_says_when_the_channel_rounds_its_fluid_cells(recwarn):
    """The fluid's cells hold the channel's width whole: --fluid-cell 2.0 and 2.4 in the
    15 mm channel of 2 mm spheres both give 3 cells of 5 mm (docs/immersed.md 5.4); the
    run warns with the numbers when the cell it gets is more than 5 % off the one asked."""
    from grainwarp import collapse

    class Builder:  # what `immerse` reads and calls
        grain_positions = np.array([[0.01, 0.0075, 0.02]])

        def add_fluid(self, *args, **kw):
            self.spacing = args[2]

    got = {}
    for cell in (2.0, 2.4):
        a = collapse.parse(["--aspect", "1", "--spheres", "1", "--diameter", "0.002", "--width", "0.015",
                            "--fluid-density", "1000", "--fluid-cell", str(cell), "--out", "unused.h5"])
        b = Builder()
        collapse.immerse(b, a)
        got[cell] = b.spacing
    assert got[2.0] == got[2.4] == pytest.approx(0.005)
    msgs = [str(w.message) for w in recwarn.list if issubclass(w.category, RuntimeWarning)]
    assert len(msgs) == 1 and "--fluid-cell 2 asks for cells 4 mm wide" in msgs[0] and "3 whole cells, so they are 5 mm" in msgs[0]


def test_a_batch_redone_for_more_contacts_keeps_only_its_own_fluid_statistics():
    """A batch whose contacts overflow the buffers is run again from its snapshot with
    larger ones; the abandoned pass, with contacts missing, lets grains fall through the
    floor and out of the fluid's box. Its fluid statistics must not outlive it: the redone
    batch raises nothing and gives the state and statistics of a run with room from the
    start. (It once raised "spheres left the fluid's box" for a settled column placed into
    a fresh simulation, `grainwarp collapse --column-from`.)"""
    grains = [[0.003 + 0.006 * i, 0.009, 0.001] for i in range(3)]  # resting on the floor

    def run(capacity):
        sim = Simulation(immersed(grains, 0.006, (3, 3, 2), sides={"z_hi": "open"}), 2e-4, capacity=capacity)
        sim.step(200)  # one batch: the abandoned pass has 0.04 s to fall through the floor
        return sim

    tight, roomy = run(1), run(64)
    assert tight.contacts.capacity > 1  # the batch was redone with larger buffers
    assert np.array_equal(tight.state.body_x.numpy(), roomy.state.body_x.numpy())
    assert tight.stats.fluid == roomy.stats.fluid
    assert tight.state.body_x.numpy()[:, 2].min() > 0.0009  # every sphere still on the floor
