"""Every study runs end to end at a small size and returns figures that make sense."""

import json
import math
import os

import numpy as np
import pytest

from grainwarp import bench, studies

DATA = os.path.join(os.path.dirname(__file__), "data", "fclib")


@pytest.fixture(scope="module")
def bench_json(tmp_path_factory):
    path = tmp_path_factory.mktemp("bench") / "b.json"
    bench.main("cpu", sizes=(200,), sweeps=2, steps=1, reps=1, out=str(path))
    return str(path)


def finite(x):
    return isinstance(x, (int, float)) and math.isfinite(x)


def test_every_study_module_is_listed_and_has_main():
    here = os.path.dirname(studies.__file__)
    modules = sorted(f[:-3] for f in os.listdir(here) if f.endswith(".py") and f != "__init__.py")
    assert modules == sorted(studies.STUDIES)
    for name in studies.STUDIES:
        assert callable(studies.load(name).main)
    with pytest.raises(ValueError, match="the studies are"):
        studies.load("nope")


def test_bench_memory_per_stage_adds_up_to_the_run(bench_json):
    """The bench's memory per stage covers every array once: it sums to the run's total,
    with no array left unassigned, and the contact-sized stages hold most of it."""
    r = json.load(open(bench_json))["sizes"][0]
    by = r["memory_by_stage"]
    assert sum(by.values()) == r["allocated_bytes"] and "other" not in by
    assert {"detection", "assembly", "sweep", "warm_start", "grid_build", "scene"} <= set(by)
    assert by["assembly"] + by["sweep"] + by["detection"] + by["warm_start"] > 0.7 * r["allocated_bytes"]


def test_bench_sums_a_step_from_every_stage_it_runs(bench_json):
    """The step from its stages counts each stage once, the sweeps' iterations and
    convergence checks, and the rest of the step (statistics, warm start), each timed."""
    r = json.load(open(bench_json))["sizes"][0]
    st, k = r["stages"], r["sweeps_per_step"]
    parts = ["positions", "grid_build", "detection", "free_velocities", "assembly", "integrate", "step_rest"]
    assert all(st[p]["seconds"] > 0 for p in parts + ["check_convergence", "iteration_gather"])
    expect = sum(st[p]["seconds"] for p in parts) + k * (st["iteration_gather"]["seconds"] + st["check_convergence"]["seconds"])
    assert r["step_from_stages_seconds"] == pytest.approx(expect, rel=1e-12)
    assert r["whole_over_stages"] == pytest.approx(1.0 / (r["settled"]["steps_per_second"] * expect), rel=1e-12)


