"""Rolling resistance against its analytic results, in 2D (disks) and 3D (spheres):
a grain on an incline stays at rest below tan(theta) = mu_r and rolls with
a = g (sin(theta) - mu_r cos(theta)) / (1 + k) above it (k = I / (m r^2): 2/5 for a
sphere, 1/2 for a disk), a grain rolling on a floor stops after v0^2 (1 + k) / (2 mu_r g),
for both engine methods that solve it; and bad coefficients are refused."""

import numpy as np
import pytest
from conftest import DIMS, G, add_floor, ball, vec

import grainwarp as gw
from grainwarp.checks import InputError

R = 0.01
K = {3: 2.0 / 5.0, 2: 0.5}  # I / (m r^2)
METHODS = pytest.mark.parametrize("method", ["jacobi", "gauss_seidel"])


def ball_on_floor(dim, mu_r, mu=0.8, v0=0.0, mu_r_grain=0.0):
    b = gw.ModelBuilder(dim=dim, mu=mu, mu_r=mu_r_grain)
    t = b.add_shape(ball(dim, R), 2500.0)
    # rolling without slipping along +x: w = v0 / r about +y (3D); 2D: w = -v0 / r
    w = (0.0, v0 / R, 0.0) if dim == 3 else -v0 / R
    b.add_grain(t, vec(dim, 0.0, R), vel=vec(dim, v0, 0.0), omega=w)
    add = b.add_plane if dim == 3 else b.add_line
    add(vec(dim, 0.0, 1.0), np.zeros(dim), mu=mu, mu_r=mu_r)
    return b.finalize("cpu")


def solver(method):
    return gw.SolverSettings(method=method, stop="law", tol=1e-5, max_iter=300)


def incline(dim, theta, mu_r, method, steps=1500, dt=1e-4):
    model = ball_on_floor(dim, mu_r)
    g = vec(dim, G * np.sin(theta), -G * np.cos(theta))  # the floor tilted: down-slope is +x
    sim = gw.Simulation(model, dt=dt, gravity=g, solver=solver(method))
    v, w = [], []
    for _ in range(steps // 100):
        sim.step(100)
        st = sim.state.numpy()
        v.append(st["v"][0].copy())
        w.append(np.atleast_1d(st["w"][0]).copy())
    return sim, np.array(v), np.array(w)


@DIMS
@METHODS
def test_a_ball_on_an_incline_below_the_rolling_threshold_stays_at_rest(dim, method):
    mu_r = 0.1
    theta = np.arctan(mu_r) - np.radians(1.0)
    sim, v, w = incline(dim, theta, mu_r, method)
    assert np.abs(v).max() < 1e-5 and np.abs(w).max() < 1e-5 / R
    assert abs(sim.state.numpy()["x"][0, 0] - sim.model.x0[0, 0]) < 1e-4 * R
    assert sim.stats.summary()["unconverged_steps"] == 0


@DIMS
@METHODS
@pytest.mark.parametrize("mu_r", [0.0, 0.1])
def test_a_ball_on_an_incline_above_the_threshold_rolls_with_the_predicted_acceleration(dim, method, mu_r):
    theta = np.arctan(mu_r) + np.radians(6.0)
    sim, v, w = incline(dim, theta, mu_r, method)
    a_ref = G * (np.sin(theta) - mu_r * np.cos(theta)) / (1.0 + K[dim])
    t = (np.arange(len(v)) + 1) * 100 * sim.dt
    a = np.polyfit(t, v[:, 0], 1)[0]
    assert abs(a - a_ref) < 0.005 * a_ref, (a, a_ref)
    spin = w[:, 1] if dim == 3 else -w[:, 0]
    np.testing.assert_allclose(spin * R, v[:, 0], rtol=1e-3)  # rolls without slipping
    assert np.abs(v[:, 1:]).max() < 1e-4


@DIMS
@METHODS
def test_a_ball_rolling_on_a_floor_stops_after_the_predicted_distance(dim, method):
    mu_r, v0, dt = 0.05, 0.2, 1e-4
    sim = gw.Simulation(ball_on_floor(dim, mu_r, v0=v0), dt=dt, solver=solver(method))
    d_ref = v0 ** 2 * (1.0 + K[dim]) / (2.0 * mu_r * G)
    t_stop = v0 * (1.0 + K[dim]) / (mu_r * G)
    sim.step(int(1.2 * t_stop / dt))
    st = sim.state.numpy()
    d = st["x"][0, 0] - sim.model.x0[0, 0]
    assert abs(d - d_ref) < 0.01 * d_ref, (d, d_ref)
    assert np.abs(st["v"][0]).max() < 1e-5 and np.abs(st["w"][0]).max() < 1e-5 / R  # stopped, and stays


@DIMS
def test_rolling_resistance_between_grains_holds_a_ball_on_a_ball(dim):
    """Grain-grain mu_r: a ball balanced on another (on a floor), gravity tilted 2 degrees
    off the line of centres, stays (the torque about the contact, m g r sin(2 deg), is
    below mu_r (r / 2) m g cos(2 deg)), and rolls off without it."""
    def run(mu_r):
        b = gw.ModelBuilder(dim=dim, mu=0.8, mu_r=mu_r)
        t = b.add_shape(ball(dim, R), 2500.0)
        b.add_grain(t, vec(dim, 0.0, R))
        b.add_grain(t, vec(dim, 0.0, 3 * R))
        add = b.add_plane if dim == 3 else b.add_line
        add(vec(dim, 0.0, 1.0), np.zeros(dim), mu=0.8, mu_r=0.3)
        theta = np.radians(2.0)
        sim = gw.Simulation(b.finalize("cpu"), dt=1e-4, gravity=vec(dim, G * np.sin(theta), -G * np.cos(theta)),
                            solver=solver("jacobi"))
        sim.step(1000)
        return np.abs(sim.state.numpy()["v"]).max()

    assert run(0.3) < 1e-5 and run(0.0) > 1e-3


def test_bad_rolling_coefficients_are_refused():
    for bad in (-0.1, float("nan"), float("inf"), "a lot"):
        with pytest.raises(InputError, match="mu_r"):
            gw.ModelBuilder(dim=3, mu_r=bad)
        with pytest.raises(InputError, match="mu_r"):
            gw.ModelBuilder(dim=3).add_plane((0, 0, 1), mu_r=bad)
    model = ball_on_floor(3, 0.1)
    for kw in (dict(method="nesterov"), dict(accumulate="atomic")):
        with pytest.raises(InputError, match="rolling resistance"):
            gw.Simulation(model, dt=1e-4, solver=gw.SolverSettings(**kw))
