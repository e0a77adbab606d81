"""Analytic checks of the engine: rest, incline threshold and sliding, free flight,
collisions, dissipation, restitution."""

import numpy as np
import pytest
from conftest import flat_clump

import grainwarp as gw
from grainwarp.model import quat_rotate_np

G = 9.81


def single_on_plane(shape, mu=0.5, z=None, density=2500.0):
    b = gw.ModelBuilder(mu=mu)
    t = b.add_shape(shape, density)
    b.add_grain(t, (0.0, 0.0, 0.0 if z is None else z))
    b.add_plane((0, 0, 1), (0, 0, 0), mu=mu)
    return b.finalize("cpu")


@pytest.mark.parametrize("shape", [gw.shapes.sphere(0.01), flat_clump()], ids=["sphere", "flat3"])
def test_rest_on_plane_without_drift(shape):
    z = 0.01 if shape.name == "sphere" else 0.0
    model = single_on_plane(shape, z=z)
    sim = gw.Simulation(model, dt=1e-4, solver=gw.SolverSettings(tol=1e-6, max_iter=200))
    x0 = sim.state.numpy()["x"].copy()
    q0 = sim.state.numpy()["q"].copy()
    sim.step(2000)
    st = sim.state.numpy()
    r = shape.radii.min()
    assert np.abs(st["x"] - x0).max() < 1e-6 * r
    assert np.abs(st["q"] - q0).max() < 1e-6
    assert np.abs(st["v"]).max() < 1e-6 * G * 1e-4 * 10  # far below one step of gravity
    assert np.abs(st["w"]).max() < 1e-4
    s = sim.stats.arrays()
    assert np.all(s["contacts"] == len(shape.radii))
    assert np.all(s["separate"] == 0)


