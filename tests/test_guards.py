"""Run-time guards: each warns (or, where results would be meaningless, raises) with the
rule it applies, and `stats.summary()` counts it; the scenes of the issue that ran on
silently."""

import warnings

import numpy as np
import pytest
from conftest import small_column

import grainwarp as gw
from grainwarp.checks import InputError


def stack(r=0.005, z0=0.0, density=2500.0):
    b = gw.ModelBuilder(mu=0.5)
    t = b.add_shape(gw.shapes.sphere(r), density)
    for k in range(3):
        b.add_grain(t, (0, 0, z0 + r + 2 * r * k))
    b.add_plane((0, 0, 1), (0, 0, z0))
    return b.finalize("cpu")


def caught(fn):
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        out = fn()
    return out, [str(x.message) for x in w if issubclass(x.category, RuntimeWarning)]


def test_a_normal_stack_raises_no_warning():
    sim, msgs = caught(lambda: gw.Simulation(stack(), dt=2e-4))
    _, more = caught(lambda: sim.step(300))
    assert msgs + more == []
    s = sim.stats.summary()
    assert s["fast_steps"] == 0 and s["overlap_steps"] == 0 and s["path_unresolved"] == 0


def test_too_large_a_time_step_is_reported_with_its_rule():
    """dt 10x the main job's: overlaps, missed contacts and steps at the cap, each said."""
    sim, walls = small_column(3, n=60)
    sim = sim.fork(dt=2e-3)
    _, msgs = caught(lambda: sim.step(300))
    text = " | ".join(msgs)
    assert "of the smallest sphere diameter" in text  # overlap
    assert "(|v| + |w| R) dt <= alert" in text and "asks for dt <=" in text
    assert "sweep cap" in text
    s = sim.stats.summary()
    assert s["fast_steps"] > 0 and s["overlap_steps"] > 0 and s["unconverged_steps"] > 0


def test_a_growing_overlap_is_warned_about_each_time_it_doubles():
    """Deepest overlaps of successive batches, in % of a 1 cm diameter: 0.5 is not warned
    about, 1.5 is (above 1 %), 2.5 not (under twice 1.5), 3.5 is, 6 not, 7.5 is; each later
    warning says it grew, and a batch that broke the time-step rule names the dt it asks
    for. A checkpoint's older `True` resumes as a warning at 1 %."""
    from grainwarp.guards import overlap_warning

    d, warned, said = 0.01, 0.0, []
    for pct in (0.5, 1.5, 2.5, 3.5, 6.0, 7.5):
        due = overlap_warning(np.array([0.0, pct / 100 * d, 0.0]), 40, np.zeros(3), d, warned, 2e-4, 5e-4, 7)
        said.append(due is not None)
        if due is not None:
            assert due[0] == pytest.approx(pct / 100 * d)
            assert f"{pct:.1f}% of the smallest sphere diameter" in due[1] and "by step 41" in due[1]
            assert "(7 so far at the cap)" in due[1] and "asks for dt" not in due[1]
            assert ("more than twice the last warning's" in due[1]) == (warned > 0)
            warned = due[0]
    assert said == [False, True, False, True, False, True]
    due = overlap_warning(np.array([0.02 * d]), 0, np.array([1e-3]), d, 0.0, 2e-4, 5e-4, 0)
    assert "asks for dt <= 0.0001" in due[1]

    sim = gw.Simulation(stack(), dt=2e-4)
    assert sim.warning_state()["_overlap_warned"] == 0.0
    state = sim.warning_state()
    state["_overlap_warned"] = True
    sim.set_warning_state(state)
    assert sim.warning_state()["_overlap_warned"] == pytest.approx(0.01 * 2 * sim.model.r_min)


def test_the_time_step_rule_is_counted_and_the_main_job_scene_gets_no_overlap_warning():
    """The rain of the main job's scene breaks the (conservative) rule in some steps with
    overlaps below the warning level: counted, not warned about (its steps at the sweep
    cap are: issue 12's finding)."""
    sim, walls = small_column(3, n=60, max_iter=200)
    _, msgs = caught(lambda: sim.step(400))
    s = sim.stats.summary()
    travel = (sim.stats.max_speed + sim.stats.max_spin * sim.reach) * sim.dt  # the rule, as docs/method.md states it
    assert s["fast_steps"] == int(np.sum(travel > sim.alert)) and s["fast_steps"] > 0
    assert not any("overlap" in m or "alert" in m for m in msgs)


def test_a_scene_far_from_the_origin_is_warned_about():
    """The issue's stack on a floor at z = 1000 m: float32 positions 6e-5 m apart."""
    _, msgs = caught(lambda: gw.Simulation(stack(z0=1000.0), dt=2e-4))
    assert len(msgs) == 1 and "Recentre" in msgs[0] and "1.22%" in msgs[0]
    _, msgs = caught(lambda: gw.Simulation(stack(z0=1.0), dt=2e-4))
    assert msgs == []


def test_tiny_grains_are_refused_or_warned_with_the_units_to_use():
    """r = 1e-7 m collapsed into itself, r = 1e-6 m reported unresolved solves; the same
    stack in mm and mg runs clean."""
    with pytest.raises(InputError, match="lengths in mm and masses in mg"):
        gw.Simulation(stack(r=1e-7), dt=2e-4)
    sim, msgs = caught(lambda: gw.Simulation(stack(r=1e-6), dt=2e-4))
    assert len(msgs) == 1 and "impulse scale" in msgs[0]
    _, msgs = caught(lambda: sim.step(100))
    assert any("not resolved" in m for m in msgs) and sim.stats.summary()["path_unresolved"] > 0
    mm = gw.Simulation(stack(r=1e-3, density=2.5), dt=2e-4, gravity=(0, 0, -9810.0))  # 1 um in mm, mg
    _, msgs = caught(lambda: mm.step(100))
    assert msgs == [] and mm.stats.summary()["path_unresolved"] == 0
    np.testing.assert_allclose(mm.state.numpy()["x"][:, 2], [1e-3, 3e-3, 5e-3], rtol=2e-3)


def test_grains_passing_through_each_other_stop_the_run():
    """An overlap beyond half the smallest diameter is an error, and the batch is rolled back."""
    sim = gw.Simulation(stack(), dt=2e-4)
    sim.step(10)
    x = sim.state.body_x.numpy()
    x[1, 2] = x[0, 2] + 0.004  # 6 mm of overlap on 10 mm spheres
    sim.state.body_x.assign(x)
    t = sim.time
    with pytest.raises(FloatingPointError, match="pass through each other"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sim.step(5)
    assert sim.time == t and sim.steps_done == 10
