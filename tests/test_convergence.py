"""What a step's solve converges to: the contact law's residual of every step is reported,
and the step can stop on it. The textbook case is a tower of touching spheres (disks) on a
floor, whose k-th contact from the top carries k m g dt."""

import numpy as np
import pytest
from conftest import DIMS, add_floor, small_column

import grainwarp as gw
from grainwarp.studies import towers

DT = 1e-4
R = 0.005


def tower(dim, n, **solver):
    return towers.tower(dim, n, gw.SolverSettings(**solver), dt=DT, r=R)


def tower_error(sim, n):
    """Worst relative error of the normal impulses against k m g dt."""
    assert len(sim.contact_arrays()["P"]) == n  # n - 1 sphere pairs and the floor
    return towers.impulse_error(sim, n)


@DIMS
@pytest.mark.parametrize("n,steps,bound", [(40, 600, 1e-3), (80, 1000, 1e-2)])
def test_tower_at_the_default_settings_gets_k_m_g_dt(dim, n, steps, bound):
    """The engine's defaults (stop="law", tol 1e-3 g dt, 200 sweeps, Jacobi) get a tower's
    impulses right (measured after 600 / 1000 steps: 40 spheres 1.9e-4 (3D), 6.8e-5 (2D);
    80 spheres 5.7e-3, 4.0e-3)."""
    defaults = gw.SolverSettings()
    assert (defaults.stop, defaults.tol, defaults.max_iter, defaults.method) == ("law", 1e-3, 200, "jacobi")
    sim = tower(dim, n)
    sim.step(steps)
    assert tower_error(sim, n) < bound
    s = sim.stats.arrays()
    converged = s["law_residual"] <= 1e-3 * (1 + 1e-6)
    capped = s["iterations"] >= 200
    assert np.all(converged | capped), "a step ends converged or at the cap"
    if n == 40:  # settled: the warm start carries the solution, one sweep confirms it
        assert converged[-100:].all() and s["iterations"][-100:].max() <= 2
    else:  # the 80-tower still settles after 1000 steps: some steps end at the cap
        assert converged[-100:].mean() > 0.5


@DIMS
def test_a_towers_first_step_solves_its_float32_gaps_not_k_m_g_dt(dim):
    """A tower placed touching starts with gaps of float32 round-off (a few 1e-9 m at
    r = 5 mm), and the quasi-inelastic law lets a gap d close at d / dt: at dt = 1e-4 s
    that is a few % of g dt, so the first step's exact solution (the float64 solve of the
    engine's own problem, `towers.step_reference`) is not k m g dt. The engine converges to
    that solution. With r = 0.5 m every centre and gap is exact in float32, and the
    reference is k m g dt."""
    n = 10
    for r, gap_effect in ((0.5, False), (0.005, True)):
        sim = towers.tower(dim, n, gw.SolverSettings(method="gauss_seidel", tol=1e-6, max_iter=3000),
                           dt=DT, r=r)
        ref = towers.step_reference(sim)
        c = sim.contact_arrays(("body_a", "body_b", "gap"))
        lower = np.where(c["body_b"] < 0, -1, np.minimum(c["body_a"], c["body_b"]))
        kmg = (n - 1 - lower) * float(sim.model.body_mass_host[0]) * towers.G * DT
        sim.step(1)
        P = sim.contact_arrays(("P",))["P"][:, 0]
        assert np.max(np.abs(P - ref) / kmg) < 1e-4  # converged to the step's solution
        if gap_effect:
            assert np.abs(c["gap"]).max() > 0
            assert np.max(np.abs(ref - kmg) / kmg) > 0.01
        else:
            assert np.all(c["gap"] == 0) and np.max(np.abs(ref - kmg) / kmg) < 1e-6


@DIMS
def test_the_law_residual_shows_what_the_change_test_hides(dim):
    """Stopping on the change between sweeps at tol 1e-4 leaves a 40-tower's impulses off
    while each step 'converges'; the reported law residual says so, and the law test,
    tighter in the same units, fixes it."""
    change = tower(dim, 40, stop="change", tol=1e-4, max_iter=200)
    change.step(600)
    law = tower(dim, 40, stop="law", tol=1e-3, max_iter=200)
    law.step(600)
    r_change = change.stats.summary(last=100)["law_residual_max"]
    r_law = law.stats.summary(last=100)["law_residual_max"]
    met = change.stats.residual[-100:] <= 1e-4
    assert met.mean() > 0.9  # the change test is met (but for a few steps at the cap)
    assert r_law <= 1e-3 * (1 + 1e-6) and r_change > 5 * r_law
    assert tower_error(law, 40) < tower_error(change, 40)