def incline_run(theta_deg, mu, steps=1500, dt=1e-4):
    th = np.deg2rad(theta_deg)
    model = single_on_plane(flat_clump(), mu=mu)
    # tilt gravity instead of the plane: down-slope is +x
    g = (G * np.sin(th), 0.0, -G * np.cos(th))
    sim = gw.Simulation(model, dt=dt, gravity=g, solver=gw.SolverSettings(tol=1e-6, max_iter=300))
    vs = []
    for _ in range(steps // 100):
        sim.step(100)
        vs.append(sim.state.numpy()["v"][0].copy())
    return sim, np.array(vs), th


@pytest.mark.parametrize("mu", [0.3, 0.6])
def test_incline_sticks_below_threshold(mu):
    theta = np.degrees(np.arctan(mu)) - 3.0
    sim, vs, th = incline_run(theta, mu)
    assert np.abs(vs).max() < 1e-5
    assert abs(sim.state.numpy()["x"][0, 0] - sim.model.x0[0, 0]) < 1e-6


@pytest.mark.parametrize("mu", [0.3, 0.6])
def test_incline_slides_with_coulomb_deceleration(mu):
    theta = np.degrees(np.arctan(mu)) + 6.0
    sim, vs, th = incline_run(theta, mu)
    a_ref = G * (np.sin(th) - mu * np.cos(th))
    t = (np.arange(len(vs)) + 1) * 100 * sim.dt
    a = np.polyfit(t[2:], vs[2:, 0], 1)[0]
    assert abs(a - a_ref) < 0.01 * a_ref, (a, a_ref)
    assert np.abs(vs[:, 1]).max() < 1e-4 and np.abs(vs[:, 2]).max() < 1e-4
    w = sim.state.numpy()["w"][0]
    assert np.abs(w).max() < 1e-3  # slides flat, does not tip


def angular_momentum(model, st):
    qi = st["q"] * np.array([-1, -1, -1, 1.0])
    wb = quat_rotate_np(qi, st["w"].astype(np.float64))
    inertia = model.body_inertia.numpy().astype(np.float64)
    L = quat_rotate_np(st["q"].astype(np.float64), inertia * wb)
    m = model.body_mass_host[:, None]
    return np.sum(L + np.cross(st["x"], m * st["v"]), axis=0)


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


def test_free_flight_conserves_angular_momentum_and_energy():
    errs = {dt: free_flight(dt) for dt in (2e-3, 1e-3, 5e-4)}
    w_T = np.linalg.norm([3.0, -7.0, 11.0]) * 0.5  # |omega| T, radians turned
    for dt, (eL, eE) in errs.items():
        assert eE < 2e-6, f"kinetic energy drift {eE} at dt={dt}"  # implicit midpoint: exact but round-off
        assert eL < 0.5 * dt * w_T, f"angular momentum drift {eL} at dt={dt}"
    # first order in dt: halving the step halves the drift of L (within float32 noise)
    assert errs[5e-4][0] < 0.7 * errs[2e-3][0]


def two_grain_collision(dt=1e-4, e=None):
    b = gw.ModelBuilder(mu=0.4)
    t1 = b.add_shape(flat_clump(), 2500.0)
    t2 = b.add_shape(gw.shapes.rod(3.0, 0.012, n_spheres=3), 1500.0)
    b.add_grain(t1, (-0.04, 0.0, 0.0), vel=(1.0, 0.0, 0.1), omega=(0, 0, 5.0))
    b.add_grain(t2, (0.04, 0.004, 0.005), quat=(0, 0, np.sin(0.3), np.cos(0.3)), vel=(-0.5, 0.0, 0.0))
    model = b.finalize("cpu")
    kw = {} if e is None else dict(law="restitution", restitution=e)
    return gw.Simulation(model, dt=dt, gravity=(0, 0, 0), solver=gw.SolverSettings(tol=1e-6, max_iter=500), **kw)


def collision_errors(dt, T=0.08):
    sim = two_grain_collision(dt)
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


def test_collision_conserves_momentum():
    ep1, eL1, dE1 = collision_errors(1e-4)
    ep2, eL2, dE2 = collision_errors(5e-5)
    for ep, dE in ((ep1, dE1), (ep2, dE2)):
        assert ep < 1e-5  # impulses act in equal and opposite pairs
        assert dE < 1e-6  # frictional, inelastic contact never adds energy
    # the contact impulses conserve angular momentum exactly; what remains is the
    # first-order error of the rotation update of spinning bodies, which halves with dt
    assert eL2 < 0.6 * eL1 and eL1 < 2e-3, (eL1, eL2)


def potential_energy(sim):
    return float(np.sum(sim.model.body_mass_host * G * sim.state.numpy()["x"][:, 2]))


def test_settling_pile_never_gains_energy(rng):
    b = gw.ModelBuilder(mu=0.5)
    ts = b.add_shape(gw.shapes.sphere(0.005), 2500.0)
    tr = b.add_shape(gw.shapes.rod(2.5, 0.008, n_spheres=3), 2500.0)
    pos = np.stack(np.meshgrid(np.arange(3), np.arange(3), np.arange(4), indexing="ij"), -1).reshape(-1, 3) * 0.024
    pos = pos + np.array([0.0125, 0.0125, 0.0125]) + rng.uniform(-0.001, 0.001, pos.shape)
    for i, p in enumerate(pos):
        b.add_grain(ts if i % 2 else tr, p, quat=rng.normal(size=4), vel=rng.normal(scale=0.1, size=3))
    b.add_plane((0, 0, 1), (0, 0, 0), mu=0.5)
    for axis in range(2):
        n = np.zeros(3)
        n[axis] = 1
        b.add_plane(n, (0, 0, 0), mu=0.3)
        b.add_plane(-n, n * 0.073, mu=0.3)
    model = b.finalize("cpu")
    sim = gw.Simulation(model, dt=2e-4, solver=gw.SolverSettings(tol=1e-5, max_iter=300))
    E = [sim.kinetic_energy() + potential_energy(sim)]
    for _ in range(100):
        sim.step(10)
        E.append(sim.kinetic_energy() + potential_energy(sim))
    E = np.array(E)
    scale = float(np.sum(model.body_mass_host)) * G * 0.005
    assert E[-1] < E[0] - 0.5 * scale, "the pile must have fallen and dissipated"
    assert np.max(np.diff(E)) < 1e-4 * scale, f"energy rose by {np.max(np.diff(E)) / scale:.2e} m g d"
    summ = sim.stats.summary()
    solves = sum(summ[f"path_{p}"] for p in gw.local.PATH_NAMES)
    assert summ["path_unresolved"] <= 1e-3 * solves


@pytest.mark.parametrize("e", [0.0, 0.5, 0.9])
def test_restitution_bounce(e):
    b = gw.ModelBuilder(mu=0.0)
    t = b.add_shape(gw.shapes.sphere(0.01), 2500.0)
    b.add_grain(t, (0, 0, 0.0101), vel=(0, 0, -1.0))
    b.add_plane((0, 0, 1), mu=0.0)
    sim = gw.Simulation(b.finalize("cpu"), dt=1e-5, gravity=(0, 0, 0), law="restitution", restitution=e)
    sim.step(200)
    vz = sim.state.numpy()["v"][0, 2]
    assert abs(vz - e * 1.0) < 1e-4


def test_gate_removal_releases_grains():
    b = gw.ModelBuilder(mu=0.3)
    t = b.add_shape(gw.shapes.sphere(0.005), 2500.0)
    b.add_grain(t, (0.0, 0.0, 0.005))
    b.add_plane((0, 0, 1), mu=0.0)
    gate = b.add_plane((-1, 0, 0), (0.00501, 0, 0), mu=0.0)
    sim = gw.Simulation(b.finalize("cpu"), dt=1e-4, gravity=(2.0, 0, -G))
    sim.step(300)
    assert sim.state.numpy()["x"][0, 0] < 1e-4  # held by the gate
    sim.remove_wall(gate)
    sim.step(300)
    x = sim.state.numpy()["x"][0, 0]
    assert x > 0.5 * 2.0 * (0.03) ** 2 * 0.9  # free slide x = a t^2 / 2 after the gate
    # another simulation of the same model still has its gate
    other = gw.Simulation(sim.model, dt=1e-4, gravity=(2.0, 0, -G))
    other.step(600)
    assert other.state.numpy()["x"][0, 0] < 1e-4


def test_box_obstacle_supports_grain():
    b = gw.ModelBuilder(mu=0.5)
    t = b.add_shape(gw.shapes.sphere(0.005), 2500.0)
    b.add_grain(t, (0.0, 0.0, 0.0155))
    b.add_box((-0.02, -0.02, 0.0), (0.02, 0.02, 0.01), mu=0.5)
    sim = gw.Simulation(b.finalize("cpu"), dt=1e-4)
    sim.step(1000)
    z = sim.state.numpy()["x"][0, 2]
    assert abs(z - 0.015) < 1e-6


def test_warm_start_reuses_impulses_of_persisting_contacts():
    iters = {}
    for warm in (True, False):
        model = single_on_plane(flat_clump(), z=0.0)
        sim = gw.Simulation(model, dt=1e-4, solver=gw.SolverSettings(tol=1e-6, max_iter=500, warm_start=warm))
        sim.step(50)
        iters[warm] = sim.stats.iterations[10:]
    assert np.all(iters[True] <= 2)  # the resting impulses carry over: converged at once
    assert iters[False].min() > 5 * iters[True].max()
