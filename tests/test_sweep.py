"""`grainwarp sweep`: sweep files, their points, the checks before anything runs, the
local and an existing Dask cluster, failed points recorded without stopping the others,
resuming a killed sweep (finished points skipped, a cut point resumed from its own
checkpoint), and each point equal to the main job run alone, bit for bit."""

import json
import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from grainwarp import collapse, sweep
from grainwarp.checks import InputError
from grainwarp.cli import main as cli

pytest.importorskip("distributed")

# a small planar column: seconds per point
BASE = {"grains.dim": 2, "grains.grains": 16, "column.L0": 0.03, "run.settle_max": 0.06, "run.run_max": 0.04,
        "run.frame_every": 0.01}


def write_sweep(path, set_=None, product=None, table=None, plot=None, extra=""):
    def table_text(name, d):
        if not d:
            return ""
        return f"[{name}]\n" + "".join(f'"{k}" = {json.dumps(v)}\n' for k, v in d.items())

    text = extra + table_text("set", {**BASE, **(set_ or {})}) + table_text("product", product) + \
        table_text("table", table) + table_text("plot", plot)
    with open(path, "w") as f:
        f.write(text)
    return str(path)


def alone(tmp_path, values, name):
    """The main job of one point's keys, run alone in this process."""
    argv = []
    for k, v in {**BASE, **values}.items():
        argv += ["--set", f"{k}={sweep._toml_value(v)}"]
    return collapse.main(argv + ["--out", str(tmp_path / f"{name}.h5"), "--quiet"])


def test_points_are_the_table_rows_times_the_product(tmp_path):
    spec = sweep.load(write_sweep(tmp_path / "s.toml", product={"grains.aspect": [1.0, 2.0], "run.seed": [0, 1, 2]},
                                  table={"materials.mu_wall": [0.3, 0.4], "materials.mu": [0.3, 0.5]}))
    pts = sweep.points(spec)
    assert len(pts) == 2 * 6
    assert pts[0].values == {"materials.mu_wall": 0.3, "materials.mu": 0.3, "grains.aspect": 1.0, "run.seed": 0}
    assert pts[-1].values == {"materials.mu_wall": 0.4, "materials.mu": 0.5, "grains.aspect": 2.0, "run.seed": 2}
    parsed = sweep.check_points(pts)
    assert [p.mu for p in parsed[:6]] == [0.3] * 6 and parsed[7].aspect == 1.0 and parsed[8].seed == 2
    assert parsed[0].grains == 16 and parsed[0].dim == 2
    keys = {sweep.point_key(p.argv) for p in pts}
    assert len(keys) == len(pts)
    # a point's key is its command line: the same point of a longer list keeps its folder
    spec2 = sweep.load(write_sweep(tmp_path / "s2.toml", product={"grains.aspect": [1.0, 2.0, 4.0], "run.seed": [0, 1, 2]},
                                   table={"materials.mu_wall": [0.3, 0.4], "materials.mu": [0.3, 0.5]}))
    assert keys < {sweep.point_key(p.argv) for p in sweep.points(spec2)}
    assert sweep.base_key(spec) == sweep.base_key(spec2)


def test_set_on_the_command_line_overrides_the_files_set_but_not_a_swept_key(tmp_path, capsys):
    path = write_sweep(tmp_path / "s.toml", product={"grains.aspect": [1.0, 2.0]})
    spec = sweep.load(path)
    sweep.apply_sets(spec, ["run.seed=7", "materials.mu=0.25", "run.device=cpu"])
    parsed = sweep.check_points(sweep.points(spec))
    assert [(p.seed, p.mu, p.aspect) for p in parsed] == [(7, 0.25, 1.0), (7, 0.25, 2.0)]
    assert str(parsed[0].device) == "cpu" and parsed[0].grains == BASE["grains.grains"]
    # the points' folders follow their options: another --set, other folders
    plain = {sweep.point_key(p.argv) for p in sweep.points(sweep.load(path))}
    assert plain.isdisjoint(sweep.point_key(p.argv) for p in sweep.points(spec))
    with pytest.raises(InputError, match="grains.aspect is swept by the file"):
        sweep.apply_sets(sweep.load(path), ["grains.aspect=3"])
    assert cli(["sweep", path, "--set", "run.seed", "--dry-run"]) == 2
    assert "write section.key=value" in capsys.readouterr().err
    assert cli(["sweep", path, "--set", "run.sead=3", "--dry-run", "--out", str(tmp_path / "o")]) == 2
    assert "unknown key run.sead" in capsys.readouterr().err