def test_law_residual_is_zero_at_rest_and_in_free_flight():
    b = gw.ModelBuilder(mu=0.5)
    t = b.add_shape(gw.shapes.sphere(R), 2500.0)
    b.add_grain(t, (0.0, 0.0, R))
    b.add_grain(t, (0.1, 0.0, 0.05))  # falling, far from everything
    add_floor(b, mu=0.5)
    sim = gw.Simulation(b.finalize("cpu"), dt=DT, solver=gw.SolverSettings(stop="change", tol=1e-6))
    sim.step(200)
    s = sim.stats.arrays()
    assert s["law_residual"][-50:].max() < 1e-3  # the resting contact solved; the open one adds nothing
    assert np.all(np.isfinite(s["law_residual"]))


def test_stop_method_and_reference_velocity_are_checked():
    b = gw.ModelBuilder()
    b.add_grain(b.add_shape(gw.shapes.sphere(R), 1.0), (0.0, 0.0, 0.1))
    model = b.finalize("cpu")
    with pytest.raises(ValueError, match="stop must be one of"):
        gw.Simulation(model, dt=DT, solver=gw.SolverSettings(stop="energy"))
    with pytest.raises(ValueError, match="reference_velocity"):
        gw.Simulation(model, dt=DT, solver=gw.SolverSettings(reference_velocity=0.0))
    with pytest.raises(ValueError, match="method must be one of"):
        gw.Simulation(model, dt=DT, solver=gw.SolverSettings(method="cg"))
    with pytest.raises(ValueError, match="needs accumulate='gather'"):
        gw.Simulation(model, dt=DT, solver=gw.SolverSettings(method="nesterov", accumulate="atomic"))
    with pytest.raises(ValueError, match="order must be one of"):
        gw.Simulation(model, dt=DT, solver=gw.SolverSettings(method="gauss_seidel", order="random"))
    with pytest.raises(ValueError, match="order='symmetric' is a Gauss-Seidel sweep order: it needs method='gauss_seidel', got 'jacobi'"):
        gw.Simulation(model, dt=DT, solver=gw.SolverSettings(order="symmetric"))
    assert gw.Simulation(model, dt=DT).settings.v_ref == pytest.approx(9.81 * DT)
    assert gw.Simulation(model, dt=DT, gravity=(0, 0, 0)).settings.v_ref == 1.0


def _cloud(dim, speeds):
    """Free spheres (disks), far apart, with the given velocities: no contact."""
    b = gw.ModelBuilder(dim=dim)
    t = b.add_shape(gw.shapes.sphere(R) if dim == 3 else gw.shapes2d.disk(R), 2500.0)
    for k, v in enumerate(speeds):
        x = np.zeros(dim)
        x[0] = 0.1 * k
        b.add_grain(t, x, vel=v)
    return b.finalize("cpu")


@DIMS
def test_the_flow_reference_velocity_adds_the_grains_mean_speed(dim, rng):
    """reference="flow": each step's v_ref is |g| dt plus the bodies' mean speed at the
    start of the step (fixed-point sum: within 1/512 |g| dt per body); "gravity" and a
    given reference_velocity stay what they were, every step."""
    v = rng.normal(size=(7, dim)) * 0.3
    model = _cloud(dim, v)
    g = np.zeros(dim)
    g[-1] = -9.81
    flow = gw.Simulation(model, dt=DT, gravity=g, solver=gw.SolverSettings(reference="flow"))
    speeds = []
    for _ in range(3):
        speeds.append(np.linalg.norm(flow.state.body_v.numpy(), axis=1).mean())
        flow.step(1)
    v0 = 9.81 * DT
    assert flow.stats.v_ref == pytest.approx(v0 + np.array(speeds), abs=v0 / 512)
    assert flow.stats.v_ref[0] > 10 * v0
    grav = gw.Simulation(model, dt=DT, gravity=g)
    grav.step(3)
    assert np.all(grav.stats.v_ref == np.float32(v0))
    fixed = gw.Simulation(model, dt=DT, gravity=g, solver=gw.SolverSettings(reference_velocity=0.25, reference="flow"))
    fixed.step(1)
    assert fixed.stats.v_ref[0] == pytest.approx(0.25 + speeds[0], abs=0.25 / 512)
    with pytest.raises(ValueError, match="SolverSettings.reference must be one of"):
        gw.Simulation(model, dt=DT, solver=gw.SolverSettings(reference="speed"))


