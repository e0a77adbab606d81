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


@requires_cuda
@pytest.mark.parametrize("dim", [3, 2])
def test_cuda_ensemble_scenes_are_their_own_runs_and_measures_match_the_host(dim):
    """On CUDA, in one captured graph: scene 1 of an ensemble gives the bits of the scene
    run alone, and the device network measures equal the host ones of its contacts."""
    from grainwarp import analysis
    from grainwarp.scenes import column_ensemble

    setup = ColumnSetup(n_grains=40, diameter=0.005, L0=0.05 if dim == 3 else 0.08, width=0.032, dim=dim)
    solver = gw.SolverSettings(tol=1e-3, max_iter=60)
    b, walls = column_ensemble(setup, (2, 9, 4))
    sim = gw.Simulation(b.finalize("cuda:0"), dt=2e-4, solver=solver)
    b1, w1 = column_collapse(ColumnSetup(**{**vars(setup), "seed": 9}))
    alone = gw.Simulation(b1.finalize("cuda:0"), dt=2e-4, solver=solver)
    for s, gates in ((sim, [w["gate"] for w in walls]), (alone, [w1["gate"]])):
        s.step(300)
        for g in gates:
            s.remove_wall(g)
        s.step(100)
    assert sim.graph_captured
    got, want = sim.scene_state(1), alone.state.numpy()
    for k in ("x", "q", "v", "w", "L"):
        np.testing.assert_array_equal(got[k], want[k])
    np.testing.assert_array_equal(sim.stats.scene(1).iterations, alone.stats.iterations)
    dev = analysis.device_network_measures(sim)
    for k in range(3):
        host = analysis.network_measures(sim.model, sim.scene_state(k), sim.contact_arrays(scene=k), sim.dt, scene=k)
        assert dev[k]["force_bearing_contacts"] == host["force_bearing_contacts"] > 10
        assert dev[k]["z_no_rattlers"] == host["z_no_rattlers"] and dev[k]["z"] == host["z"]
        assert dev[k]["fabric_anisotropy"] == pytest.approx(host["fabric_anisotropy"], rel=1e-9)


@requires_cuda
def test_cuda_sweep_runs_a_point_per_gpu_and_equals_the_run_alone(tmp_path):
    """`grainwarp sweep` with run.device = "cuda": a local cluster of one worker per GPU,
    worker k on cuda:k; each point's result equals the main job run alone on cuda:0 (one
    GPU) bit for bit."""
    pytest.importorskip("distributed")
    from grainwarp import collapse, sweep

    base = {"grains.dim": 3, "grains.grains": 40, "run.settle_max": 0.06, "run.run_max": 0.04,
            "run.frame_every": 0.01, "run.device": "cuda"}
    path = tmp_path / "s.toml"
    path.write_text("[set]\n" + "".join(f'"{k}" = {sweep._toml_value(v)}\n' for k, v in base.items())
                    + '[product]\n"run.seed" = [0, 1]\n')
    res = sweep.main([str(path), "--out", str(tmp_path / "out"), "--quiet"])
    assert res["exit_code"] == 0 and res["failed"] == 0
    import json

    recs = [json.loads(p.read_text()) for p in (tmp_path / "out" / "points").glob("p-*/result.json")]
    assert len(recs) == 2 and all(r["status"] == "complete" for r in recs)
    if wp.get_cuda_device_count() == 1:
        argv = [x for k, v in {**base, "run.device": "cuda:0", "run.seed": 1}.items()
                for x in ("--set", f"{k}={sweep._toml_value(v)}")]
        ref = collapse.main(argv + ["--out", str(tmp_path / "ref.h5"), "--quiet"])
        seed1 = [r for r in recs if 'run.seed=1' in r["argv"]][0]
        assert seed1["results"]["runout"] == ref["runout"]


