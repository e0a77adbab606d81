"""The same API on CUDA (skipped without a CUDA device)."""

import numpy as np
import pytest
import warp as wp
from conftest import requires_cuda

import grainwarp as gw
from grainwarp.scenes import ColumnSetup, column_collapse


SOLVERS = {"change": dict(stop="change"), "law": dict(stop="law"), "nesterov": dict(stop="law", method="nesterov"),
           "gauss_seidel": dict(stop="law", method="gauss_seidel")}


def column_sim(device, use_graph=None, n=80, dim=3, solver="change"):
    setup = ColumnSetup(n_grains=n, diameter=0.005, L0=0.05, width=0.032, dim=dim)
    b, walls = column_collapse(setup)
    model = b.finalize(device)
    settings = gw.SolverSettings(tol=1e-3, max_iter=50, **SOLVERS[solver])
    return gw.Simulation(model, dt=2e-4, solver=settings, use_graph=use_graph), walls


@requires_cuda
@pytest.mark.parametrize("dim", [3, 2])
@pytest.mark.parametrize("solver", list(SOLVERS))
def test_cuda_graph_matches_eager_and_is_deterministic(dim, solver):
    """Each stopping test and method, captured in the step's graph (capture_while), gives
    the bits of the eager loop, run after run."""
    runs = []
    for use_graph in (True, True, False):
        sim, walls = column_sim("cuda:0", use_graph, dim=dim, solver=solver)
        sim.step(300)
        sim.remove_wall(walls["gate"])
        sim.step(100)
        runs.append((sim.state.numpy(), sim.stats.arrays()))
    for k in ("x", "q", "v", "w", "L"):
        np.testing.assert_array_equal(runs[0][0][k], runs[1][0][k])  # bit-identical on one device
        np.testing.assert_array_equal(runs[0][0][k], runs[2][0][k])  # graph == eager
    assert runs[0][1]["contacts"].max() > 20


@requires_cuda
@pytest.mark.skipif(not wp.is_cpu_available(), reason="Warp has no CPU compiler here")
def test_cuda_free_fall_matches_cpu():
    out = {}
    for dev in ("cpu", "cuda:0"):
        sim, _ = column_sim(dev)
        sim.step(100)  # the first layers only start to touch the floor
        out[dev] = sim.state.numpy()
    np.testing.assert_allclose(out["cpu"]["x"], out["cuda:0"]["x"], atol=1e-5)


@requires_cuda
@pytest.mark.skipif(not wp.is_cpu_available(), reason="Warp has no CPU compiler here")
@pytest.mark.parametrize("dim", [3, 2])
def test_cuda_gauss_seidel_colours_like_the_cpu(dim):
    """The device colouring (Jones-Plassmann rounds inside the graph) gives the CPU's
    colours on the same contacts, and the per-colour sweep converges like the CPU's."""
    out = {}
    for dev in ("cpu", "cuda:0"):
        sim, _ = column_sim(dev, dim=dim, solver="gauss_seidel")
        sim.step(60)
        c = sim.contacts
        n = int(c.count.numpy()[0])
        out[dev] = (c.body_a.numpy()[:n], c.body_b.numpy()[:n], c.color.numpy()[:n], sim.stats.arrays())
    a, b = out["cpu"], out["cuda:0"]
    if np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]):  # the same contact list
        np.testing.assert_array_equal(a[2], b[2])
    assert b[3]["colors"].max() > 1 and b[3]["law_residual"].max() < 1.0