@DIMS
def test_a_tower_at_rest_is_solved_alike_with_the_flow_reference(dim):
    """At rest the grains' mean speed is small against |g| dt: the 40-tower is as right
    with reference="flow" as with the default, and its converged steps meet tol in their
    own v_ref."""
    sim = tower(dim, 40, reference="flow")
    sim.step(600)
    assert tower_error(sim, 40) < 1e-3
    s = sim.stats.arrays()
    assert np.all(s["v_ref"] >= np.float32(9.81 * DT)) and s["v_ref"][-100:].max() < 1.1 * 9.81 * DT
    assert np.all((s["law_residual"] <= 1e-3 * (1 + 1e-6)) | (s["iterations"] >= 200))


def test_steps_that_end_at_the_cap_are_flagged():
    capped = tower(3, 40, stop="change", tol=1e-9, max_iter=3)  # a tolerance three sweeps cannot meet
    capped.step(20)
    assert np.all(capped.stats.unconverged == 1) and capped.stats.summary()["unconverged_steps"] == 20
    fixed = tower(3, 40, stop="change", tol=0.0, max_iter=3)  # tol = 0: a fixed number of sweeps, never "unconverged"
    fixed.step(20)
    assert np.all(fixed.stats.unconverged == 0)
    easy = tower(3, 10, stop="law", tol=1e-2, max_iter=200)
    easy.step(200)
    assert easy.stats.unconverged[-50:].sum() == 0


# ---------------------------------------------------------------------- accelerated Jacobi
def cone_violation(P, mu):
    """Largest amount by which impulses leave their friction cones (relative to |P|)."""
    tangential = np.linalg.norm(P[:, 1:], axis=1)
    bad = np.maximum(-P[:, 0], tangential - mu * P[:, 0])
    return float(np.max(bad / np.maximum(np.linalg.norm(P, axis=1), 1e-30)))


@DIMS
@pytest.mark.parametrize("method,sweeps,ratio", [("nesterov", 60, 0.85), ("gauss_seidel", 30, 0.5)])
def test_faster_methods_are_more_accurate_than_jacobi_at_equal_sweeps(dim, method, sweeps, ratio):
    """From one settled column (a fork), the same step with a fixed number of sweeps: the
    accelerated Jacobi's and Gauss-Seidel's impulses score a smaller FCLIB error on the
    step's own assembled problem than plain Jacobi's (measured: nesterov 0.76 / 0.67 of it
    at 60 sweeps, Gauss-Seidel 0.35 / 0.43 at 30, 3D / 2D) and lie in the friction cones (nesterov returns X, not the extrapolated point)."""
    from grainwarp import assemble
    from grainwarp.problems import error

    sim, _ = small_column(dim)
    sim.step(1200)
    errs = {}
    for m in ("jacobi", method):
        f = sim.fork(solver=gw.SolverSettings(stop="change", tol=0.0, max_iter=sweeps, method=m))
        problem = assemble.assemble(f)
        f.step(1)
        c = f.contact_arrays(("P", "mu"))
        errs[m] = error(problem, c["P"].astype(np.float64).ravel())
        assert cone_violation(c["P"].astype(np.float64), c["mu"]) < 1e-5
    assert errs[method] < ratio * errs["jacobi"], errs


# ---------------------------------------------------------------------- coloured Gauss-Seidel
def gauss_seidel(**kw):
    return gw.SolverSettings(method="gauss_seidel", **kw)


def colouring(sim):
    c = sim.contacts
    n = int(c.count.numpy()[0])
    return (c.color.numpy()[:n].copy(), c.color_order.numpy()[:n].copy(), c.body_a.numpy()[:n].copy(),
            c.body_b.numpy()[:n].copy())