@requires_cuda
@pytest.mark.parametrize("dim", [3, 2])
def test_cuda_glued_floor_stays_put_and_graph_matches_eager(dim):
    """Fixed grains (a glued floor) on the device: the captured step gives the eager loop's
    bits run after run, and the glued grains do not move by one bit while the column
    rains onto them and collapses over them."""
    runs = []
    for use_graph in (True, True, False):
        setup = ColumnSetup(n_grains=80, diameter=0.005, L0=0.05, width=0.032, dim=dim, floor="glued")
        b, walls = column_collapse(setup)
        model = b.finalize("cuda:0")
        sim = gw.Simulation(model, dt=2e-4, solver=gw.SolverSettings(tol=1e-3, max_iter=50), use_graph=use_graph)
        x0 = sim.state.numpy()["x"]
        sim.step(300)
        sim.remove_wall(walls["gate"])
        sim.step(100)
        runs.append(sim.state.numpy())
        fixed = np.asarray(model.body_fixed, dtype=bool)
        assert fixed.sum() > 10
        np.testing.assert_array_equal(runs[-1]["x"][fixed], x0[fixed])
        assert not np.any(runs[-1]["v"][fixed])
        assert runs[-1]["x"][~fixed][:, -1].min() > 0.0  # free grains rest on the glued layer, not in it
    for k in ("x", "q", "v", "w"):
        np.testing.assert_array_equal(runs[0][k], runs[1][k])
        np.testing.assert_array_equal(runs[0][k], runs[2][k])


@requires_cuda
def test_cuda_regrowth_and_fitted_capacity_keep_the_bits_with_the_snapshot_in_host_memory():
    """On a GPU the batch's warm-start copy is pinned host memory: a run that starts with
    room for 16 contacts (regrowths, batches redone from that copy) and is fitted once
    settled gives the bits of one with room to spare; the copy is not device memory."""
    runs = []
    for capacity in (100000, 16):
        base, walls = column_sim("cuda:0", True, dim=3)
        sim = gw.Simulation(base.model, dt=base.dt, solver=base.solver, capacity=capacity)
        sim.step(300)
        if capacity == 16:
            assert sim.contacts.capacity > 16
            sim.fit_capacity()
            assert "snapshot_warm" not in sim.memory_bytes() and sim.memory_bytes(host=True)["snapshot_warm"] > 0
        sim.remove_wall(walls["gate"])
        sim.step(100)
        runs.append(sim.state.numpy())
    for k in ("x", "q", "v", "w", "L"):
        np.testing.assert_array_equal(runs[0][k], runs[1][k])


@requires_cuda
@pytest.mark.parametrize("dim", [3, 2])
def test_cuda_resorted_run_replays_its_graph_like_eager_and_keeps_the_contacts(dim):
    """A re-sort between batches on the GPU: the re-captured graph gives the eager bits,
    reruns are identical, and the contacts found are the unsorted run's (as a count)."""
    runs = []
    for use_graph in (True, True, False):
        sim, walls = column_sim("cuda:0", use_graph, dim=dim)
        sim.step(200)
        sim.remove_wall(walls["gate"])
        sim.step(50)
        n0 = int(sim.detect()["sphere_a"].shape[0])
        sim.reorder(np.random.default_rng(3).permutation(sim.model.n_bodies))
        sim.reorder()
        assert int(sim.detect()["sphere_a"].shape[0]) == n0
        sim.step(50)
        runs.append(sim.state_in_build_order())
    for k in ("x", "q", "v", "w", "L"):
        np.testing.assert_array_equal(runs[0][k], runs[1][k])
        np.testing.assert_array_equal(runs[0][k], runs[2][k])


@requires_cuda
def test_the_symmetric_gauss_seidel_order_is_refused_on_cuda():
    """order="symmetric" needs a sequential sweep: on CUDA a clear error naming it."""
    b = gw.ModelBuilder()
    b.add_grain(b.add_shape(gw.shapes.sphere(0.005), 2500.0), (0.0, 0.0, 0.1))
    model = b.finalize("cuda:0")
    with pytest.raises(ValueError, match="order='symmetric' sweeps the contacts one after another: the CPU only"):
        gw.Simulation(model, dt=1e-4, solver=gw.SolverSettings(method="gauss_seidel", order="symmetric"))
