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
    assert gw.Simulation(model, dt=DT).settings.v_ref == pytest.approx(9.81 * DT)
    assert gw.Simulation(model, dt=DT, gravity=(0, 0, 0)).settings.v_ref == 1.0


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
def test_nesterov_jacobi_is_more_accurate_at_equal_sweeps_and_stays_in_the_cones(dim):
    """From one settled column (a fork), the same step with 60 sweeps: the accelerated
    Jacobi's impulses score a smaller FCLIB error on the step's own assembled problem than
    plain Jacobi's, and lie in the friction cones (the step returns X, not the
    extrapolated point)."""
    from grainwarp import assemble
    from grainwarp.problems import error

    sim, _ = small_column(dim)
    sim.step(1200)
    errs = {}
    for method in ("jacobi", "nesterov"):
        f = sim.fork(solver=gw.SolverSettings(stop="change", tol=0.0, max_iter=60, method=method))
        problem = assemble.assemble(f)
        f.step(1)
        c = f.contact_arrays(("P", "mu"))
        errs[method] = error(problem, c["P"].astype(np.float64).ravel())
        assert cone_violation(c["P"].astype(np.float64), c["mu"]) < 1e-5
    assert errs["nesterov"] < 0.85 * errs["jacobi"], errs  # measured: 0.70 of it (3D and 2D)