@DIMS
def test_the_colouring_is_proper_and_orders_the_contacts(dim):
    """After steps of a settled column: every contact has a colour, no two contacts of
    one colour share a body, color_order lists each contact once, colour by colour, and
    the colours are no more than the largest number of neighbours plus one (the greedy
    bound) and are reported per step."""
    sim, _ = small_column(dim)
    sim.step(600)
    f = sim.fork(solver=gauss_seidel(stop="change", tol=1e-4, max_iter=50))
    f.step(3)
    color, order, ba, bb = colouring(f)
    n = len(color)
    assert n > 50 and color.min() >= 0
    for k in range(color.max() + 1):
        members = np.nonzero(color == k)[0]
        bodies = np.concatenate([ba[members], bb[members][bb[members] >= 0]])
        assert len(np.unique(bodies)) == len(bodies), f"colour {k} has two contacts on one body"
    assert sorted(order.tolist()) == list(range(n))
    assert np.all(np.diff(color[order]) >= 0)
    per_body = np.bincount(np.concatenate([ba, bb[bb >= 0]]), minlength=sim.model.n_bodies)
    degree = per_body[ba] + np.where(bb >= 0, per_body[np.maximum(bb, 0)], 1) - 2
    assert color.max() + 1 <= degree.max() + 1
    assert f.stats.colors[-1] == color.max() + 1


@DIMS
def test_gauss_seidel_is_the_sequential_sweep_in_colour_order(dim):
    """Five engine sweeps of one step from a settled column equal five sweeps of the
    assembled problem's sequential Gauss-Seidel (an independent code path: assembled W,
    `fclib.solve`) in the engine's colour order from the same warm start; and the
    per-colour launches (CUDA's mode) give the same bits as the one-launch sweep (CPU's)."""
    from grainwarp import assemble, fclib

    sim, _ = small_column(dim)
    sim.step(600)
    settings = gauss_seidel(stop="change", tol=0.0, max_iter=5)
    run = sim.fork(solver=settings)
    run.step(1)
    P = run.contact_arrays(("P",))["P"].astype(np.float64)
    _, order, _, _ = colouring(run)
    ref = sim.fork(solver=settings)
    problem = assemble.assemble(ref)
    d, n = dim, problem.n_contacts
    assert n == len(P)
    rows = (d * order[:, None] + np.arange(d)).ravel()
    permuted = type(problem)(d, problem.W[rows][:, rows].tocsr(), problem.q[rows], problem.mu[order])
    r0 = ref.contacts.P.numpy()[:n][order].astype(np.float64)
    out = fclib.solve(permuted, "gauss_seidel", tol=0.0, max_iter=5, check_every=5, r0=r0, safeguard=False)
    P_ref = np.empty_like(P)
    P_ref[order] = out.r.reshape(n, d)
    assert np.max(np.abs(P - P_ref)) < 1e-4 * np.max(np.abs(P_ref))
    launches = sim.fork(solver=settings)
    launches.settings.per_color = True
    launches.step(1)
    assert np.array_equal(launches.contacts.P.numpy()[:n], run.contacts.P.numpy()[:n])
    assert np.array_equal(launches.state.body_v.numpy(), run.state.body_v.numpy())


@DIMS
@pytest.mark.parametrize("n,steps,bound", [(40, 600, 1e-3), (80, 1000, 1e-2)])
def test_gauss_seidel_towers_in_fewer_sweeps(dim, n, steps, bound):
    """The towers' k m g dt with method="gauss_seidel" at the default stop (measured after
    600 / 1000 steps: 40 spheres 9.1e-5 (3D), 6.8e-5 (2D); 80 spheres 3.4e-4, 4.0e-4, one
    sweep per step against Jacobi's 73 and 61 for the 80-towers)."""
    sim = tower(dim, n, method="gauss_seidel")
    sim.step(steps)
    assert tower_error(sim, n) < bound
    jac = tower(dim, n)
    jac.step(steps)
    assert sim.stats.iterations.sum() <= jac.stats.iterations.sum()
    backed_off = sim.stats.relaxation < 1.0  # the safeguard acts only on steps that stalled
    assert np.all(sim.stats.iterations[backed_off] >= 10) and backed_off.mean() < 0.3


