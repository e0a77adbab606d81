"""Rolling resistance against its analytic results, in 2D (disks) and 3D (spheres):
a grain on an incline stays at rest below tan(theta) = mu_r and rolls with
a = g (sin(theta) - mu_r cos(theta)) / (1 + k) above it (k = I / (m r^2): 2/5 for a
sphere, 1/2 for a disk), a grain rolling on a floor stops after v0^2 (1 + k) / (2 mu_r g),
for each engine method; and bad coefficients are refused."""

import numpy as np
import pytest
from conftest import DIMS, G, add_floor, ball, vec

import grainwarp as gw
from grainwarp.checks import InputError

R = 0.01
K = {3: 2.0 / 5.0, 2: 0.5}  # I / (m r^2)
METHODS = pytest.mark.parametrize("method", ["jacobi", "gauss_seidel", "nesterov"])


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
@pytest.mark.parametrize("method", ["jacobi", "nesterov"])
def test_rolling_resistance_between_grains_holds_a_ball_on_a_ball(dim, method):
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
                            solver=solver(method))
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
    with pytest.raises(InputError, match="rolling resistance"):
        gw.Simulation(model, dt=1e-4, solver=gw.SolverSettings(accumulate="atomic"))


def test_the_slope_of_a_collapsed_disk_heap_grows_with_mu_r(tmp_path):
    """A 2D column of 50 disks collapses into a heap whose mean slope atan(H_inf / L_inf)
    grows with the rolling resistance (6.9, 13.6 and 32 degrees when measured). One seed
    (the same rain for all three; the settled packings differ with mu_r): the margins (3
    and 5 degrees) are not a measured spread between seeds; for that see the 16-seed
    runouts in BENCHMARKS.md."""
    from grainwarp.collapse import main

    def slope(mu_r):
        r = main(["--dim", "2", "--aspect", "1", "--spheres", "1", "--grains", "50", "--L0", "0.02", "--mu-r",
                  str(mu_r), "--settle-max", "0.3", "--run-max", "0.8", "--stop", "law", "--max-iter", "200",
                  "--quiet", "--no-network", "--out", str(tmp_path / f"heap{mu_r}.h5")])
        return np.degrees(np.arctan(r["H_inf_over_L0"] / (1.0 + r["runout"])))

    a = [slope(m) for m in (0.0, 0.05, 0.15)]
    assert a[0] + 3.0 < a[1] and a[1] + 5.0 < a[2], a


@DIMS
def test_a_run_with_rolling_resistance_resumes_from_its_checkpoint_bit_for_bit(dim, tmp_path):
    def make():
        b = gw.ModelBuilder(dim=dim, mu=0.5, mu_r=0.1)
        t = b.add_shape(ball(dim, R), 2500.0)
        rng = np.random.default_rng(1)
        for k in range(6):  # a row on the floor, pushed at random: collisions, rolling
            b.add_grain(t, vec(dim, 2.05 * R * k, R), vel=vec(dim, rng.normal(scale=0.1), 0.0))
        add = b.add_plane if dim == 3 else b.add_line
        add(vec(dim, 0.0, 1.0), np.zeros(dim), mu=0.5, mu_r=0.1)
        return b.finalize("cpu")

    ref = gw.Simulation(make(), dt=1e-4)
    ref.step(300)
    sim = gw.Simulation(make(), dt=1e-4)
    sim.step(150)
    assert np.abs(sim.contacts.M.numpy()).max() > 0  # moments carried in the warm start
    path = str(tmp_path / "roll.ckpt.h5")
    sim.save_checkpoint(path)
    back = gw.Simulation.load_checkpoint(path)
    back.step(150)
    a, b = ref.state.numpy(), back.state.numpy()
    for k in ("x", "q", "v", "w"):
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def rolling_reference(A, n, w0, g):
    """float64: minimise M.A M / 2 + w0.M over the disk |M| <= g of the plane normal to n
    (bisection on the multiplier s of (A_T + s I) M = -w0_T)."""
    T = np.linalg.svd(np.eye(3) - np.outer(n, n))[0][:, :2]  # a basis of the plane
    At, b = T.T @ A @ T, T.T @ w0
    m = -np.linalg.solve(At, b)
    if np.linalg.norm(m) <= g:
        return T @ m
    lo, hi = 0.0, np.linalg.norm(b) / g + 1.0
    for _ in range(200):
        s = 0.5 * (lo + hi)
        m = -np.linalg.solve(At + s * np.eye(2), b)
        lo, hi = (s, hi) if np.linalg.norm(m) > g else (lo, s)
    return T @ (m * g / np.linalg.norm(m))


@pytest.mark.parametrize("scale", [1.0, 1e-12, 1e12, 1e-23])
def test_the_rolling_solve_matches_a_float64_reference(rng, scale):
    """Random SPD blocks (condition up to 1e3, as a rod's inverse inertia gives), spins and
    bounds, stick and slide, at impulse scales far from 1 (tiny grains). At 1e-23 a
    moment's square underflows float32 (a contact just closing on a 5 mm sphere in a
    corner gave such moments, and 0 / 0 a NaN that took the whole column)."""
    from grainwarp.local import solve_rolling

    N = 300
    Q = np.linalg.qr(rng.normal(size=(N, 3, 3)))[0]
    lam = 10.0 ** rng.uniform(0, 3, size=(N, 3))
    A = np.einsum("nij,nj,nkj->nik", Q, lam, Q)
    n = rng.normal(size=(N, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    w0 = rng.normal(size=(N, 3)) * 2.0
    g = np.abs(rng.normal(size=N)) * 0.02 * scale
    g[::10] *= 1e-9  # bounds far below the stick moment (a contact just touching)
    M = solve_rolling(A / scale, n, w0, g)  # M ~ scale
    ref = np.array([rolling_reference(A[i] / scale, n[i], w0[i], g[i]) for i in range(N)])
    assert np.all(np.isfinite(M))
    err = np.linalg.norm(M - ref, axis=1) / np.maximum(np.linalg.norm(ref, axis=1), 1e-3 * g)
    assert err.max() < 2e-4, err.max()
    slid = np.linalg.norm(ref, axis=1) > g * (1 - 1e-9)
    assert 0.2 < slid.mean() < 0.95  # both branches are exercised
    np.testing.assert_allclose(np.linalg.norm(M[slid], axis=1), g[slid], rtol=1e-5)
    np.testing.assert_allclose(np.sum(M * n, 1), 0.0, atol=1e-5 * g.max())


def test_the_2d_rolling_solve_is_the_clamp(rng):
    from grainwarp.local import solve_rolling

    N = 200
    A = 10.0 ** rng.uniform(-1, 3, size=N)
    w0 = rng.normal(size=N)
    g = np.abs(rng.normal(size=N)) * 0.01
    n = np.tile([0.0, 1.0], (N, 1))
    np.testing.assert_allclose(solve_rolling(A, n, w0, g), np.clip(-w0 / A, -g, g), rtol=1e-6, atol=1e-9 * g.max())