@pytest.mark.parametrize("n", [10**6, 10**7, 2 * 10**7, 36 * 10**6, 10**8])
def test_bench_column_stays_where_float32_resolves_its_gaps(n):
    """Above 10^7 rods the bench widens its layers, so the column's top stays where float32
    positions are at most 0.1 % of a sphere radius apart (the guards' rule); at and below
    10^7 it is the 50 x 40-rod layer of every earlier figure."""
    from grainwarp.guards import RunChecks
    from grainwarp.scenes import packed_column_positions

    w = bench.bench_width_rods(n)
    assert (w == 40) if n <= 10**7 else (w > 40)
    d, gap, per_layer = 0.005, 0.02, 50 * w
    top = -(-n // per_layer) * (1 + gap) * d  # the lattice's layers times the pitch
    assert np.spacing(np.float32(top)) <= RunChecks.EXTENT_WARN * 0.5 * d
    pos, iz = packed_column_positions(per_layer * 2 + 3, width_rods=w)  # the same lattice, three layers
    assert iz.max() == 2 and np.isclose(pos[:, 2].max(), 2.5 * (1 + gap) * d)


def test_bench_compare(bench_json):
    out = studies.run("bench_compare", [bench_json, bench_json, "--markdown"])
    assert out["rows"] and all(r["ratio"] == 1.0 for r in out["rows"])
    assert {"sweep (us)", "settled steps/s"} <= {r["quantity"] for r in out["rows"]}


def test_bench_plot(bench_json, tmp_path):
    png = tmp_path / "b.png"
    studies.run("bench_plot", [bench_json, str(png), "--markdown"])
    assert png.stat().st_size > 1000


def test_bench_plot_series_join_one_cards_calls(tmp_path):
    """Bench JSONs of one card and date are one series (a size per call at the large sizes),
    sorted by rods, a size run twice keeping its later run; another card is its own series."""
    from grainwarp.studies.bench_plot import series

    def write(name, card, sizes):
        p = tmp_path / name
        rows = [dict(n_grains=n, shuffled=False, tag=tag) for n, tag in sizes] + [dict(n_grains=5, shuffled=True, tag="x")]
        p.write_text(json.dumps(dict(date="2026-12-25", name=card, copy_bandwidth=bw, sizes=rows)))
        return str(p)

    bw = 3e12
    a = write("a.json", "H100", [(10, "a"), (1000, "a")])
    b = write("b.json", "H100", [(100, "b"), (10, "b")])
    bw = 4e12
    c = write("c.json", "H200", [(100, "c")])
    got = series([a, c, b])
    assert [(g[1], g[2], [(r["n_grains"], r["tag"]) for r in g[3]]) for g in got] == [
        ("H100", [3e12, 3e12], [(10, "b"), (100, "b"), (1000, "a")]), ("H200", [4e12], [(100, "c")])]


def test_column_solvers(tmp_path):
    out = studies.run("column_solvers", ["--grains", "24", "--settle-max", "0.02", "--tol", "1e-3", "--max-iter", "30",
                                         "--gs-max-iter", "30", "--out", str(tmp_path / "cs")])
    assert out["contacts"] > 0 and len(out["rows"]) == 8
    assert all(finite(r["error"]) for r in out["rows"])
    assert (tmp_path / "cs.json").exists() and (tmp_path / "cs.png").exists()


def test_dim_compare(tmp_path):
    out = studies.run("dim_compare", ["--grains", "16", "--settle-max", "0.01", "--run-max", "0.01",
                                      "--out", str(tmp_path / "dc.json")])
    assert out["steps_per_second_ratio_2d_over_3d"] > 0
    assert set(out["runs"]) == {"2d", "3d"} and all(r["steps"] > 0 for r in out["runs"].values())
    assert json.load(open(tmp_path / "dc.json"))["device"] == "cpu"


def test_ensemble(tmp_path):
    """Three 2D columns settle, collapse and stop; scene 1 run alone gives the same bits."""
    out = studies.run("ensemble", ["--dim", "2", "--replicas", "3", "--grains", "20", "--settle-max", "0.06",
                                   "--run-max", "0.04", "--chunk", "0.02", "--check-alone", "1", "--quiet",
                                   "--out", str(tmp_path / "e.json")])
    assert out["replicas"] == 3 and len(out["scenes"]) == 3
    assert out["runout"]["n"] == 3 and finite(out["runout"]["std"]) and out["runout"]["std"] > 0
    assert out["check_alone"] == [dict(scene=1, bit_identical=True, runout_alone=out["scenes"][1]["runout"],
                                       runout=out["scenes"][1]["runout"])]
    assert json.load(open(tmp_path / "e.json"))["grains"] == 60


def test_ensemble_throughput(tmp_path):
    out = studies.run("ensemble_throughput", ["--replicas", "1,3", "--grains", "20", "--steps", "5", "--warmup", "5",
                                              "--out", str(tmp_path / "t.json")])
    one, three = out["rows"]
    assert one["ratio_to_one"] == 1.0 and three["grains"] == 3 * one["grains"] and three["ratio_to_one"] > 0


def test_fclib_bench(tmp_path):
    out = studies.run("fclib_bench", [os.path.join(DATA, "Rover4396.dat"), "--max-iter", "200",
                                      "--out", str(tmp_path / "f")])
    rows = out["rows"]
    assert len(rows) == 5 and all(r["contacts"] == 2 for r in rows)
    gs = next(r for r in rows if r["method"] == "Gauss-Seidel")
    assert gs["reached"] and gs["error"] <= 1e-6
    assert (tmp_path / "f.md").exists()


def test_grid_cells():
    out = studies.run("grid_cells", ["--grains", "30", "--repeats", "2", "--settle-3d", "400", "--settle-2d", "400"])
    for d in ("2d", "3d"):
        assert out[d]["contacts"] > 0 and out[d]["speedup"] > 0


def test_jacobi_variants():
    out = studies.run("jacobi_variants", ["--grains", "20", "--steps", "20", "--plain", "0.5"])
    ms = out["mass-split, omega 1.0"]
    assert set(ms) >= {"rain", "settled", "cold"} and ms["rain"]["sweeps_per_step"] >= 1


def test_local_solvers():
    out = studies.run("local_solvers", ["--n", "200"])
    for fam in out.values():
        assert abs(sum(fam["path_percent"]) - 100.0) < 1e-6
        assert fam["worst_error"] < 1e-3


def test_million_on_the_cpu(tmp_path):
    out = studies.run("million", ["--device", "cpu", "--grains", "2000", "--steps", "3", "--chunk", "1",
                                  "--sweeps", "3", "--out", str(tmp_path)])
    assert out["steps"] == 3 and out["steps_per_second"] > 0 and out["allocated_bytes"] > 0
    assert (tmp_path / "million.png").exists()


def test_profile_stages():
    out = studies.run("profile_stages", ["--grains", "20", "--settle", "5", "--steps", "5"])
    assert "contact_sweep" in out["share"] and 0 < sum(out["share"].values()) <= 1.0 + 1e-9


def test_shape_cost(tmp_path):
    out = studies.run("shape_cost", ["--grains", "16", "--only", "spheres,rod 3", "--settle-max", "0.01",
                                     "--run-max", "0.01", "--out", str(tmp_path / "sc.json")])
    assert set(out) == {"spheres", "rod 3"}
    assert out["spheres"]["cost_vs_spheres"] == 1.0 and out["rod 3"]["spheres_per_grain"] == 3


def test_shape_fit(tmp_path):
    out = studies.run("shape_fit", ["--samples", "2000", "--samples-2d", "4000", "--set", "2", "--counts", "1,3", "--family-counts", "2,5",
                                    "--set-counts", "3", "--surface", "2000", "--out", str(tmp_path)])
    for fam in ("rod", "rod_2d", "spheroid", "ellipse_2d"):  # more spheres, closer to the exact solid
        rows = [r for r in out["families"] if r["family"] == fam]
        assert abs(rows[-1]["volume_error"]) < abs(rows[0]["volume_error"]), fam
        assert rows[-1]["surface_mean"] < rows[0]["surface_mean"], fam
    rod5 = [r for r in out["families"] if r["family"] == "rod" and r["n_spheres"] == 5][0]
    assert rod5["volume_error"] == pytest.approx(-1 / 16, abs=2e-3)  # analytic: 0.625 pi against the capsule's 2 pi / 3
    by_target = {}
    for r in out["fits"]:  # every greedy fit is inscribed (volume below the target's) and improves with count
        assert r["volume_error"] < 0
        by_target.setdefault(r["family"], []).append(r)
    for fam, rows in by_target.items():
        assert rows[-1]["volume_error"] > rows[0]["volume_error"], fam
    assert (tmp_path / "shape_fit.png").exists()


def test_failure_map(tmp_path):
    out = studies.run("failure_map", ["--grains", "20", "--dt-factors", "1,10", "--mu", "0.5", "--time", "0.03",
                                      "--methods", "jacobi", "--out", str(tmp_path / "fm")])
    cells = out["cells"]
    assert len(cells) == 2 and all(c["status"] in studies.load("failure_map").CLASSES for c in cells)
    small, large = sorted(cells, key=lambda c: c["dt"])
    assert large["max_overlap_over_d"] > small["max_overlap_over_d"]  # a 10x step sinks grains deeper
    for c in cells:  # the engine's own warning agrees with the map
        assert c["overlap_warned"] == (c["max_overlap_over_d"] > 0.01)
    assert (tmp_path / "fm.png").exists()


def test_an_interrupted_study_resumes_where_it_stopped(tmp_path, monkeypatch):
    """failure_map saves each finished cell; after an interruption in the third cell,
    --resume runs only the cells left and gives the uninterrupted study's cells."""
    fm = studies.load("failure_map")
    args = ["--grains", "12", "--dt-factors", "1,4", "--mu", "0,0.5", "--time", "0.01", "--methods", "jacobi"]
    ref = studies.run("failure_map", args + ["--out", str(tmp_path / "ref")])["cells"]
    real, calls = fm.run_cell, []

    def interrupted(*a, **k):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(fm, "run_cell", interrupted)
    out = str(tmp_path / "run")
    with pytest.raises(KeyboardInterrupt):
        studies.run("failure_map", args + ["--out", out])
    assert os.path.exists(out + ".journal.json") and not os.path.exists(out + ".json")
    with pytest.raises(ValueError, match="--grains is 13 here but 12"):
        studies.run("failure_map", ["--grains", "13"] + args[2:] + ["--out", out, "--resume"])
    calls.clear()
    res = studies.run("failure_map", args + ["--out", out, "--resume"])["cells"]
    assert len(calls) == 2  # the two cells left
    keys = ("status", "max_overlap_over_d", "energy_rise_over_pe", "unconverged_fraction", "dt", "mu")
    assert [{k: c[k] for k in keys} for c in res] == [{k: c[k] for k in keys} for c in ref]
    assert not os.path.exists(out + ".journal.json")


def test_failure_cases(tmp_path):
    """Painleve: the tilted rod's contact is ill-posed at mu 2 and the engine said so; the
    mass-ratio tower comes out right at ratio 1 and 100 with Gauss-Seidel."""
    fc = studies.load("failure_cases")
    out = studies.run("failure_cases", ["--cases", "painleve", "--values", "0.5,2", "--methods", "jacobi",
                                        "--out", str(tmp_path / "fc")])
    calm, steep = sorted(out["cells"], key=lambda c: c["value"])
    assert calm["status"] == "converged" and calm["ill_posed_steps"] == 0
    assert steep["status"] == "ill-posed" and "ill-posed" in steep["warned"]
    assert (tmp_path / "fc.png").exists()
    out = studies.run("failure_cases", ["--cases", "mass_ratio", "--values", "1,100", "--methods", "gauss_seidel"])
    assert all(c["status"] in fc.CLASSES and c["impulse_error"] < 1e-2 for c in out["cells"]), out["cells"]


def test_migflow_compare_settings_are_parsed():
    """METHOD:TOL[:ORDER][:rFRACTION][:cCAP]: the order, the overlap recovery and the cap in
    any order after the tolerance; the defaults colour order, no recovery, 200 sweeps."""
    from grainwarp.studies.migflow_compare import parse_setting

    s, rec = parse_setting("gauss_seidel:5e-1:symmetric:r1:c1000")
    assert (s.method, s.tol, s.order, s.max_iter, s.stop, rec) == ("gauss_seidel", 0.5, "symmetric", 1000, "law", 1.0)
    s, rec = parse_setting("nesterov:1e-2")
    assert (s.method, s.tol, s.order, s.max_iter, rec) == ("nesterov", 1e-2, "color", 200, 0.0)
    s, rec = parse_setting("gauss_seidel:1e-3:c50:color:r0.2")
    assert (s.order, s.max_iter, rec) == ("color", 50, 0.2)


def test_migflow_compare():
    """Against MigFlow (skipped without it): a 10-disk tower, both codes' worst impulse
    error and time per step reported; grainwarp's error at its default law tolerance, at the
    end and along the transient (against (mass above) g dt, and for grainwarp against the float64
    solution of each step's own problem)."""
    pytest.importorskip("migflow")
    out = studies.run("migflow_compare", ["--scenes", "tower", "--dims", "2", "--tower", "10",
                                          "--gw", "gauss_seidel:1e-3", "--mf", "1e-4"])
    rows = out["tower2d"]
    assert [r["code"] for r in rows] == ["grainwarp", "MigFlow"]
    assert rows[0]["error"] < 1e-3 and all(r["settled_ms"] > 0 for r in rows)
    for r in rows:
        assert 0 <= r["transient_error_mean"] <= r["transient_error_max"], r
    assert rows[0]["transient_error_mean"] < 1e-2, rows[0]
    # grainwarp's steps against the float64 solution of their own problems: closer than
    # to (mass above) g dt, whose distance from those solutions is reported too
    g = rows[0]
    assert 0 <= g["transient_solver_error_mean"] <= g["transient_solver_error_max"] < 1e-2, g
    assert 0 < g["transient_reference_error_mean"] <= g["transient_reference_error_max"], g
    assert "transient_solver_error_mean" not in rows[1]


def test_migflow_compare_column_switches_setting_after_the_rain():
    """A+B on the lattice column: A's rain, bit for bit, then B's settled phase (a fork of
    the same state); A+B with the tower scene is refused before anything runs."""
    pytest.importorskip("migflow")
    a, b = "gauss_seidel:5e-1:symmetric:r1:c1000", "gauss_seidel:1e-1:symmetric"
    out = studies.run("migflow_compare", ["--scenes", "column", "--dims", "2", "--column", "80",
                                          "--gw", f"{a},{a}+{b}", "--mf", "1e-4"])
    rows = out["column2d"]
    assert [r["setting"] for r in rows[:2]] == [a, f"{a}+{b}"]
    assert rows[1]["rain_overlap"] == rows[0]["rain_overlap"] > 0
    assert rows[1]["sweeps_rain"] == rows[0]["sweeps_rain"] >= 1 and rows[1]["sweeps_settled"] >= 1
    assert rows[0]["sweeps_rain"] <= rows[0]["sweeps_rain_max"] <= 1000
    assert "sweeps_rain" not in rows[2]  # MigFlow's
    assert rows[1]["error"] != rows[0]["error"]  # the settled phase ran with B
    with pytest.raises(SystemExit):
        studies.run("migflow_compare", ["--scenes", "tower", "--gw", f"{a}+{b}", "--mf", "1e-4"])


def test_sweeps_to_error():
    """The error of one tower step falls with the sweeps for every method, and the sweeps
    to a target are read off the curve."""
    st = studies.load("sweeps_to_error")
    assert st.sweeps_to(1e-4, [1, 10, 100], [1e-2, 1e-3, 1e-5]) == pytest.approx(10 + 0.5 * 90)
    assert st.sweeps_to(1e-6, [1, 10], [1e-2, 1e-3]) == float("inf")
    out = studies.run("sweeps_to_error", ["--scenes", "tower", "--tower", "10", "--sweeps", "1,5,50",
                                          "--methods", "jacobi,gauss_seidel"])
    for r in out["tower"].values():
        assert r["errors"][-1] < r["errors"][0] and r["us_per_sweep"] > 0


def test_rotation():
    out = studies.run("rotation", ["--dts", "1e-3", "--time", "0.3", "--spin", "20"])
    r = out["rows"][0]
    assert r["L_error"] < 1e-6 and r["E_error"] < 1e-5
    assert len(r["flips"]) == len(r["flips_ref"])


def test_speed_accuracy(tmp_path):
    out = studies.run("speed_accuracy", ["--scenes", "tower,pile2d", "--tower", "12", "--grains", "40", "--steps", "4",
                                         "--every", "2", "--settings", "change:1e-4:100,law:1e-3:100:nesterov",
                                         "--out", str(tmp_path / "sa")])
    res = out["results"]
    assert set(res) == {"tower", "pile2d"}
    for scene in res.values():
        assert set(scene["_sweep_us"]) == {"change/jacobi", "law/nesterov"}
        for name in ("change:1e-4:100", "law:1e-3:100:nesterov"):
            r = scene[name]
            assert len(r["errors"]) == 2 and np.all(np.isfinite(r["errors"])) and r["ms_per_step"] > 0
    assert (tmp_path / "sa.png").exists() and (tmp_path / "sa.json").exists()


def test_towers():
    out = studies.run("towers", ["--sizes", "10", "--steps", "300", "--settings", "change:1e-4,law:1e-3"])
    rows = {(r["dim"], r["stop"]): r for r in out["rows"]}
    assert len(rows) == 4
    for dim in (3, 2):
        assert rows[(dim, "law")]["law_residual"] <= 1e-3 * (1 + 1e-6)
        assert rows[(dim, "law")]["error"] < 1e-2 and rows[(dim, "change")]["error"] < 0.2


def test_union_accuracy():
    out = studies.run("union_accuracy", ["--mc", "1000000", "--fit-samples", "3000"])
    assert abs(out["row_error_turn_True"]) < 1e-3
    mc_err = abs(out["clump_volume"] - out["monte_carlo_volume"])
    assert mc_err < 5 * out["monte_carlo_stderr"] + 1e-4 * out["monte_carlo_volume"]
    assert np.isfinite(out["seconds_100"])


# ---------------------------------------------------------------------- grainwarp bench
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
    assert set(bench.STAGES) <= set(r["stages"])
    assert (tmp_path / "b.json").exists()


def test_study_command_line_lists_and_runs(capsys):
    from grainwarp.cli import main as cli

    assert cli(["study"]) == 0
    listing = capsys.readouterr().out
    assert all(name in listing for name in studies.STUDIES)
    assert cli(["study", "local_solvers", "--n", "50"]) == 0
    assert "problems per family" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        cli(["study", "no_such_study"])


def test_million_study_at_the_default_solver_resorts_and_measures_halos(tmp_path):
    """`grainwarp study million` small on the CPU with the default solver, a re-sort every
    10 steps and the halos of 2 and 4 slabs per chunk: every grain owned by one slab, the
    re-sorts timed, the time to an answer reported, the side view written."""
    res = studies.run("million", ["--device", "cpu", "--grains", "600", "--steps", "31", "--chunk", "10",
                                  "--solver", "default", "--reorder-every", "10", "--halo-slabs", "2,4",
                                  "--out", str(tmp_path)])
    assert res["steps"] == 31 and res["solver"] == "default" and res["reorder_seconds"] > 0
    assert finite(res["simulated_per_wall"]) and res["simulated_per_wall"] > 0
    for c in res["chunks"]:
        assert [h["n_slabs"] for h in c["halos"]] == [2, 4]
        for h in c["halos"]:
            assert sum(h["owned"]) == 600 and h["halo_max"] > 0 and h["far_contacts"] == 0
            assert h["bytes_per_sweep_max"] == 24 * h["halo_max"]
        assert c["max_sweeps"] <= 200 and 0.0 <= c["capped"] <= 1.0
    assert os.path.exists(tmp_path / "million.png") and os.path.exists(tmp_path / "million_chunks.json")


def test_million_study_stops_before_a_chunk_would_pass_its_wall_limit(tmp_path):
    """The wall limit counts from the study's start (the scene's build included): past it
    no further chunk starts, the first one always runs, and the results are written."""
    res = studies.run("million", ["--device", "cpu", "--grains", "200", "--steps", "31", "--chunk", "10",
                                  "--wall-limit", "1e-6", "--out", str(tmp_path)])
    assert res["steps"] == 11 and len(res["chunks"]) == 1
    assert json.load(open(tmp_path / "million.json"))["steps"] == 11
