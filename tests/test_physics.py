"""Analytic checks of the engine, in 2D and 3D where the physics is the same: rest,
incline threshold and Coulomb sliding, free flight, collisions, dissipation, restitution,
gates and obstacles, warm start, and the two accumulation modes of the Jacobi sweep."""

import numpy as np
import pytest
from conftest import DIMS, G, add_floor, add_wall, ball, flat_grain, rod, settling_pile, single_on_floor, vec

import grainwarp as gw
from grainwarp.checks import InputError
from grainwarp.kernels.enums import PATH_NAMES
from grainwarp.model import quat_rotate_np
from grainwarp.scenes import packed_column


# ---------------------------------------------------------------------- rest and inclines
@pytest.mark.parametrize("dim,kind", [(3, "ball"), (3, "flat"), (2, "ball"), (2, "flat")])
def test_rest_on_the_floor_without_drift(dim, kind):
    shape = ball(dim, 0.01) if kind == "ball" else flat_grain(dim)
    model = single_on_floor(dim, shape, height=0.01 if kind == "ball" else 0.0)
    sim = gw.Simulation(model, dt=1e-4, solver=gw.SolverSettings(stop="change", tol=1e-6, max_iter=200))
    x0 = sim.state.numpy()["x"].copy()
    q0 = sim.state.numpy()["q"].copy()
    sim.step(2000)
    st = sim.state.numpy()
    r = shape.radii.min()
    assert np.abs(st["x"] - x0).max() < 1e-6 * r
    assert np.abs(st["q"] - q0).max() < 1e-6
    # 3D: far below one step of gravity; 2D: the float32 round-off of the planar step
    v_tol = 1e-6 * G * 1e-4 * 10 if dim == 3 else 1e-5
    assert np.abs(st["v"]).max() < v_tol
    assert np.abs(st["w"]).max() < 1e-4
    s = sim.stats.arrays()
    assert np.all(s["contacts"] == len(shape.radii))
    assert np.all(s["separate"] == 0)


