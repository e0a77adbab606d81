"""What a step's solve converges to: the contact law's residual of every step is reported,
and the step can stop on it. The textbook case is a tower of touching spheres (disks) on a
floor, whose k-th contact from the top carries k m g dt."""

import numpy as np
import pytest
from conftest import DIMS, add_floor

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
def test_tower_stopping_on_the_law_residual_gets_k_m_g_dt(dim, n, steps, bound):
    sim = tower(dim, n, stop="law", tol=1e-3, max_iter=200)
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
    change = tower(dim, 40, tol=1e-4, max_iter=200)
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
    sim = gw.Simulation(b.finalize("cpu"), dt=DT, solver=gw.SolverSettings(tol=1e-6))
    sim.step(200)
    s = sim.stats.arrays()
    assert s["law_residual"][-50:].max() < 1e-3  # the resting contact solved; the open one adds nothing
    assert np.all(np.isfinite(s["law_residual"]))


def test_stop_and_reference_velocity_are_checked():
    b = gw.ModelBuilder()
    b.add_grain(b.add_shape(gw.shapes.sphere(R), 1.0), (0.0, 0.0, 0.1))
    model = b.finalize("cpu")
    with pytest.raises(ValueError, match="stop must be one of"):
        gw.Simulation(model, dt=DT, solver=gw.SolverSettings(stop="energy"))
    with pytest.raises(ValueError, match="reference_velocity"):
        gw.Simulation(model, dt=DT, solver=gw.SolverSettings(reference_velocity=0.0))
    assert gw.Simulation(model, dt=DT).settings.v_ref == pytest.approx(9.81 * DT)
    assert gw.Simulation(model, dt=DT, gravity=(0, 0, 0)).settings.v_ref == 1.0


def test_steps_that_end_at_the_cap_are_flagged():
    capped = tower(3, 40, tol=1e-9, max_iter=3)  # a tolerance three sweeps cannot meet
    capped.step(20)
    assert np.all(capped.stats.unconverged == 1) and capped.stats.summary()["unconverged_steps"] == 20
    fixed = tower(3, 40, tol=0.0, max_iter=3)  # tol = 0: a fixed number of sweeps, never "unconverged"
    fixed.step(20)
    assert np.all(fixed.stats.unconverged == 0)
    easy = tower(3, 10, stop="law", tol=1e-2, max_iter=200)
    easy.step(200)
    assert easy.stats.unconverged[-50:].sum() == 0
