"""Analytic checks of the engine, in 2D and 3D where the physics is the same: rest,
incline threshold and Coulomb sliding, free flight, collisions, dissipation, restitution,
gates and obstacles, warm start, and the two accumulation modes of the Jacobi sweep."""

import numpy as np
import pytest
from conftest import DIMS, G, add_floor, add_wall, ball, flat_grain, rod, settling_pile, single_on_floor, vec

import grainwarp as gw
from grainwarp.kernels.enums import PATH_NAMES
from grainwarp.model import quat_rotate_np
from grainwarp.scenes import packed_column


# ---------------------------------------------------------------------- rest and inclines
@pytest.mark.parametrize("dim,kind", [(3, "ball"), (3, "flat"), (2, "ball"), (2, "flat")])
def test_rest_on_the_floor_without_drift(dim, kind):
    shape = ball(dim, 0.01) if kind == "ball" else flat_grain(dim)
    model = single_on_floor(dim, shape, height=0.01 if kind == "ball" else 0.0)
    sim = gw.Simulation(model, dt=1e-4, solver=gw.SolverSettings(tol=1e-6, max_iter=200))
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
    sim = gw.Simulation(model, dt=dt, gravity=g, solver=gw.SolverSettings(tol=1e-6, max_iter=300))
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
def angular_momentum(model, st):
    """Total angular momentum about the origin (3D: a vector, 2D: a scalar), float64."""
    x, v = st["x"].astype(np.float64), st["v"].astype(np.float64)
    m = model.body_mass_host
    inertia = model.body_inertia.numpy().astype(np.float64)
    if model.dim == 2:
        return float(np.sum(inertia * st["w"] + m * (x[:, 0] * v[:, 1] - x[:, 1] * v[:, 0])))
    qi = st["q"] * np.array([-1, -1, -1, 1.0])
    wb = quat_rotate_np(qi, st["w"].astype(np.float64))
    L = quat_rotate_np(st["q"].astype(np.float64), inertia * wb)
    return np.sum(L + np.cross(x, m[:, None] * v), axis=0)


def free_flight(dt, T=0.5):
    c = np.array([[0.0, 0, 0], [0.025, 0.004, 0], [-0.004, 0.018, 0.009]])
    shape = gw.shapes.Shape(c, np.array([0.010, 0.006, 0.004]))
    b = gw.ModelBuilder()
    t = b.add_shape(shape, 2000.0)
    b.add_grain(t, (0, 0, 0), vel=(0.1, 0, 0), omega=(3.0, -7.0, 11.0))
    model = b.finalize("cpu")
    sim = gw.Simulation(model, dt=dt, gravity=(0, 0, 0))
    L0 = angular_momentum(model, sim.state.numpy())
    E0 = sim.kinetic_energy()
    sim.step(int(round(T / dt)))
    st = sim.state.numpy()
    return np.linalg.norm(angular_momentum(model, st) - L0) / np.linalg.norm(L0), abs(sim.kinetic_energy() - E0) / E0


def test_free_flight_of_an_asymmetric_body_keeps_energy_and_angular_momentum_to_first_order():
    """3D only: a planar body has no gyroscopic term and its free flight is exact."""
    errs = {dt: free_flight(dt) for dt in (2e-3, 1e-3, 5e-4)}
    w_T = np.linalg.norm([3.0, -7.0, 11.0]) * 0.5  # |omega| T, radians turned
    for dt, (eL, eE) in errs.items():
        assert eE < 2e-6, f"kinetic energy drift {eE} at dt={dt}"  # implicit midpoint: exact but round-off
        assert eL < 0.5 * dt * w_T, f"angular momentum drift {eL} at dt={dt}"
    # first order in dt: halving the step halves the drift of L (within float32 noise)
    assert errs[5e-4][0] < 0.7 * errs[2e-3][0]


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
                         solver=gw.SolverSettings(tol=1e-6, max_iter=500))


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
    # no rotation-update error in the plane: L kept to float32 round-off, which grows with
    # the steps (800 steps at 1e-4: 8e-6 measured; 1600 at 5e-5: 2.2e-5; the 3D
    # rotation-update error is 1e-3, below)
    L_bound = {1e-4: 1e-5, 5e-5: 5e-5}
    for dt in (1e-4, 5e-5):
        ep, eL, dE = collision_errors(dim, dt)
        assert ep < 1e-5  # impulses act in equal and opposite pairs
        assert dE < 1e-6  # frictional, inelastic contact never adds energy
        if dim == 2:
            assert eL < L_bound[dt]


def test_collision_angular_momentum_error_is_the_rotation_update_and_first_order():
    """3D: the contact impulses conserve angular momentum exactly; what remains is the
    first-order error of the rotation update of spinning bodies, which halves with dt."""
    _, eL1, _ = collision_errors(3, 1e-4)
    _, eL2, _ = collision_errors(3, 5e-5)
    assert eL2 < 0.6 * eL1 and eL1 < 2e-3, (eL1, eL2)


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
        sim = gw.Simulation(model, dt=1e-4, solver=gw.SolverSettings(tol=1e-6, max_iter=500, warm_start=warm))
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
                                solver=gw.SolverSettings(tol=1e-6, max_iter=300, accumulate=acc))
        else:
            sim = settling_pile(2, np.random.default_rng(5), tol=1e-6)
            sim = gw.Simulation(sim.model, dt=2e-4, solver=gw.SolverSettings(tol=1e-6, max_iter=300, accumulate=acc))
        sim.step(30 if dim == 3 else 300)  # the 2D pile lands after about 200 steps
        out[acc] = (sim.state.numpy(), sim.stats.arrays())
    assert out["gather"][1]["contacts"].max() > 10
    np.testing.assert_allclose(out["gather"][0]["v"], out["atomic"][0]["v"], atol=2e-4)
    with pytest.raises(ValueError, match="accumulate"):
        gw.Simulation(sim.model, dt=1e-3, solver=gw.SolverSettings(accumulate="scatter"))