def incline_run(dim, theta_deg, mu, steps=1500, dt=1e-4):
    th = np.deg2rad(theta_deg)
    model = single_on_floor(dim, flat_grain(dim), mu=mu)
    # tilt gravity instead of the floor: down-slope is +x
    g = vec(dim, G * np.sin(th), -G * np.cos(th))
    sim = gw.Simulation(model, dt=dt, gravity=g, solver=gw.SolverSettings(stop="change", tol=1e-6, max_iter=300))
    vs = []
    for _ in range(steps // 100):
        sim.step(100)
        vs.append(sim.state.numpy()["v"][0].copy())
    return sim, np.array(vs), th


@DIMS
@pytest.mark.parametrize("mu", [0.3, 0.6])
def test_incline_sticks_below_threshold(dim, mu):
    sim, vs, th = incline_run(dim, np.degrees(np.arctan(mu)) - 3.0, mu)
    assert np.abs(vs).max() < 1e-5
    assert abs(sim.state.numpy()["x"][0, 0] - sim.model.x0[0, 0]) < 1e-6


@DIMS
@pytest.mark.parametrize("mu", [0.3, 0.6])
def test_incline_slides_with_coulomb_deceleration(dim, mu):
    sim, vs, th = incline_run(dim, np.degrees(np.arctan(mu)) + 6.0, mu)
    a_ref = G * (np.sin(th) - mu * np.cos(th))
    t = (np.arange(len(vs)) + 1) * 100 * sim.dt
    a = np.polyfit(t[2:], vs[2:, 0], 1)[0]
    assert abs(a - a_ref) < 0.01 * a_ref, (a, a_ref)
    assert np.abs(vs[:, 1:]).max() < 1e-4
    assert np.abs(sim.state.numpy()["w"][0]).max() < 1e-3  # slides flat, does not tip
    W = sim.contact_arrays()["W"]
    assert np.abs(W[:, 0, 1:]).max() > 0.05 * W[:, 0, 0].max(), "the flat grain must couple n and t"


# ---------------------------------------------------------------------- free flight, collisions
def angular_momentum(model, st, spin="L"):
    """Total angular momentum about the origin (3D: a vector, 2D: a scalar), float64: the
    bodies' own from the state's L, or (spin="w") recomputed as I(q) w."""
    x, v = st["x"].astype(np.float64), st["v"].astype(np.float64)
    m = model.body_mass_host
    own = st["L"].astype(np.float64) if spin == "L" else model.angular_momentum(st["q"], st["w"])
    if model.dim == 2:
        return float(np.sum(own + m * (x[:, 0] * v[:, 1] - x[:, 1] * v[:, 0])))
    return np.sum(own + np.cross(x, m[:, None] * v), axis=0)


def tumbling_clump(dt, omega_body):
    """An asymmetric three-sphere clump in free flight with body-frame angular velocity
    omega_body: (simulation, principal moments float64)."""
    c = np.array([[0.0, 0, 0], [0.025, 0.004, 0], [-0.004, 0.018, 0.009]])
    shape = gw.shapes.Shape(c, np.array([0.010, 0.006, 0.004]))
    b = gw.ModelBuilder()
    t = b.add_shape(shape, 2000.0)
    b.add_grain(t, (0, 0, 0), vel=(0.1, 0, 0), quat=(0.1, -0.3, 0.2, 0.9))
    model = b.finalize("cpu")
    sim = gw.Simulation(model, dt=dt, gravity=(0, 0, 0))
    q0 = sim.state.body_q.numpy().astype(np.float64)
    sim.state.set_velocities(model, w=quat_rotate_np(q0, np.asarray(omega_body, dtype=np.float64)[None]))
    return sim, model.body_inertia.numpy()[0].astype(np.float64)


def body_spin(st):
    """Body-frame angular velocity of body 0."""
    q = st["q"][:1].astype(np.float64)
    return quat_rotate_np(q * np.array([-1, -1, -1, 1.0]), st["w"][:1].astype(np.float64))[0]


def test_free_flight_of_an_asymmetric_body_keeps_angular_momentum_and_energy():
    """3D: the torque-free rotation (splitting into exact turns about the principal axes)
    leaves L untouched and keeps the energy without drift; w stays I(q)^-1 L."""
    for dt in (2e-3, 5e-4):
        sim, _ = tumbling_clump(dt, (3.0, -7.0, 11.0))
        L0 = angular_momentum(sim.model, sim.state.numpy())
        E0 = sim.kinetic_energy()
        sim.step(int(round(0.5 / dt)))
        st = sim.state.numpy()
        eL = np.linalg.norm(angular_momentum(sim.model, st) - L0) / np.linalg.norm(L0)
        assert eL < 1e-6, f"angular momentum drift {eL} at dt={dt}"
        assert abs(sim.kinetic_energy() / E0 - 1) < 2e-6, f"kinetic energy drift at dt={dt}"
        L_w = angular_momentum(sim.model, st, spin="w")  # the written w agrees with L
        assert np.linalg.norm(L_w - L0) / np.linalg.norm(L0) < 1e-6


def test_intermediate_axis_flip_happens_at_the_float64_reference_time():
    """A clump spun about its intermediate axis, slightly perturbed, flips over (the
    Dzhanibekov effect). Euler's equations in float64 (scipy, rtol 1e-12) from the same
    float32 state give the time of the first flip; over one second of flight (5,000 steps)
    L is kept to 1e-6 and the energy to 1e-5."""
    from scipy.integrate import solve_ivp

    dt, T = 2e-4, 1.0
    sim, I = tumbling_clump(dt, (0.0, 0.0, 0.0))
    mid = int(np.argsort(I)[1])
    wb = np.full(3, 0.4)
    wb[mid] = 20.0
    q0 = sim.state.body_q.numpy().astype(np.float64)
    sim.state.set_velocities(sim.model, w=quat_rotate_np(q0, wb[None]))
    st0 = sim.state.numpy()
    L0 = angular_momentum(sim.model, st0)
    E0 = sim.kinetic_energy()
    q0n = q0 / np.linalg.norm(q0)
    pi0 = quat_rotate_np(q0n * np.array([-1, -1, -1, 1.0]), st0["L"].astype(np.float64))[0]

    def flip(t, p):
        return p[mid]
    flip.direction = -1
    ref = solve_ivp(lambda t, p: np.cross(p, p / I), (0.0, T), pi0, rtol=1e-12, atol=1e-20, events=flip)
    t_ref = ref.t_events[0]
    assert len(t_ref) >= 1

    flips, prev, worst_L, worst_E = [], body_spin(st0)[mid], 0.0, 0.0
    every = 2  # steps between reads
    for k in range(int(round(T / dt)) // every):
        sim.step(every)
        st = sim.state.numpy()
        w_mid = body_spin(st)[mid]
        if prev > 0.0 >= w_mid:  # linear interpolation of the crossing
            flips.append((k + prev / (prev - w_mid)) * every * dt)
        prev = w_mid
        worst_L = max(worst_L, np.linalg.norm(angular_momentum(sim.model, st) - L0) / np.linalg.norm(L0))
        worst_E = max(worst_E, abs(sim.kinetic_energy() / E0 - 1))
    assert len(flips) == len(t_ref)
    err = np.abs(np.array(flips) - t_ref).max()
    assert err < 2e-3 * t_ref[0], (flips, t_ref)  # measured: 2.7e-5 of it (the old update: 1.4e-6, with L off by 9e-4)
    assert worst_L < 1e-6 and worst_E < 1e-5, (worst_L, worst_E)


def two_grain_collision(dim, dt=1e-4):
    b = gw.ModelBuilder(dim=dim, mu=0.4)
    t1 = b.add_shape(flat_grain(dim), 2500.0)
    t2 = b.add_shape(rod(dim, 3.0, 0.012, 3), 1500.0)
    if dim == 3:
        b.add_grain(t1, (-0.04, 0.0, 0.0), vel=(1.0, 0.0, 0.1), omega=(0, 0, 5.0))
        b.add_grain(t2, (0.04, 0.004, 0.005), quat=(0, 0, np.sin(0.3), np.cos(0.3)), vel=(-0.5, 0.0, 0.0))
    else:
        b.add_grain(t1, (-0.04, 0.0), vel=(1.0, 0.1), omega=5.0)
        b.add_grain(t2, (0.04, 0.004), angle=0.6, vel=(-0.5, 0.0), omega=-2.0)
    return gw.Simulation(b.finalize("cpu"), dt=dt, gravity=vec(dim, 0.0, 0.0),
                         solver=gw.SolverSettings(stop="change", tol=1e-6, max_iter=500))


def collision_errors(dim, dt, T=0.08):
    """Relative changes of momentum and angular momentum, and of the kinetic energy."""
    sim = two_grain_collision(dim, dt)
    m = sim.model.body_mass_host[:, None]
    st = sim.state.numpy()
    p0 = np.sum(m * st["v"], 0)
    L0 = angular_momentum(sim.model, st)
    E0 = sim.kinetic_energy()
    sim.step(int(round(T / dt)))
    st = sim.state.numpy()
    s = sim.stats.arrays()
    assert (s["separate"] < s["contacts"]).any(), "the grains must have collided"
    p1 = np.sum(m * st["v"], 0)
    eL = np.linalg.norm(angular_momentum(sim.model, st) - L0) / np.linalg.norm(L0)
    return np.linalg.norm(p1 - p0) / np.linalg.norm(p0), eL, sim.kinetic_energy() / E0 - 1


@DIMS
def test_collision_conserves_momentum_and_never_adds_energy(dim):
    # impulses act in equal and opposite pairs and the rotation update keeps L, so what
    # remains is float32 round-off, which grows with the steps (3D: 1.6e-5 at dt 1e-4,
    # 9.8e-6 at 5e-5; 2D: 8.3e-6, 2.2e-5; the old frozen-inertia update lost 1e-3 in 3D)
    for dt in (1e-4, 5e-5):
        ep, eL, dE = collision_errors(dim, dt)
        assert ep < 1e-5
        assert dE < 1e-6  # frictional, inelastic contact never adds energy
        assert eL < 5e-5, (dt, eL)


@DIMS
def test_settling_pile_never_gains_energy(dim, rng):
    sim = settling_pile(dim, rng)
    m = sim.model.body_mass_host

    def energy():
        return sim.kinetic_energy() + float(np.sum(m * G * sim.state.numpy()["x"][:, -1]))

    E = [energy()]
    for _ in range(100):
        sim.step(10)
        E.append(energy())
    E = np.array(E)
    scale = float(np.sum(m)) * G * 0.005
    assert E[-1] < E[0] - 0.5 * scale, "the pile must have fallen and dissipated"
    assert np.max(np.diff(E)) < 1e-4 * scale, f"energy rose by {np.max(np.diff(E)) / scale:.2e} m g d"
    summ = sim.stats.summary()
    solves = sum(summ[f"path_{p}"] for p in PATH_NAMES)
    assert summ["path_unresolved"] <= 1e-3 * solves
    if dim == 2:
        assert summ["path_unresolved"] == 0 and summ["ill_posed_total"] == 0


@DIMS
def test_a_friction_set_between_steps_is_the_friction_of_a_run_built_with_it(dim):
    """A pile built at mu = 0.1 whose friction is set to 0.5 before its first step runs to
    the bits of the pile built at 0.5; set after 200 steps (a captured graph replaying), it
    takes effect at the next step (the graph is captured again) and the model the run was
    built with keeps its 0.1."""
    def pile(mu):
        return settling_pile(dim, np.random.default_rng(3), tol=1e-3, mu=mu)

    ref, sim = pile(0.5), pile(0.1)
    built = sim.model
    sim.set_friction(0.5)
    ref.step(400)
    sim.step(400)
    for k, v in ref.state.numpy().items():
        np.testing.assert_array_equal(sim.state.numpy()[k], v, err_msg=k)
    late, low = pile(0.1), pile(0.1)
    late.step(200)
    low.step(200)
    assert late.graph_captured
    late.set_friction(0.5)
    assert not late.graph_captured and late.model.mu == 0.5 and late.model is not built
    late.step(200)
    low.step(200)
    assert late.graph_captured and late.model.mu == 0.5 and built.mu == 0.1
    assert np.abs(late.state.numpy()["x"] - low.state.numpy()["x"]).max() > 1e-6
    with pytest.raises(InputError, match="mu"):
        late.set_friction(-0.1)


# ---------------------------------------------------------------------- laws, walls
@DIMS
@pytest.mark.parametrize("e", [0.0, 0.5, 0.9])
def test_restitution_bounce(dim, e):
    b = gw.ModelBuilder(dim=dim, mu=0.0)
    t = b.add_shape(ball(dim, 0.01), 2500.0)
    b.add_grain(t, vec(dim, 0.0, 0.0101), vel=vec(dim, 0.0, -1.0))
    add_floor(b)
    sim = gw.Simulation(b.finalize("cpu"), dt=1e-5, gravity=vec(dim, 0.0, 0.0), law="restitution", restitution=e)
    sim.step(200)
    assert abs(sim.state.numpy()["v"][0, -1] - e * 1.0) < 1e-4


@DIMS
@pytest.mark.parametrize("law", ["quasi_inelastic", "restitution"])
def test_overlap_recovery_pushes_that_fraction_of_an_overlap_apart_in_one_step(dim, law):
    """Two balls overlapping by d at rest, no gravity: after one step their gap is
    (1 - overlap_recovery) of the overlap (0: it stays; 1: it is gone), the separation
    speed is recovery |d| / dt shared by the equal masses, momentum is kept, and then the
    pair stays apart without further push; a ball resting on the floor with an overlap
    lifts by the same fraction. Out of [0, 1] is refused."""
    r, d, dt = 0.01, 2e-4, 1e-4
    for rec in (0.0, 0.5, 1.0):
        b = gw.ModelBuilder(dim=dim, mu=0.3)
        t = b.add_shape(ball(dim, r), 2500.0)
        b.add_grain(t, vec(dim, 0.0, 0.05))
        b.add_grain(t, vec(dim, 2 * r - d, 0.05))
        b.add_grain(t, vec(dim, 0.2, r - d))  # on the floor
        add_floor(b)
        sim = gw.Simulation(b.finalize("cpu"), dt=dt, gravity=vec(dim, 0.0, 0.0), law=law, overlap_recovery=rec)
        sim.step(1)
        st = sim.state.numpy()
        gap = st["x"][1, 0] - st["x"][0, 0] - 2 * r
        assert gap == pytest.approx(-(1 - rec) * d, abs=2e-7), (rec, gap)
        assert st["v"][1, 0] == pytest.approx(0.5 * rec * d / dt, rel=1e-3, abs=1e-6)
        assert st["v"][0, 0] + st["v"][1, 0] == pytest.approx(0.0, abs=1e-6)
        assert st["x"][2, -1] - r == pytest.approx(-(1 - rec) * d, abs=2e-7)
        sim.step(5)
        st2 = sim.state.numpy()
        np.testing.assert_allclose(st2["v"][:2, 0], st["v"][:2, 0], atol=1e-6)  # nothing more once apart
    with pytest.raises(InputError, match="overlap_recovery"):
        gw.Simulation(sim.model, dt=dt, overlap_recovery=1.5)


@DIMS
def test_gate_removal_releases_a_grain_that_a_box_then_stops(dim):
    b = gw.ModelBuilder(dim=dim, mu=0.3)
    t = b.add_shape(ball(dim, 0.005), 2500.0)
    b.add_grain(t, vec(dim, 0.0, 0.005))
    add_floor(b)
    gate = add_wall(b, vec(dim, -1.0, 0.0), vec(dim, 0.00501, 0.0))
    lo, hi = (vec(dim, 0.05, 0.0), vec(dim, 0.06, 0.02)) if dim == 2 else ((0.05, -1.0, 0.0), (0.06, 1.0, 0.02))
    b.add_box(lo, hi, mu=0.0)
    g = vec(dim, 2.0, -G)
    sim = gw.Simulation(b.finalize("cpu"), dt=1e-4, gravity=g)
    sim.step(300)
    assert sim.state.numpy()["x"][0, 0] < 1e-4  # held by the gate
    sim.remove_wall(gate)
    sim.step(300)
    x = sim.state.numpy()["x"][0, 0]
    assert x > 0.5 * 2.0 * (0.03) ** 2 * 0.9  # free slide x = a t^2 / 2 after the gate
    sim.step(2700)
    assert abs(sim.state.numpy()["x"][0, 0] - 0.045) < 1e-5, "stopped by the box"
    # another simulation of the same model still has its gate
    other = gw.Simulation(sim.model, dt=1e-4, gravity=g)
    other.step(600)
    assert other.state.numpy()["x"][0, 0] < 1e-4


@DIMS
def test_box_obstacle_supports_a_grain(dim):
    b = gw.ModelBuilder(dim=dim, mu=0.5)
    t = b.add_shape(ball(dim, 0.005), 2500.0)
    b.add_grain(t, vec(dim, 0.0, 0.0155))
    lo, hi = ((-0.02, -0.02, 0.0), (0.02, 0.02, 0.01)) if dim == 3 else ((-0.02, 0.0), (0.02, 0.01))
    b.add_box(lo, hi, mu=0.5)
    sim = gw.Simulation(b.finalize("cpu"), dt=1e-4)
    sim.step(1000)
    assert abs(sim.state.numpy()["x"][0, -1] - 0.015) < 1e-6


# ---------------------------------------------------------------------- the solver
@DIMS
def test_warm_start_reuses_impulses_of_persisting_contacts(dim):
    iters = {}
    for warm in (True, False):
        model = single_on_floor(dim, flat_grain(dim))
        sim = gw.Simulation(model, dt=1e-4, solver=gw.SolverSettings(stop="change", tol=1e-6, max_iter=500, warm_start=warm))
        sim.step(50)
        iters[warm] = sim.stats.iterations[10:]
    assert np.all(iters[True] <= 2)  # the resting impulses carry over: converged at once
    assert iters[False].min() > 5 * iters[True].max()


def test_tol_zero_runs_exactly_max_iter_sweeps():
    b, walls, _ = packed_column(120, width_rods=4, length_rods=5)
    sim = gw.Simulation(b.finalize("cpu"), dt=2e-4, solver=gw.SolverSettings(tol=0.0, max_iter=7))
    sim.step(20)
    assert np.all(sim.stats.iterations == 7)
    with pytest.raises(ValueError, match="tol must be >= 0"):
        gw.Simulation(b.finalize("cpu"), dt=2e-4, solver=gw.SolverSettings(tol=-1.0))


@DIMS
def test_atomic_accumulation_solves_the_same_problem(dim, rng):
    """Scatter with float atomics and the per-body gather iterate the same Jacobi sweep:
    on the CPU, where the atomics run in order, the two agree to float32 round-off."""
    out = {}
    for acc in ("gather", "atomic"):
        if dim == 3:
            b, walls, _ = packed_column(200, width_rods=4, length_rods=5)
            sim = gw.Simulation(b.finalize("cpu"), dt=2e-4,
                                solver=gw.SolverSettings(stop="change", tol=1e-6, max_iter=300, accumulate=acc))
        else:
            sim = settling_pile(2, np.random.default_rng(5), tol=1e-6)
            sim = gw.Simulation(sim.model, dt=2e-4, solver=gw.SolverSettings(stop="change", tol=1e-6, max_iter=300, accumulate=acc))
        sim.step(30 if dim == 3 else 300)  # the 2D pile lands after about 200 steps
        out[acc] = (sim.state.numpy(), sim.stats.arrays())
    assert out["gather"][1]["contacts"].max() > 10
    np.testing.assert_allclose(out["gather"][0]["v"], out["atomic"][0]["v"], atol=2e-4)
    with pytest.raises(ValueError, match="accumulate"):
        gw.Simulation(sim.model, dt=1e-3, solver=gw.SolverSettings(accumulate="scatter"))


@DIMS
def test_deep_overlaps_are_reported(dim):
    """A step 10x the main job's lets raining grains sink into each other by several % of
    their size (`grainwarp study failure_map`): the run warns, naming dt, and again only
    once the deepest overlap has doubled since. At the main job's step the same rain stays
    below the 1 % threshold."""
    import warnings

    from conftest import small_column

    sim, _ = small_column(dim)
    coarse = sim.fork(dt=2e-3)
    with pytest.warns(RuntimeWarning, match="overlap .* dt = 0.002"):
        coarse.step(60)
    warned = coarse.warning_state()["_overlap_warned"]
    assert warned == pytest.approx(float(np.max(coarse.stats.max_overlap)))
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        coarse.step(10)
    again = [x for x in w if "overlap" in str(x.message)]
    deeper = float(np.max(coarse.stats.max_overlap[-10:])) > 2 * warned
    assert len(again) == int(deeper)
    assert all("more than twice the last warning's" in str(x.message) for x in again)
    with warnings.catch_warnings():
        warnings.filterwarnings("error", message="overlap")
        sim.step(600)
    assert np.max(sim.stats.max_overlap) < 0.01 * 0.005


def tilted_rod(dim, mu, theta=np.pi / 6, v=1.0):
    """A rod of six spheres (aspect 6) touching a floor with its lower end, tilted by
    theta and sliding with its lower end leading: above mu of about 2 its contact block is
    ill-posed (Painleve)."""
    from grainwarp.shapes import rod as rod3
    from grainwarp.shapes2d import rod_2d

    d = 0.005
    b = gw.ModelBuilder(dim=dim, mu=mu)
    t = b.add_shape(rod3(6.0, d, 6) if dim == 3 else rod_2d(6.0, d, 6), 2500.0)
    h = 0.5 * 5 * d * np.sin(theta) + 0.5 * d + 1e-5
    if dim == 3:
        b.add_grain(t, (0, 0, h), quat=(0, np.sin(-theta / 2), 0, np.cos(-theta / 2)), vel=(-v, 0, 0))
    else:
        b.add_grain(t, (0, h), angle=theta, vel=(-v, 0))
    add_floor(b, mu=mu)
    return gw.Simulation(b.finalize("cpu"), dt=1e-4)


@DIMS
def test_ill_posed_contacts_are_reported(dim):
    """Painleve: the sliding rod's contact is ill-posed at mu = 2 (counted every step and
    warned once, naming the step); at mu = 0.5 neither. The run stays finite and gains no
    energy (measured: the rod jams and hops)."""
    import warnings

    sim = tilted_rod(dim, mu=2.0)
    with pytest.warns(RuntimeWarning, match="ill-posed contacts .* at step"):
        sim.step(300)
    assert sim.stats.ill_posed.sum() > 50
    calm = tilted_rod(dim, mu=0.5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        calm.step(300)
    assert calm.stats.ill_posed.sum() == 0


@DIMS
def test_energy_gain_is_reported_and_a_changed_state_is_a_new_baseline(dim):
    """The energy check: a bouncing ball at restitution 1 keeps its energy to round-off,
    which the default threshold lets pass and a threshold below round-off reports; new
    velocities set between two calls of step() are a new baseline, not a gain."""
    import warnings

    def ball_sim():
        b = gw.ModelBuilder(dim=dim, mu=0.0)
        b.add_grain(b.add_shape(ball(dim, 0.01), 2500.0), vec(dim, 0.0, 0.05))
        add_floor(b)
        return gw.Simulation(b.finalize("cpu"), dt=1e-4, law="restitution", restitution=1.0)

    sim = ball_sim()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sim.step(3000)  # several bounces
        sim.state.set_velocities(sim.model, v=np.tile(vec(dim, 0.0, 2.0), (1, 1)))
        sim.step(300)
    strict = ball_sim()
    strict.ENERGY_WARN = 1e-12
    with pytest.warns(RuntimeWarning, match="total energy rose"):
        strict.step(3000)


@DIMS
def test_a_ball_in_the_groove_of_two_fixed_balls_carries_its_weight_statically(dim):
    """Two touching balls glued to the floor (ModelBuilder.add_grains(fixed=True)) and a
    third resting in their groove: the glued ones never move, have no contact with the floor
    or with each other, and each of the two contacts carries m g dt / (2 cos alpha) (alpha:
    the contact normal's angle from the vertical), the static result without friction (with
    friction the split between normal and tangential impulses is not unique); the third
    ball's fall from a small gap ends at rest."""
    r, dt = 0.005, 1e-4
    b = gw.ModelBuilder(dim=dim, mu=0.0)
    t = b.add_shape(ball(dim, r), density=2500)
    glued = [vec(dim, 0.0, r), vec(dim, 2 * r, r)]
    b.add_grains(t, np.array(glued), fixed=True)
    alpha = np.deg2rad(30.0)  # the glued balls touch: the groove of two touching balls
    top = np.array(vec(dim, r, r + 2 * r * np.cos(alpha) + 1e-5))
    if dim == 3:
        top[0] = r  # the groove's midline
    b.add_grain(t, pos=top)
    add_floor(b, mu=0.5)
    model = b.finalize("cpu")
    assert list(model.body_fixed) == [True, True, False]
    sim = gw.Simulation(model, dt=dt, gravity=vec(dim, 0.0, -G), solver=gw.SolverSettings(tol=1e-6, max_iter=500))
    sim.step(1000)
    st = sim.state.numpy()
    np.testing.assert_array_equal(st["x"][:2], np.array(glued, dtype=np.float32))
    c = sim.contact_arrays()
    assert len(c["gap"]) == 2 and set(c["body_a"]) | set(c["body_b"]) == {0, 1, 2}
    m = model.body_mass_host[2]
    cos_a = abs(c["normal"][:, -1])  # the vertical component of each normal
    np.testing.assert_allclose(cos_a, np.cos(alpha), rtol=2e-3)  # where the groove holds the ball
    np.testing.assert_allclose(c["P"][:, 0], m * G * dt / (2 * cos_a), rtol=1e-4)
    assert np.all(np.abs(c["P"][:, 1:]) == 0)
    assert np.linalg.norm(st["v"][2]) < 1e-6
    # the network of the one free grain: the glued ones are its two walls, on the host and the device
    from grainwarp import analysis

    host = analysis.network_measures(model, st, c, dt)
    dev = analysis.device_network_measures(sim)[0]
    for net in (host, dev):
        assert (net["z"], net["z_with_walls"], net["rattler_fraction"], net["force_bearing_contacts"]) == (0.0, 2.0, 0.0, 2)


def test_fixed_grains_refuse_a_spin():
    from grainwarp.checks import InputError

    b = gw.ModelBuilder(dim=3)
    t = b.add_shape(gw.shapes.sphere(0.005), density=2500)
    with pytest.raises(InputError, match="omega: a fixed grain does not turn"):
        b.add_grains(t, [[0, 0, 0.005]], omega=[[0, 0, 1.0]], fixed=True)
    with pytest.raises(InputError, match="fixed must be True or False"):
        b.add_grains(t, [[0, 0, 0.005]], fixed="yes")