def test_a_stalled_gauss_seidel_step_lowers_its_relaxation():
    """The safeguard: once a short tower's law residual is at float32 round-off, a
    tolerance below it stalls the measure, and each stall of 10 sweeps multiplies the
    relaxation by 0.7, down to 0.2; the steps are flagged; the answer stays right."""
    sim = tower(3, 10, method="gauss_seidel", stop="law", tol=1e-9, max_iter=100)
    sim.step(60)
    rel = sim.stats.relaxation[-20:]
    assert np.all(rel < 1.0) and np.all(rel >= 0.2 - 1e-7)
    assert np.all(sim.stats.unconverged[-20:] == 1)
    assert sim.stats.law_residual[-20:].max() < 1e-3 and tower_error(sim, 10) < 1e-3


# ---------------------------------------------------------------------- symmetric Gauss-Seidel (CPU)
@DIMS
def test_the_symmetric_order_is_the_sequential_sweep_forward_then_backward(dim):
    """Five engine sweeps of one step with order="symmetric" from a settled column equal five
    sweeps of the assembled problem's sequential Gauss-Seidel (`fclib.solve`, an independent
    code path) from the same warm start, the contacts in their own order on the first,
    third and fifth sweeps and reversed on the second and fourth; and they are not the
    coloured sweep's numbers."""
    from grainwarp import assemble, fclib

    sim, _ = small_column(dim)
    sim.step(600)
    settings = gauss_seidel(stop="change", tol=0.0, max_iter=5, order="symmetric")
    run = sim.fork(solver=settings)
    run.step(1)
    P = run.contact_arrays(("P",))["P"].astype(np.float64)
    ref = sim.fork(solver=settings)
    problem = assemble.assemble(ref)
    d, n = dim, problem.n_contacts
    assert n == len(P) and n > 50
    r = ref.contacts.P.numpy()[:n].astype(np.float64)
    for sweep in range(5):
        order = np.arange(n) if sweep % 2 == 0 else np.arange(n)[::-1]
        rows = (d * order[:, None] + np.arange(d)).ravel()
        permuted = type(problem)(d, problem.W[rows][:, rows].tocsr(), problem.q[rows], problem.mu[order])
        out = fclib.solve(permuted, "gauss_seidel", tol=0.0, max_iter=1, check_every=1, r0=r[order].ravel(),
                          safeguard=False)
        r[order] = out.r.reshape(n, d)
    assert np.max(np.abs(P - r)) < 1e-4 * np.max(np.abs(r))
    colour = sim.fork(solver=gauss_seidel(stop="change", tol=0.0, max_iter=5))
    colour.step(1)
    assert not np.array_equal(colour.contacts.P.numpy()[:n], run.contacts.P.numpy()[:n])


@DIMS
def test_symmetric_gauss_seidel_towers_and_piles_converge_and_repeat(dim):
    """order="symmetric" at the default stop: the 40-tower's impulses within 1e-3 of k m g dt
    after 600 steps (measured 5.1e-4 (3D), 5.3e-4 (2D)), every step converged or at the cap,
    no colouring done; a settling pile's steps meet the law tolerance as the coloured
    sweep's do, and a second run gives the same bits."""
    from conftest import settling_pile

    sim = tower(dim, 40, method="gauss_seidel", order="symmetric")
    sim.step(600)
    assert tower_error(sim, 40) < 1e-3
    s = sim.stats.arrays()
    assert np.all((s["law_residual"] <= 1e-3 * (1 + 1e-6)) | (s["iterations"] >= 200))
    assert s["iterations"][-100:].mean() <= 2 and np.all(s["colors"] == 0)  # settled: 1.4 sweeps a step
    runs = []
    for _ in range(2):
        pile = settling_pile(dim, np.random.default_rng(5))
        pile = pile.fork(solver=gauss_seidel(order="symmetric"))
        pile.step(400)
        runs.append(pile)
    st = runs[0].stats.arrays()
    done = st["iterations"] < 200
    assert done.mean() > 0.9 and np.all(st["law_residual"][done] <= 1e-3 * (1 + 1e-6))
    assert np.array_equal(runs[0].state.body_x.numpy(), runs[1].state.body_x.numpy())