@pytest.mark.parametrize("product,table,set_,plot,extra,message", [
    ({"grains.aspect": [1.0]}, None, None, None, 'outt = "x"\n', "unknown key(s) outt"),
    ({"grains.aspect": []}, None, None, None, "", "grains.aspect must be a non-empty list"),
    ({"grains.aspect": 3.0}, None, None, None, "", "grains.aspect must be a non-empty list"),
    (None, {"materials.mu_wall": [0.3, 0.4], "materials.mu": [0.3]}, None, None, "", "the lists must have one length"),
    ({"output.out": ["a.h5"]}, None, None, None, "", "output.out cannot be set in a sweep"),
    ({"aspect": [1.0]}, None, None, None, "", "must be a scene file's section.key"),
    ({"grains.grains": [10]}, None, None, None, "", "grains.grains is both in [set] and in [product]"),
    ({"grains.aspect": [1.0]}, None, None, {"x": "materials.mu"}, "", "x = 'materials.mu' is not a swept key"),
    ({"grains.aspect": [1.0]}, None, None, {"colour": "red"}, "", "[plot]: unknown key(s) colour"),
])
def test_a_malformed_sweep_file_is_refused_naming_what_is_wrong(tmp_path, product, table, set_, plot, extra, message):
    path = write_sweep(tmp_path / "s.toml", set_=set_, product=product, table=table, plot=plot, extra=extra)
    with pytest.raises(InputError) as e:
        sweep.load(path)
    assert message in str(e.value)


