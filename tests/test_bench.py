"""Issue 6 on the CPU: fixed sweep counts, atomic accumulation, thread order, the packed
column and the benchmark tool itself (numbers sane, not timed)."""

import numpy as np
import pytest

import grainwarp as gw
from grainwarp import bench, shapes2d
from grainwarp.scenes import packed_column


def test_tol_zero_runs_exactly_max_iter_sweeps():
    b, walls, _ = packed_column(120, width_rods=4, length_rods=5)
    sim = gw.Simulation(b.finalize("cpu"), dt=2e-4, solver=gw.SolverSettings(tol=0.0, max_iter=7))
    sim.step(20)
    assert np.all(sim.stats.iterations == 7)
    with pytest.raises(ValueError, match="tol must be >= 0"):
        gw.Simulation(b.finalize("cpu"), dt=2e-4, solver=gw.SolverSettings(tol=-1.0))


def test_packed_column_is_contact_ready_and_overlap_free():
    b, walls, geo = packed_column(400, width_rods=4, length_rods=5)
    model = b.finalize("cpu")  # with the overlap check
    assert model.n_bodies == 400 and model.n_spheres == 2000 and geo["layers"] == 20
    sim = gw.Simulation(model, dt=2e-4)
    c = sim.detect()
    grain = c["body_b"] >= 0
    # every rod touches its lattice neighbours across and above: 5 sphere pairs each
    assert grain.sum() >= 400 * 5
    b2, _, _ = packed_column(400, width_rods=4, length_rods=5, shuffle=True)
    m2 = b2.finalize("cpu")
    assert not np.array_equal(m2.x0, model.x0)
    np.testing.assert_array_equal(np.sort(m2.x0, axis=0), np.sort(model.x0, axis=0))


def test_detection_thread_order_does_not_change_the_contacts():
    b, _, _ = packed_column(200, width_rods=4, length_rods=5, shuffle=True)
    sim = gw.Simulation(b.finalize("cpu"), dt=2e-4)
    a = sim.detect()
    sim.settings.cell_order = 0
    s = sim.detect()
    for k in ("sphere_a", "partner", "normal", "gap"):
        np.testing.assert_array_equal(a[k], s[k])


def test_atomic_accumulation_solves_the_same_problem():
    out = {}
    for acc in ("gather", "atomic"):
        b, walls, _ = packed_column(200, width_rods=4, length_rods=5)
        sim = gw.Simulation(b.finalize("cpu"), dt=2e-4, solver=gw.SolverSettings(tol=1e-6, max_iter=300, accumulate=acc))
        sim.step(30)
        out[acc] = sim.state.numpy()
    # same Jacobi iterate up to float summation order: the states agree closely
    np.testing.assert_allclose(out["gather"]["v"], out["atomic"]["v"], atol=2e-4)
    b2 = gw.ModelBuilder(dim=2)
    t = b2.add_shape(shapes2d.disk(0.01), 1.0)
    b2.add_grain(t, pos=(0.0, 0.05))
    with pytest.raises(ValueError, match="accumulate"):
        gw.Simulation(b2.finalize("cpu"), dt=1e-3, solver=gw.SolverSettings(accumulate="scatter"))


def test_bench_tool_reports_consistent_numbers(tmp_path):
    res = bench.main("cpu", sizes=(200,), sweeps=5, steps=2, reps=1, out=str(tmp_path / "b.json"))
    r = res["sizes"][0]
    assert res["copy_bandwidth"] > 0 and r["contacts"] > 0
    assert r["settled"]["iterations_mean"] == 5
    for name, s in r["stages"].items():
        assert s["seconds"] > 0
        if "bytes" in s:
            S, N, C = r["n_spheres"], r["n_grains"], r["contacts"]
            assert s["bytes"] == bench.STAGE_BYTES[name](S, N, C) > 0
    assert (tmp_path / "b.json").exists()
