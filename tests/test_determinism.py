"""Determinism: the same inputs on the same device give the same results, bit for bit,
however the steps are batched; host snapshots are copies."""

import numpy as np
import pytest
from conftest import DIMS, small_column

import grainwarp as gw


def run_column(dim, batches):
    sim, walls = small_column(dim)
    for k in batches[:-1]:
        sim.step(k)
    sim.remove_wall(walls["gate"])
    sim.step(batches[-1])
    return sim.state.numpy(), sim.stats.arrays()


@DIMS
def test_same_scene_twice_is_bit_identical(dim):
    out = [run_column(dim, [250, 100]) for _ in range(2)]
    for k in ("x", "q", "v", "w", "L"):
        np.testing.assert_array_equal(out[0][0][k], out[1][0][k])
    for k in out[0][1]:
        np.testing.assert_array_equal(out[0][1][k], out[1][1][k])
    assert out[0][1]["contacts"].max() > 20


@DIMS
def test_batching_of_steps_does_not_change_the_trajectory(dim):
    """step(250) and step(1) + step(249) + ... run the same steps: one batch per
    statistics window or many small ones give the same bits."""
    one = run_column(dim, [250, 100])
    many = run_column(dim, [1, 120, 129, 37, 63])
    for k in ("x", "q", "v", "w", "L"):
        np.testing.assert_array_equal(one[0][k], many[0][k])
    np.testing.assert_array_equal(one[1]["iterations"], many[1]["iterations"])


def test_host_snapshots_do_not_alias_the_live_state():
    b = gw.ModelBuilder()
    t = b.add_shape(gw.shapes.sphere(0.01), 1000.0)
    b.add_grain(t, (0, 0, 0.5))
    sim = gw.Simulation(b.finalize("cpu"), dt=1e-3)
    before = sim.state.numpy()
    contacts = sim.contact_arrays()
    sim.step(10)
    assert before["x"][0, 2] == 0.5 and sim.state.numpy()["x"][0, 2] < 0.5
    assert len(contacts["gap"]) == 0


@DIMS
def test_a_fork_goes_on_as_the_original_would(dim):
    """Simulation.fork() carries the state, the clock, the warm start and the removed gate:
    the fork and the original then run the same steps, bit for bit; a fork with other
    solver settings starts from the same packing."""
    sim, walls = small_column(dim)
    sim.step(200)
    sim.remove_wall(walls["gate"])
    sim.step(20)
    twin = sim.fork()
    other = sim.fork(solver=gw.SolverSettings(stop="law", tol=1e-4, max_iter=300))
    assert twin.time == sim.time and other.solver.stop == "law"
    for s in (sim, twin):
        s.step(60)
    a, b = sim.state.numpy(), twin.state.numpy()
    for k in ("x", "q", "v", "w", "L"):
        np.testing.assert_array_equal(a[k], b[k])
    np.testing.assert_array_equal(sim.stats.iterations[-60:], twin.stats.iterations)
    assert abs(twin.time - sim.time) <= 1e-6 * sim.time
    # the gate's removal is carried (not only through the state): it stays open
    np.testing.assert_array_equal(other.scratch.wall_remove_at.numpy(), sim.scratch.wall_remove_at.numpy())
    assert np.isfinite(other.scratch.wall_remove_at.numpy()[walls["gate"]])


@DIMS
def test_accelerated_jacobi_is_bit_identical_run_to_run(dim):
    out = []
    for _ in range(2):
        sim, walls = small_column(dim)
        sim = sim.fork(solver=gw.SolverSettings(method="nesterov", max_iter=50))
        sim.step(150)
        out.append((sim.state.numpy(), sim.stats.arrays()))
    for k in ("x", "q", "v", "w", "L"):
        np.testing.assert_array_equal(out[0][0][k], out[1][0][k])
    np.testing.assert_array_equal(out[0][1]["iterations"], out[1][1]["iterations"])


@DIMS
@pytest.mark.parametrize("method", ["jacobi", "nesterov", "gauss_seidel"])
def test_the_cpu_graph_gives_the_eager_bits(dim, method):
    """The step captured as Warp's CPU graph (the default) and replayed gives the bits of
    the eager step, while contacts come and go and the sweeps per step vary (capture_while
    on the CPU), through a gate opening and a contact-buffer regrowth."""
    runs = []
    for use_graph in (True, False):
        sim, walls = small_column(dim, capacity=16)
        sim = sim.fork(solver=gw.SolverSettings(method=method, max_iter=50), use_graph=use_graph, capacity=16)
        sim.step(300)
        sim.remove_wall(walls["gate"])
        sim.step(150)
        runs.append((sim.state.numpy(), sim.stats.arrays(), sim.graph_captured))
    assert runs[0][2] and not runs[1][2]
    for k in ("x", "q", "v", "w", "L"):
        np.testing.assert_array_equal(runs[0][0][k], runs[1][0][k])
    np.testing.assert_array_equal(runs[0][1]["iterations"], runs[1][1]["iterations"])
    assert len(np.unique(runs[0][1]["iterations"])) > 3 and runs[0][1]["contacts"].max() > 16
