"""A step that raises (non-finite values, KeyboardInterrupt, a device error) leaves the
simulation as it was before its batch: state, clock, warm start, step counters and
statistics agree, and the run goes on as if the failed batch had never been started."""

import numpy as np
import pytest
import warp as wp
from conftest import DIMS, small_column

KEYS = ("x", "q", "v", "w", "L", "time")


def same_state(a, b):
    for k in KEYS:
        np.testing.assert_array_equal(a[k], b[k])


def interrupt_launch(monkeypatch, at):
    """Make the at-th graph launch from now on raise KeyboardInterrupt (a Ctrl-C between
    two steps of a batch); returns the list of calls and the undo."""
    real_launch = wp.capture_launch
    calls = []

    def interrupted(graph, *a, **kw):
        calls.append(1)
        if len(calls) == at:
            raise KeyboardInterrupt
        return real_launch(graph, *a, **kw)

    monkeypatch.setattr(wp, "capture_launch", interrupted)
    return calls, lambda: monkeypatch.setattr(wp, "capture_launch", real_launch)


@DIMS
def test_keyboard_interrupt_mid_batch_rolls_back_and_the_run_goes_on_bit_for_bit(dim, monkeypatch):
    ref, _ = small_column(dim, n=30)
    ref.step(40)
    sim, _ = small_column(dim, n=30)
    sim.step(20)
    before = sim.state.numpy()
    calls, undo = interrupt_launch(monkeypatch, 7)
    with pytest.raises(KeyboardInterrupt):
        sim.step(20)
    undo()
    assert len(calls) == 7  # six steps of the batch ran before the interrupt
    same_state(sim.state.numpy(), before)
    assert sim.steps_done == 20 and len(sim.stats.iterations) == 20
    assert int(sim.scratch.step_counter.numpy()[0]) == 20  # device and host counters agree
    sim.step(20)
    same_state(sim.state.numpy(), ref.state.numpy())
    for k, v in ref.stats.arrays().items():
        np.testing.assert_array_equal(sim.stats.arrays()[k], v)


@DIMS
def test_non_finite_step_leaves_the_clock_and_counters_where_they_were(dim):
    """Three failing step(5) calls do not move the clock (the issue saw 15 steps of time
    with steps_done = 0); after fixing the cause the run goes on."""
    sim, _ = small_column(dim, n=20)
    sim.step(10)
    t0, before = sim.time, sim.state.numpy()
    v = sim.state.body_v.numpy()
    v[3] = np.nan
    sim.state.body_v.assign(v)
    for _ in range(3):
        with pytest.raises(FloatingPointError, match="back at the start of this batch: step 10"):
            sim.step(5)
        assert sim.time == t0 and sim.steps_done == 10 and len(sim.stats.time) == 10
    v[3] = before["v"][3]
    sim.state.body_v.assign(v)
    sim.step(5)
    assert sim.steps_done == 15 and np.isclose(sim.time, t0 + 5 * sim.dt, rtol=1e-6)
    assert np.all(np.isfinite(sim.state.numpy()["v"]))


def test_after_an_interrupt_the_non_finite_guard_still_sees_new_steps(monkeypatch):
    """The issue's case: after a Ctrl-C inside step() a NaN injected later ran on silently
    (the guard read stale statistics slots)."""
    sim, _ = small_column(3, n=20)
    sim.step(5)
    _, undo = interrupt_launch(monkeypatch, 3)
    with pytest.raises(KeyboardInterrupt):
        sim.step(10)
    undo()
    v = sim.state.body_v.numpy()
    v[0] = np.inf
    sim.state.body_v.assign(v)
    with pytest.raises(FloatingPointError):
        sim.step(3)


def test_an_exception_in_the_eager_step_rolls_back(monkeypatch):
    """A failure inside a stage (here: detection raising, as a device error would) before
    any graph exists leaves the fresh simulation untouched."""
    from grainwarp import stages

    sim, _ = small_column(3, n=20)
    before = sim.state.numpy()
    real = stages.find_contacts
    calls = []

    def failing(*a, **kw):
        calls.append(1)
        if len(calls) == 1:
            real(*a, **kw)
            raise RuntimeError("device error")
        return real(*a, **kw)

    monkeypatch.setattr(stages, "find_contacts", failing)
    with pytest.raises(RuntimeError, match="device error"):
        sim.step(4)
    same_state(sim.state.numpy(), before)
    assert sim.steps_done == 0 and int(sim.scratch.step_counter.numpy()[0]) == 0
    sim.step(4)
    assert sim.steps_done == 4