def test_bad_values_and_folders_are_refused_before_anything_runs(tmp_path, capsys):
    # a value out of range in one point: one line naming the point, status 2, nothing written
    out = tmp_path / "out"
    path = write_sweep(tmp_path / "s.toml", product={"grains.aspect": [2.0, 0.5]})
    assert cli(["sweep", path, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "sweep point 1 (grains.aspect=0.5)" in err and "must be in [1, 100], got 0.5" in err
    assert not out.exists()
    # an unknown scene key
    path = write_sweep(tmp_path / "s2.toml", product={"grains.colour": ["red"]})
    assert cli(["sweep", path, "--out", str(out)]) == 2
    assert "unknown key grains.colour" in capsys.readouterr().err
    # a folder holding something else is kept as it is
    out.mkdir()
    (out / "mine.txt").write_text("keep")
    path = write_sweep(tmp_path / "s3.toml", product={"run.seed": [0]})
    assert cli(["sweep", path, "--out", str(out)]) == 2
    assert "holds files that are not a sweep's" in capsys.readouterr().err
    assert (out / "mine.txt").read_text() == "keep" and sorted(os.listdir(out)) == ["mine.txt"]
    # a folder holding another sweep (another [set]) is refused too
    other = tmp_path / "other"
    other.mkdir()
    (other / "sweep.json").write_text(json.dumps({"kind": sweep.KIND, "base": "something else"}))
    assert cli(["sweep", path, "--out", str(other)]) == 2
    assert "holds another sweep's results" in capsys.readouterr().err
    # an unreachable scheduler: refused before the folder is made
    t = time.perf_counter()
    assert cli(["sweep", path, "--out", str(tmp_path / "o3"), "--scheduler", "tcp://127.0.0.1:1"]) == 2
    assert "--scheduler 'tcp://127.0.0.1:1': cannot reach it" in capsys.readouterr().err
    assert not (tmp_path / "o3").exists() and time.perf_counter() - t < 60
    # no file, a missing file, a file that is not TOML
    with pytest.raises(SystemExit) as e:  # the parser's own one-line error
        cli(["sweep"])
    assert e.value.code == 2 and "the sweep file is missing" in capsys.readouterr().err
    assert cli(["sweep", str(tmp_path / "none.toml")]) == 2
    assert "sweep file" in capsys.readouterr().err
    (tmp_path / "bad.toml").write_text("[product\n")
    assert cli(["sweep", str(tmp_path / "bad.toml")]) == 2 and "is not valid TOML" in capsys.readouterr().err
    # --dry-run lists the points and runs nothing
    path = write_sweep(tmp_path / "s4.toml", product={"grains.aspect": [1.0, 2.0]})
    assert cli(["sweep", path, "--out", str(tmp_path / "o4"), "--dry-run"]) == 0
    assert "2 points; nothing run" in capsys.readouterr().out and not (tmp_path / "o4").exists()


def test_a_sweep_on_a_local_cluster_gathers_every_point_and_resumes(tmp_path, capsys):
    """Two worker processes; each point's result equals the main job run alone, bit for
    bit; the tables and chart are written; a second run skips every finished point; a point
    whose result was lost runs again, alone."""
    out = tmp_path / "out"
    path = write_sweep(tmp_path / "s.toml", product={"grains.aspect": [1.0, 2.0], "run.seed": [0, 1]},
                       plot={"x": "grains.aspect"})
    res = sweep.main([path, "--out", str(out), "--workers", "2", "--quiet"])
    assert res["exit_code"] == 0 and res["points"] == 4 and res["failed"] == 0
    with h5py.File(out / "sweep.h5") as f:
        runouts = f["points/runout"][()]
        aspects, seeds = f["points/grains.aspect"][()], f["points/run.seed"][()]
        assert list(f["points/status"].asstr()[()]) == ["complete"] * 4
        s_mean, s_std, s_n = f["summary/runout_mean"][()], f["summary/runout_std"][()], f["summary/runout_n"][()]
    assert list(aspects) == [1.0, 1.0, 2.0, 2.0] and list(seeds) == [0, 1, 0, 1]
    ref = alone(tmp_path, {"grains.aspect": 2.0, "run.seed": 1}, "ref")
    assert runouts[3] == ref["runout"]  # bit for bit: the worker ran the same options on the same device
    assert list(s_n) == [2, 2]
    np.testing.assert_allclose(s_mean, [runouts[:2].mean(), runouts[2:].mean()], rtol=1e-12)
    np.testing.assert_allclose(s_std, [np.std(runouts[:2], ddof=1), np.std(runouts[2:], ddof=1)], rtol=1e-12)
    assert (out / "sweep.png").stat().st_size > 1000 and (out / "sweep.csv").read_text().count("\n") == 5
    assert (out / "sweep_summary.csv").read_text().startswith("grains.aspect,points,failed,runout_mean")
    folders = sorted(os.listdir(out / "points"))
    assert len(folders) == 4
    for d in folders:
        assert {"run.h5", "run.xmf", "result.json", "log.txt"} <= set(os.listdir(out / "points" / d))
    # again: nothing to run, no cluster started
    t = time.perf_counter()
    res = sweep.main([path, "--out", str(out), "--quiet"])
    assert res["exit_code"] == 0 and time.perf_counter() - t < 20
    assert "4 done before, 0 run now" in capsys.readouterr().out
    # one result lost, and the sweep file extended by one seed: only those three points run
    os.remove(out / "points" / folders[0] / "result.json")
    path = write_sweep(tmp_path / "s.toml", product={"grains.aspect": [1.0, 2.0], "run.seed": [0, 1, 2]},
                       plot={"x": "grains.aspect"})
    res = sweep.main([path, "--out", str(out), "--workers", "2", "--quiet"])
    assert res["points"] == 6 and "3 done before, 3 run now" in capsys.readouterr().out
    with h5py.File(out / "sweep.h5") as f:
        assert np.array_equal(f["points/runout"][()][[0, 1, 3, 4]], runouts)  # re-run: the same bits
        assert list(f["summary/runout_n"][()]) == [3, 3]


def test_a_failed_point_is_recorded_and_the_others_finish(tmp_path, monkeypatch, capsys):
    """A point whose run raises is a failed row with its error; the other points complete;
    the exit status says so; --retry-failed runs it again."""
    from distributed import Client, LocalCluster

    def in_process(scheduler, workers, gpu):
        cluster = LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None)
        return Client(cluster), cluster

    real = collapse.main
    state = {"fail": True}

    def flaky(argv):
        if state["fail"] and 'grains.aspect=2.0' in argv:
            raise MemoryError("out of device memory (a test's failure)")
        return real(argv)

    monkeypatch.setattr(sweep, "_client", in_process)
    monkeypatch.setattr(collapse, "main", flaky)
    out = tmp_path / "out"
    path = write_sweep(tmp_path / "s.toml", product={"grains.aspect": [1.0, 2.0]})
    res = sweep.main([path, "--out", str(out), "--quiet"])
    assert res["exit_code"] == 1 and res["failed"] == 1
    text = capsys.readouterr().out
    assert "failed: p-" in text and "MemoryError: out of device memory" in text
    with h5py.File(out / "sweep.h5") as f:
        status = list(f["points/status"].asstr()[()])
        assert status == ["complete", "failed"]
        assert "MemoryError" in f["points/error"].asstr()[1] and np.isnan(f["points/runout"][1])
        assert np.isfinite(f["points/runout"][0]) and list(f["summary/failed"][()]) == [0, 1]
    # without --retry-failed the failure stays recorded; with it the point runs again
    assert sweep.main([path, "--out", str(out), "--quiet"])["exit_code"] == 1
    state["fail"] = False
    res = sweep.main([path, "--out", str(out), "--quiet", "--retry-failed"])
    assert res["exit_code"] == 0
    with h5py.File(out / "sweep.h5") as f:
        assert list(f["points/status"].asstr()[()]) == ["complete", "complete"]


def test_an_existing_cluster_runs_the_points(tmp_path):
    """--scheduler ADDRESS: the points run on that cluster's workers."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        path = write_sweep(tmp_path / "s.toml", product={"run.seed": [3]})
        res = sweep.main([path, "--out", str(tmp_path / "out"), "--scheduler", cluster.scheduler_address, "--quiet"])
    assert res["exit_code"] == 0
    rec = json.loads(next((tmp_path / "out" / "points").glob("p-*/result.json")).read_text())
    assert rec["status"] == "complete" and rec["pid"] != os.getpid()
    assert rec["results"]["runout"] == alone(tmp_path, {"run.seed": 3}, "ref")["runout"]


def test_a_killed_sweep_resumes_its_cut_point_from_the_checkpoint(tmp_path):
    """SIGINT to the sweep while its one point runs: the sweep ends with status 130 and
    says how to go on; the same command then resumes the point from its last checkpoint
    and ends where an uninterrupted run ends, bit for bit."""
    out = tmp_path / "out"
    values = {"run.seed": 4, "run.settle_max": 0.15, "run.run_max": 0.6, "output.checkpoint_every": 2}
    path = write_sweep(tmp_path / "s.toml", set_={k: v for k, v in values.items() if k != "run.seed"},
                       product={"run.seed": [4]})
    cmd = [sys.executable, "-m", "grainwarp.cli", "sweep", path, "--out", str(out), "--workers", "1", "--quiet"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.time() + 240
    ckpt = None
    while time.time() < deadline and p.poll() is None and ckpt is None:
        found = list((out / "points").glob("p-*/run.ckpt.h5")) if (out / "points").exists() else []
        ckpt = found[0] if found else None
        time.sleep(0.05)
    assert p.poll() is None and ckpt is not None, "the sweep ended before it could be interrupted"
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130 and "run the same command again" in err.decode()
    assert not (ckpt.parent / "result.json").exists() and ckpt.exists()
    res = sweep.main([path, "--out", str(out), "--workers", "1", "--quiet"])
    assert res["exit_code"] == 0
    rec = json.loads((ckpt.parent / "result.json").read_text())
    assert rec["resumed"] and "--resume" in rec["argv"]
    ref = alone(tmp_path, values, "ref")
    assert rec["results"]["runout"] == ref["runout"] and rec["results"]["H_inf_over_L0"] == ref["H_inf_over_L0"]


def test_print_example_is_a_valid_sweep_file(tmp_path, capsys):
    assert cli(["sweep", "--print-example"]) == 0
    path = tmp_path / "example.toml"
    path.write_text(capsys.readouterr().out)
    spec = sweep.load(str(path))
    pts = sweep.points(spec)
    assert len(pts) == 6 and len(sweep.check_points(pts)) == 6


def test_the_summary_pools_seeds_and_replicas_and_plots_a_categorical_key(tmp_path):
    """The summary of points differing by seed pools their values with each replica's;
    a failed point counts as failed and adds no value; a key of words (grain shapes) is
    plotted at its place in the list."""
    def point(shape, seed, status="complete", runout=None, replicas=None):
        res = {"status": status, "results": {} if runout is None else {"runout": runout}}
        if replicas is not None:
            res["replicas"] = {"runout": replicas}
        return sweep.Point(values={"grains.shape": shape, "run.seed": seed}, argv=[], key=f"{shape}{seed}", result=res)

    pts = [point("rod", 0, runout=1.0), point("rod", 1, runout=3.0), point("rod", 2, status="failed"),
           point("spheroid", 0, runout=9.0, replicas=[1.0, 2.0, 3.0])]
    cols, data = sweep.summary(pts, ["runout"])
    rod, sph = data
    assert (rod["points"], rod["failed"], rod["runout_n"], rod["runout_mean"]) == (3, 1, 2, 2.0)
    assert rod["runout_std"] == pytest.approx(np.sqrt(2.0)) and rod["runout_sem"] == pytest.approx(1.0)
    assert (sph["runout_n"], sph["runout_mean"], sph["runout_std"]) == (3, 2.0, 1.0)  # the replicas, not the mean
    spec = {"plot": {"y": ["runout"], "log_x": False, "log_y": False}}
    path = sweep.plot(str(tmp_path / "s.png"), spec, pts, cols, data)
    assert os.path.getsize(path) > 1000
