"""The main job (`grainwarp collapse`, 3D and 2D) and its HDF5 output, the run writer's
guarantee, and the tutorials in examples/ (each the README's snippet, each run here)."""

import json
import os
import runpy

import h5py
import numpy as np
import pytest
from conftest import DIMS, add_floor, rod

import grainwarp as gw
from grainwarp import collapse
from grainwarp.cli import main as cli

ROOT = os.path.join(os.path.dirname(__file__), "..")
EXAMPLES = sorted(f for f in os.listdir(os.path.join(ROOT, "examples")) if f.endswith(".py"))


@DIMS
def test_main_job_runs_and_writes_its_results(dim, tmp_path):
    out = str(tmp_path / "col.h5")
    n = 40 if dim == 3 else 24
    args = ["--dim", str(dim), "--grains", str(n), "--settle-max", "0.05" if dim == 3 else "0.3",
            "--run-max", "0.05" if dim == 3 else "0.1", "--frame-every", "0.01", "--out", out, "--quiet"]
    if dim == 2:
        args += ["--L0", "0.05"]
    res = collapse.main(args)
    assert res["H0"] > 0 and np.isfinite(res["runout"]) and res["orientation_n"] == n
    assert res["deposit_at_rest"] or not res["at_rest"]  # at rest as a whole: the deposit is too
    import resource

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # this process's, read after the run's
    assert 0 < res["host_peak_mib"] <= peak and res["device_pool_peak_mib"] == 0.0  # no pool on the CPU
    assert 0 <= res["orientation_a_in_plane_final"] <= 2
    if dim == 2:  # axes in the plane: the tensor's fit is the projected one, nothing out of the plane
        assert res["orientation_a_in_plane_final"] == pytest.approx(res["orientation_a_final"], abs=1e-12)
        assert res["axes_out_of_plane_final"] == 0.0
    else:
        assert 0 < res["axes_out_of_plane_final"] < 1
    assert os.path.getsize(str(tmp_path / "col_series.png")) > 10000  # profiles, L(t), a(t), network
    steps = res["steps"]
    with h5py.File(out) as f:
        assert f["model"].attrs["dim"] == dim
        assert f["frames/x"].shape[1:] == (n, dim) and f["frames/x"].shape[0] == steps // 50 + 1
        assert f["frames/sphere_x"].shape[1:] == (3 * n, 3)
        assert len(f["stats/iterations"]) == steps
        assert f.attrs["grains"] == n and "runout" in f["results"].attrs
        assert f["model/body_fixed"][()].sum() == 0
        assert f["final/q"].shape == ((n, 4) if dim == 3 else (n,))
        assert f["final/w"].shape == ((n, 3) if dim == 3 else (n,))
        if dim == 2:
            assert f["frames/q"].shape[1:] == (n,) and np.all(f["frames/sphere_x"][:, :, 2] == 0)
    if dim == 3:
        assert steps == 500
    assert os.path.getsize(str(tmp_path / "col.png")) > 10000


def test_a_run_with_deep_overlaps_names_the_deepest_in_its_summary(tmp_path, capsys):
    """At ten times the main job's step a small 2D column sinks its disks into each other:
    the results carry the deepest overlap of all steps (`stats_max_overlap`, the largest of
    the per-step record), and the summary line gives it in smallest sphere diameters with
    the count of steps beyond 1 %, as `stats_overlap_steps` counts them."""
    import warnings

    out = str(tmp_path / "deep.h5")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the overlap and cap warnings: asserted elsewhere
        res = collapse.main(["--dim", "2", "--grains", "24", "--L0", "0.05", "--dt", "2e-3", "--settle-max", "0.3",
                             "--run-max", "0.1", "--frame-every", "0.02", "--out", out])
    with h5py.File(out) as f:
        deepest = float(np.max(f["stats/max_overlap"][()]))
        d_min = 2.0 * float(f["model/sphere_radius"][()].min())
    assert res["stats_max_overlap"] == pytest.approx(deepest, rel=1e-6) and deepest > 0.01 * d_min
    text = capsys.readouterr().out
    assert (f"deepest overlap {deepest / d_min:.1%} of the smallest sphere diameter, beyond 1 % in "
            f"{res['stats_overlap_steps']} steps") in text


def test_grainwarp_collapse_command_line(tmp_path, capsys):
    out = str(tmp_path / "c.h5")
    assert cli(["collapse", "--grains", "12", "--settle-max", "0.01", "--settle-only", "--out", out, "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "runout" in text and f"wrote {out}" in text and os.path.exists(out)
    with pytest.raises(SystemExit):
        cli(["collapse", "--help"])


def test_a_failed_run_keeps_the_older_result_and_its_own_frames(tmp_path):
    """An exception inside the writer leaves the older result of the same name as it was
    and the new run's partial file valid up to its last frame."""
    from grainwarp.io import RunWriter, open_run

    b = gw.ModelBuilder()
    t = b.add_shape(gw.shapes.sphere(0.01), 1000.0)
    b.add_grain(t, (0, 0, 0.5))
    model = b.finalize("cpu")
    path = str(tmp_path / "run.h5")
    with RunWriter(path, model, {"a": 1}) as w:
        w.frame(model.state().numpy())
        w.finish(model.state().numpy(), {}, {"x": 1.0})
    size = os.path.getsize(path)
    with pytest.raises(RuntimeError):
        with RunWriter(path, model, {"a": 2}) as w:
            for k in range(3):
                w.frame(model.state().numpy(), step=k)
            raise RuntimeError("interrupted")
    assert os.path.getsize(path) == size
    with h5py.File(path) as f:
        assert f.attrs["a"] == 1 and f.attrs["status"] == "complete"
    with open_run(path + ".partial") as f:
        assert f.attrs["a"] == 2 and f["frames/x"].shape[0] == 3 and list(f["frames/step"]) == [0, 1, 2]
        assert f["progress"][0] == 3


KILL_ARGS = ["--grains", "30", "--settle-max", "0.15", "--run-max", "0.1", "--frame-every", "0.01",
             "--checkpoint-every", "3", "--quiet"]


def run_main_job(out, extra=(), wait_frames=None, sig=None):
    """The main job in a child process; with wait_frames, send it sig once its partial
    file reports that many frames. Returns the exit status."""
    import signal
    import subprocess
    import sys
    import time

    from grainwarp.io import open_run

    cmd = [sys.executable, "-m", "grainwarp.cli", "collapse", *KILL_ARGS, "--out", out, *extra]
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    if wait_frames is not None:
        deadline = time.time() + 240
        while time.time() < deadline and p.poll() is None:
            try:
                with open_run(out + ".partial") as f:
                    if f["progress"][0] >= wait_frames:
                        break
            except (OSError, KeyError):
                pass
            time.sleep(0.05)
        assert p.poll() is None, "the run ended before it could be interrupted"
        p.send_signal(sig or signal.SIGKILL)
    _, err = p.communicate(timeout=300)
    return p.returncode, err.decode()


@pytest.mark.parametrize("how", ["SIGKILL", "SIGTERM"])
def test_a_killed_or_stopped_main_job_resumes_to_the_same_bits(how, tmp_path):
    """After SIGKILL every flushed frame opens and /progress says how far the run got;
    after SIGTERM the partial file is closed cleanly with its summary. Either way the older
    result stays until the resumed run completes, and the resumed run's result equals an
    uninterrupted run's, bit for bit; the partial file's ParaView sidecar goes with it."""
    import signal

    from grainwarp.io import open_run

    ref = str(tmp_path / "ref.h5")
    assert run_main_job(ref)[0] == 0
    out = str(tmp_path / "run.h5")
    with open(out, "wb") as f:
        f.write(b"an older result")
    sig = getattr(signal, how)
    code, err = run_main_job(out, extra=["--overwrite"], wait_frames=8, sig=sig)
    assert code == (-9 if how == "SIGKILL" else 143)
    assert open(out, "rb").read() == b"an older result"
    with open_run(out + ".partial") as f:
        frames, steps, t = f["progress"][()]
        assert frames >= 8 and f["frames/x"].shape[0] >= frames and f["frames/step"][int(frames) - 1] == steps
        assert f.attrs["status"] == ("running" if how == "SIGKILL" else "interrupted")
        assert np.all(np.isfinite(f["frames/x"][: int(frames)]))
    if how == "SIGKILL":  # a clean copy of what the killed run flushed, with its ParaView sidecar
        from grainwarp.cli import main as grainwarp_cli

        assert grainwarp_cli(["recover", out + ".partial"]) == 0
        with h5py.File(str(tmp_path / "run.recovered.h5")) as f:
            assert f["frames/x"].shape[0] == frames and f.attrs["status"] == "recovered"
        assert os.path.exists(str(tmp_path / "run.recovered.xmf"))
    if how == "SIGTERM":
        assert "stopped by SIGTERM" in err and "--resume" in err and "Traceback" not in err
        with h5py.File(out + ".partial") as f:  # closed cleanly: plain h5py opens it
            assert f["results"].attrs["steps"] == steps and f["final/x"].shape == (30, 3)
    code, err = run_main_job(out, extra=["--resume"])
    assert code == 0, err
    assert not os.path.exists(out + ".partial") and not os.path.exists(str(tmp_path / "run.ckpt.h5"))
    assert not os.path.exists(str(tmp_path / "run.partial.xmf"))  # the stopped chunk's sidecar goes with it
    assert os.path.exists(str(tmp_path / "run.xmf"))
    with h5py.File(ref) as a, h5py.File(out) as b:
        for name in ("final/x", "final/q", "final/v", "final/w", "frames/x", "frames/time", "stats/iterations",
                     "stats/law_residual"):
            np.testing.assert_array_equal(a[name][()], b[name][()], err_msg=name)
        assert b.attrs["status"] == "complete" and a["results"].attrs["runout"] == b["results"].attrs["runout"]


def test_a_resorted_main_job_stopped_and_resumed_gives_the_uninterrupted_bits(tmp_path):
    """--reorder-every 2: a run stopped by SIGTERM after a few re-sorts resumes from its
    checkpoint (the renumbered model and the numbering) to the uninterrupted re-sorted
    run's frames and result, bit for bit, in the build numbering."""
    import signal

    extra = ["--reorder-every", "2"]
    ref = str(tmp_path / "ref.h5")
    assert run_main_job(ref, extra=extra)[0] == 0
    out = str(tmp_path / "run.h5")
    code, err = run_main_job(out, extra=extra, wait_frames=9, sig=signal.SIGTERM)
    assert code == 143, err
    code, err = run_main_job(out, extra=[*extra, "--resume"])
    assert code == 0, err
    with h5py.File(ref) as a, h5py.File(out) as b:
        for name in ("final/x", "final/q", "frames/x", "frames/q", "stats/iterations"):
            np.testing.assert_array_equal(a[name][()], b[name][()], err_msg=name)
        z = a["frames/x"][:, :, -1]
        assert np.all(z[1] < z[0])  # every grain of the rain fell between the first frames (same grain, same row)


def test_a_stopped_main_job_resumes_with_a_smaller_time_step(tmp_path):
    """After a stop (a failure, say) the run can go on from its checkpoint with another dt,
    alert gap or solver: said on stderr, the clock and step count go on, the result is
    complete."""
    import signal

    out = str(tmp_path / "run.h5")
    code, _ = run_main_job(out, wait_frames=6, sig=signal.SIGTERM)
    assert code == 143
    with h5py.File(out + ".partial") as f:
        steps_before, t_before = int(f["results"].attrs["steps"]), float(f["results"].attrs["time"])
    code, err = run_main_job(out, extra=["--resume", "--dt", "1e-4", "--alert", "3e-4", "--max-iter", "150"])
    assert code == 0 and "resuming with --dt 0.0001 (was 0.0002), --alert 0.0003 (was None), --max-iter 150 (was 100)" in err
    with h5py.File(out) as f:
        t = f["frames/time"][()]
        assert np.all(np.diff(t) > 0) and f["stats/iterations"].shape[0] > steps_before
        k = int(np.searchsorted(t, t_before + 1e-7))
        np.testing.assert_allclose(np.diff(t[k - 1:]), 0.01, rtol=1e-3)  # frames every 0.01 s at either step
        assert f.attrs["status"] == "complete"


def test_a_failed_main_job_keeps_its_frames_and_can_go_on(tmp_path, capsys, monkeypatch):
    """A step that fails (here: a FloatingPointError in the tenth batch) ends the main job
    with one line, status 1, the partial file closed with its summary and a checkpoint of
    the last good state to resume from."""
    import warp as wp

    real, calls = wp.capture_launch, []

    def failing(*a, **k):  # the 460th graph launch: inside the tenth 50-step batch
        calls.append(1)
        if len(calls) == 460:
            raise FloatingPointError("non-finite velocity (injected)")
        return real(*a, **k)

    monkeypatch.setattr(wp, "capture_launch", failing)
    out = str(tmp_path / "run.h5")
    assert cli(["collapse", *KILL_ARGS, "--out", out]) == 1
    err = capsys.readouterr().err
    assert "failed (non-finite velocity (injected))" in err and "--resume and a smaller --dt" in err
    with h5py.File(out + ".partial") as f:
        assert f.attrs["status"] == "failed" and f["results"].attrs["steps"] == 9 * 50 and f["progress"][0] == 10
    assert os.path.exists(str(tmp_path / "run.ckpt.h5")) and not os.path.exists(out)
    monkeypatch.setattr(wp, "capture_launch", real)
    assert cli(["collapse", *KILL_ARGS, "--out", out, "--resume", "--dt", "1e-4"]) == 0
    with h5py.File(out) as f:
        assert f.attrs["status"] == "complete"


@pytest.fixture(scope="module")
def reference_run(tmp_path_factory):
    """An uninterrupted run with KILL_ARGS (in this process)."""
    out = str(tmp_path_factory.mktemp("ref") / "ref.h5")
    assert cli(["collapse", *KILL_ARGS, "--out", out]) == 0
    return out


@pytest.mark.parametrize("when", ["after_a_chunk", "twice_inside_a_chunk", "twice_inside_a_long_chunk"])
def test_a_signal_at_any_moment_leaves_a_checkpoint_of_a_frame(when, reference_run, tmp_path, capsys,
                                                              monkeypatch):
    """A first SIGTERM that lands after a chunk's steps but before its frame is written
    waits for that frame (the run stops at the next frame boundary); two signals inside a
    chunk stop the run at once (the chunk's batch rolls back to its frame). Either way the
    checkpoint is of a frame's state and the resumed run equals the uninterrupted one, bit
    for bit. A chunk longer than one batch (256 steps) can stop between its batches: then
    no checkpoint is written and the one of an earlier frame is kept."""
    import signal

    import warp as wp

    calls = []
    args = list(KILL_ARGS)
    if when == "after_a_chunk":  # right after a chunk's steps, before its frame is written
        from grainwarp import collapse

        real_advance = collapse.advance

        def advance(*a, **k):
            real_advance(*a, **k)
            calls.append(1)
            if len(calls) == 7:
                os.kill(os.getpid(), signal.SIGTERM)

        monkeypatch.setattr(collapse, "advance", advance)
    else:
        real = wp.capture_launch
        at = 390  # inside the eighth 50-step chunk
        if when == "twice_inside_a_long_chunk":  # frames every 300 steps; inside the fourth batch
            args = [*KILL_ARGS, "--frame-every", "0.06", "--checkpoint-every", "1"]
            at = 300 + 256 + 15  # graph launches: the first step runs eagerly

        def launch(*a, **k):
            calls.append(1)
            if len(calls) == at:
                os.kill(os.getpid(), signal.SIGTERM)
                os.kill(os.getpid(), signal.SIGTERM)
            return real(*a, **k)

        monkeypatch.setattr(wp, "capture_launch", launch)
    out = str(tmp_path / "run.h5")
    assert cli(["collapse", *args, "--out", out]) == 143
    err = capsys.readouterr().err
    with h5py.File(out + ".partial") as f:
        frames, steps, _ = f["progress"][()]
        assert f.attrs["status"] == "interrupted" and f["frames/step"][int(frames) - 1] == steps
        if when == "twice_inside_a_long_chunk":  # stopped between the two batches of the third chunk
            assert frames == 2 and f["results"].attrs["steps"] == 300 + 256
            assert "checkpoint of an earlier frame" in err
        else:  # the frame of the chunk in progress is written (after_a_chunk) or not (twice)
            assert f["results"].attrs["steps"] == steps and frames == 8 and "earlier frame" not in err
    monkeypatch.undo()
    assert cli(["collapse", *args, "--out", out, "--resume"]) == 0
    if when != "twice_inside_a_long_chunk":
        with h5py.File(reference_run) as a, h5py.File(out) as b:
            for name in ("final/x", "final/v", "frames/x", "frames/time", "stats/iterations"):
                np.testing.assert_array_equal(a[name][()], b[name][()], err_msg=name)


def test_resume_refuses_other_options_and_a_missing_checkpoint(tmp_path, capsys):
    out = str(tmp_path / "run.h5")
    assert cli(["collapse", *KILL_ARGS, "--out", out, "--resume"]) == 2
    assert "no checkpoint" in capsys.readouterr().err
    code, _ = run_main_job(out, wait_frames=4)
    assert cli(["collapse", *KILL_ARGS, "--mu", "0.3", "--out", out, "--resume"]) == 2
    err = capsys.readouterr().err
    assert "--mu is 0.3 here but 0.4" in err and len(err.strip().splitlines()) == 1
    # a checkpoint written before options existed (--rest-speed, --order, ...: every option at
    # its default dropped from its arguments, but those whose default has changed since:
    # `mainjob.DEFAULTS`) resumes: it ran as their defaults do
    from grainwarp.mainjob import DEFAULTS

    ckpt = out[:-3] + ".ckpt.h5"
    p = collapse.parser()
    with h5py.File(ckpt, "r+") as f:
        extra = json.loads(f["extra"].attrs["json"])
        args = json.loads(extra["args"])
        dropped = [k for k in args if k != "out" and args[k] == p.get_default(k) == DEFAULTS.get(k, args[k])]
        assert {"rest_speed", "order", "column_from", "mu_r"} <= set(dropped)
        extra["args"] = json.dumps({k: v for k, v in args.items() if k not in dropped})
        f["extra"].attrs["json"] = json.dumps(extra)
    assert cli(["collapse", *KILL_ARGS, "--out", out, "--resume"]) == 0
    assert not os.path.exists(ckpt) and os.path.exists(out)


def example_code(name):
    """The code of an example, without its docstring: the part the README shows."""
    src = open(os.path.join(ROOT, "examples", name)).read()
    return src[src.index('"""', 3) + 3:].strip()


def test_there_are_a_few_tutorials():
    assert 3 <= len(EXAMPLES) <= 6


@pytest.mark.parametrize("name", EXAMPLES)
def test_example_is_the_readme_snippet_and_runs(name, monkeypatch, capsys):
    readme = open(os.path.join(ROOT, "README.md")).read()
    code = example_code(name)
    assert code in readme, f"examples/{name} and its README snippet differ"
    assert "sys.path" not in open(os.path.join(ROOT, "examples", name)).read()
    monkeypatch.chdir(ROOT)
    runpy.run_path(os.path.join(ROOT, "examples", name), run_name="__main__")
    assert capsys.readouterr().out.strip(), f"examples/{name} printed nothing"


def test_a_scene_file_sets_every_option_and_refuses_unknown_keys(tmp_path, capsys, monkeypatch):
    """grainwarp collapse SCENE.toml: the printed defaults read back to the defaults; a
    file's keys, the options after it and --set apply in that order; unknown tables, keys
    and bad values are refused by name, in one line, before any work."""
    from grainwarp import collapse, scenefile

    monkeypatch.chdir(tmp_path)  # the default --out: not a main job's results in the checkout

    p_defaults = collapse.parse([])
    with pytest.raises(SystemExit) as e:
        collapse.parse(["--print-defaults"])
    assert e.value.code == 0
    text = capsys.readouterr().out
    (tmp_path / "d.toml").write_text(text)
    assert vars(collapse.parse([str(tmp_path / "d.toml")])) == vars(p_defaults)
    scene = tmp_path / "s.toml"
    scene.write_text('[grains]\naspect = 6\nspheres = 5\n[solver]\ntol = 1e-4\nstop = "law"\n'
                     '[run]\nsettle_only = true\n[output]\nout = "%s"\n' % (tmp_path / "r.h5"))
    a = collapse.parse([str(scene), "--spheres", "7", "--set", "solver.max_iter=300", "--set", "grains.aspect=4"])
    assert (a.aspect, a.spheres, a.tol, a.stop, a.settle_only, a.max_iter) == (4.0, 7, 1e-4, "law", True, 300)
    assert a.out == str(tmp_path / "r.h5")
    for body, match in [("[grain]\naspect = 2\n", "unknown table [grain]"),
                        ("[grains]\naspec = 2\n", "unknown key grains.aspec; [grains] takes dim, grains"),
                        ("[solver]\ntol = -1\n", "solver.tol = -1: must be >= 0"),
                        ("[solver]\nstop = \"error\"\n", "solver.stop = 'error': must be one of change, law"),
                        ("[run]\nsettle_only = 1\n", "run.settle_only must be true or false"),
                        ("[grains\n", "is not valid TOML")]:
        scene.write_text(body)
        with pytest.raises(SystemExit) as e:
            collapse.parse([str(scene)])
        err = capsys.readouterr().err
        assert e.value.code == 2 and match in err and len(err.strip().splitlines()) == 1, (body, err)
    for args, match in [(["--set", "tol=1"], "write section.key=value"), (["--set", "solver.tols=1"], "unknown key"),
                        ([str(tmp_path / "none.toml")], "does not exist")]:
        with pytest.raises(SystemExit):
            collapse.parse(args)
        assert match in capsys.readouterr().err
    assert scenefile.check_sections(collapse.parser())



@pytest.mark.parametrize("dim", [3, 2])
def test_the_column_aspect_sets_the_grain_count_and_the_packing_is_reported(dim, tmp_path):
    """--column-aspect a fills L0 x width x a L0 at --packing; the settled column's packing
    fraction (grain volume over L0 x width x H0) lies in the physical range of a poured
    packing, and the column comes out a little taller than a."""
    from grainwarp import collapse

    a = collapse.parse(["--dim", str(dim), "--column-aspect", "1.0", "--L0", "0.03" if dim == 3 else "0.06",
                        "--aspect", "1", "--spheres", "1", "--out", str(tmp_path / "c.h5")])
    v = np.pi / 6 * 0.005**3 if dim == 3 else np.pi / 4 * 0.005**2
    box = a.L0 * a.L0 * (a.width if dim == 3 else 1.0)
    assert a.grains == round(a.packing * box / v) and a.packing == (0.58 if dim == 3 else 0.80)
    res = collapse.main(["--dim", str(dim), "--column-aspect", "1.0", "--L0", str(a.L0), "--aspect", "1",
                         "--spheres", "1", "--settle-only", "--settle-max", "0.4", "--quiet", "--no-network",
                         "--out", str(tmp_path / "c.h5")])
    phi = res["packing_fraction"]
    # below random close packing (3D spheres, 0.64) and hexagonal order (2D disks, 0.907),
    # above a loose pile's (the top surface counts in H0: 0.44 to 0.47 and 0.70 to 0.73 for
    # seeds 0 to 2 at this size)
    lo, hi = (0.40, 0.64) if dim == 3 else (0.65, 0.907)
    assert lo < phi < hi
    assert 1.0 < res["column_aspect_H0_over_L0"] < 1.5  # looser than the assumed packing: taller than a = 1


def test_a_column_standing_off_the_aspect_asked_for_says_so_with_the_packing_to_give(tmp_path, capsys):
    """--column-aspect counts grains at --packing; a slab one rod thick packs far looser
    (0.24 here against the assumed 0.58) and stands 2.4 times too tall. The run says so,
    naming the packing it measured, and that packing gives the column asked for."""
    import re

    base = ["--column-aspect", "1", "--L0", "0.03", "--width", "0.008", "--aspect", "3", "--orientation", "given",
            "--settle-only", "--quiet", "--no-network"]
    with pytest.warns(RuntimeWarning, match="not the 1 asked for"):
        res = collapse.main(base + ["--out", str(tmp_path / "a.h5")])
    assert res["column_aspect_H0_over_L0"] > 1.5
    said = capsys.readouterr().out
    packing = re.search(r"--packing (\d\.\d+) counts", said).group(1)
    assert float(packing) == pytest.approx(res["packing_fraction"], rel=1e-2)
    again = collapse.main(base + ["--packing", packing, "--out", str(tmp_path / "b.h5")])
    assert again["column_aspect_H0_over_L0"] == pytest.approx(1.0, rel=0.1)
    assert "asked for" not in capsys.readouterr().out


def test_a_column_prepared_at_its_own_friction_packs_by_it_and_runs_at_mu(tmp_path):
    """--prepare-mu: the column rains and settles at that grain friction (frictionless packs
    denser than mu = 1: 0.501 to 0.504 against 0.438 to 0.444 for seeds 0 to 2, the top
    surface counted in H0) and the gate's opening sets the run's friction to --mu; with
    several replicas it is refused."""
    from grainwarp import collapse, mainjob

    base = ["--aspect", "1", "--spheres", "1", "--grains", "160", "--L0", "0.03", "--width", "0.02", "--settle-only",
            "--settle-max", "0.5", "--quiet", "--no-network"]
    phi = {pm: collapse.main(base + ["--prepare-mu", pm, "--out", str(tmp_path / f"p{pm}.h5")])["packing_fraction"]
           for pm in ("0", "1")}
    assert phi["0"] > phi["1"] + 0.03, phi
    a = collapse.parse(["--prepare-mu", "0", "--mu", "0.4", "--grains", "20", "--out", str(tmp_path / "g.h5")])
    sim, walls = collapse.build(a)
    assert sim.model.mu == 0.0
    mainjob.open_gate(a, sim, walls)
    assert sim.model.mu == 0.4 and sim.build_model.mu == 0.4
    with pytest.raises(SystemExit):
        collapse.parse(["--prepare-mu", "0", "--replicas", "2", "--out", str(tmp_path / "r.h5")])

def test_the_size_spread_option_sets_the_grain_count_from_the_mean_size(tmp_path, capsys, monkeypatch):
    """--size-spread w with --column-aspect counts grains by the classes' mean volume, and
    is refused for shapes it does not scale (one line, exit 2)."""
    from grainwarp import collapse

    monkeypatch.chdir(tmp_path)  # the default --out: not a main job's results in the checkout

    args = ["--column-aspect", "1.0", "--L0", "0.03", "--aspect", "1", "--spheres", "1"]
    one = collapse.parse(args)
    spread = collapse.parse(args + ["--size-spread", "0.4", "--size-classes", "4"])
    scales = 1 - 0.4 + (2 * np.arange(4) + 1) * 0.4 / 4
    assert spread.grains == round(one.grains / np.mean(scales**3))
    ell = ["--dim", "2", "--shape", "spheroid", "--aspect", "3", "--spheres", "5", "--column-aspect", "1.0"]
    e0, e1 = collapse.parse(ell), collapse.parse(ell + ["--size-spread", "0.4", "--size-classes", "4"])
    assert abs(e1.grains - e0.grains / np.mean(scales**2)) <= 1  # ellipses: by area (both counts rounded)
    for bad, match in ((["--size-spread", "0.6"], "must be in [0, 0.5]"),
                       (["--size-spread", "0.2", "--shape", "sh"], "--shape spheroid"),
                       (["--size-classes", "0"], "--size-classes")):
        with pytest.raises(SystemExit) as e:
            collapse.parse(bad)
        err = capsys.readouterr().err
        assert e.value.code == 2 and match in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("dim", [3, 2])
def test_replicas_are_the_main_job_of_each_seed_with_their_spread(dim, tmp_path, capsys):
    """--replicas N steps N columns (seeds seed .. seed + N - 1) as one ensemble: each
    replica ends bit for bit as the main job of its seed alone, the per-frame series and
    per-replica tables are written, and the summary's mean / spread / standard error are
    those of the per-replica results."""
    import h5py

    from grainwarp import collapse

    small = ["--dim", str(dim), "--grains", "40", "--settle-max", "0.1", "--run-max", "0.06", "--quiet",
             "--no-network"]
    res = collapse.main(small + ["--replicas", "2", "--seed", "5", "--out", str(tmp_path / "rep.h5")])
    alone = collapse.main(small + ["--seed", "6", "--out", str(tmp_path / "alone.h5")])
    with h5py.File(tmp_path / "rep.h5") as f, h5py.File(tmp_path / "alone.h5") as g:
        t = f["replicas"]
        np.testing.assert_array_equal(t["seed"][()], [5, 6])
        np.testing.assert_array_equal(t["x_done"][40:80], g["final/x"][()])
        np.testing.assert_array_equal(t["q_done"][40:80], g["final/q"][()])
        assert t["runout"][1] == alone["runout"] and t["H0_over_L0"][1] == g["results"].attrs["column_aspect_H0_over_L0"]
        assert t["orientation_a_in_plane_final"][1] == alone["orientation_a_in_plane_final"]
        assert t["axes_out_of_plane_final"][1] == alone["axes_out_of_plane_final"]
        ro = t["runout"][()]
        assert res["runout_mean"] == pytest.approx(ro.mean()) and res["runout_std"] == pytest.approx(ro.std(ddof=1))
        assert res["runout_sem"] == pytest.approx(ro.std(ddof=1) / np.sqrt(2))
        n = f["frames/time"].shape[0]
        assert f["frames/replica_front"].shape == (n, 2) and f["frames/replica_profile"].shape[:2] == (n, 2)
        assert f["frames/replica_phase"][-1].tolist() == [2, 2] and f["frames/replica_phase"][0].tolist() == [0, 0]
        assert f["model/scene_shift"].shape == (2, 3) and f["stats/iterations"].shape[1] == 2
        assert f["model/scene_body_start"][()].tolist() == [0, 40, 80]
        assert np.all(np.isnan(t["front_on_glued_floor"][()]))  # a smooth floor: not applicable
    assert (tmp_path / "rep.png").exists() and (tmp_path / "rep.xmf").exists()
    assert "2 replicas (seeds 5..6)" in capsys.readouterr().out


def test_a_killed_run_of_replicas_resumes_to_the_same_bits(tmp_path):
    """SIGKILL during a run of 2 replicas, then --resume: every replica's results, finished
    states and per-frame series equal those of the run never stopped."""
    import signal

    ref, out = str(tmp_path / "ref.h5"), str(tmp_path / "run.h5")
    assert run_main_job(ref, extra=["--replicas", "2"])[0] == 0
    code, _ = run_main_job(out, extra=["--replicas", "2"], wait_frames=8, sig=signal.SIGKILL)
    assert code == -9 and os.path.exists(collapse.checkpoint_path(out))
    res = collapse.main([*KILL_ARGS, "--replicas", "2", "--out", out, "--resume"])
    assert res["status"] == "complete" and not os.path.exists(collapse.checkpoint_path(out))
    with h5py.File(ref) as f, h5py.File(out) as g:
        for k in ("runout", "H_inf_over_L0", "t_gate", "x_done", "q_done"):
            np.testing.assert_array_equal(f["replicas"][k][()], g["replicas"][k][()])
        for k in ("replica_front", "replica_profile", "time", "x"):
            np.testing.assert_array_equal(f["frames"][k][()], g["frames"][k][()])


@pytest.mark.parametrize("law", ["quasi_inelastic", "restitution"])
def test_the_main_jobs_contact_law_reaches_the_grains(law, tmp_path):
    """--law restitution --restitution 0.8: a raining sphere bounces off the floor, to
    about e^2 = 0.64 of its fall (0.67 at this step); the quasi-inelastic law stops it at
    the impact. Both recorded in the file's options."""
    out = str(tmp_path / "b.h5")
    args = ["--grains", "1", "--aspect", "1", "--spheres", "1", "--settle-only", "--settle-max", "0.02",
            "--frame-every", "0.0002", "--no-network", "--law", law, "--out", out, "--quiet"]
    if law == "restitution":
        args += ["--restitution", "0.8"]
    collapse.main(args)
    with h5py.File(out) as f:
        z = f["frames/x"][:, 0, 2] - 0.0025  # height of the sphere's bottom above the floor
        assert f.attrs["law"] == law
    impact = int(np.argmin(z[:25]))
    drop = z[0] - z[impact]
    assert drop > 4e-5 and impact > 10
    if law == "restitution":
        assert 0.6 < (z[impact:impact + 25].max() - z[impact]) / drop < 0.72
    else:
        assert np.all(np.abs(z[impact:]) < 1e-7)


def test_replicas_on_a_glued_floor_say_whether_their_fronts_stayed_on_it(tmp_path, capsys):
    import h5py

    from grainwarp import collapse

    small = ["--dim", "2", "--grains", "40", "--settle-max", "0.1", "--run-max", "0.06", "--no-network",
             "--floor", "glued", "--replicas", "2"]
    res = collapse.main(small + ["--out", str(tmp_path / "on.h5")])
    assert res["front_on_glued_floor_mean"] == 1.0
    assert "front on the glued floor: 2 of 2" in capsys.readouterr().out
    # a floor just longer than the column: the fronts leave it
    res = collapse.main(small + ["--floor-length", "0.121", "--quiet", "--out", str(tmp_path / "off.h5")])
    with h5py.File(tmp_path / "off.h5") as f:
        assert f["replicas/front_on_glued_floor"][()].tolist() == [0.0, 0.0]


@pytest.mark.parametrize("dim", [3, 2])
def test_a_glued_floor_holds_still_slows_the_runout_and_is_left_out_of_the_measures(dim, tmp_path):
    """--floor glued: the bed's fixed grains end where they started; no free grain gets
    below the floor plane; the measures count only the free grains (orientation n, heights
    from the bed's top, the network with the glued grains as walls); the same column (same seed) runs out less far than on the smooth
    floor."""
    n = 60 if dim == 2 else 40
    common = ["--dim", str(dim), "--grains", str(n), "--L0", "0.03", "--settle-max", "0.25" if dim == 2 else "0.15",
              "--run-max", "0.3" if dim == 2 else "0.2", "--quiet"]
    smooth = collapse.main(common + ["--out", str(tmp_path / "s.h5")])
    out = str(tmp_path / "g.h5")
    glued = collapse.main(common + ["--floor", "glued", "--out", out])
    assert glued["orientation_n"] == n and glued["n_grains"] == n and glued["front_on_glued_floor"]
    with h5py.File(out) as f:
        x0, x1 = f["frames/x"][0], f["final/x"][()]
        sx, r = f["frames/sphere_x"][-1], f["model/sphere_radius"][()]
        fixed = np.arange(len(x1)) >= n
        assert fixed.sum() > 10
        # the glued grains are walls of the network: coordination with walls above that without
        assert np.all(f["frames/net_z_with_walls"][1:] > f["frames/net_z"][1:])
    np.testing.assert_array_equal(x1[fixed], x0[fixed])
    free_spheres = np.arange(len(r)) < 3 * n
    assert np.all(sx[free_spheres, dim - 1] - r[free_spheres] > 0)
    # the bed's top is the height's zero: the settled column is about as tall as on the smooth floor
    assert abs(glued["H0"] - smooth["H0"]) < 0.25 * smooth["H0"]
    if dim == 2:
        assert glued["runout"] < 0.9 * smooth["runout"]


@pytest.mark.parametrize("dim", [3, 2])
@pytest.mark.parametrize("reorder", [0, 3], ids=["built", "resorted"])
def test_a_lifted_gate_rises_at_its_speed_and_stops_above_the_column(dim, reorder, tmp_path, monkeypatch):
    """--gate lift --gate-speed V: until the column has settled the plate stands still; then
    each of its spheres rises at V (never moving along the flow) until the plate's lowest
    point has passed the column's top, where it stops; the grains leave under it and run
    out; the plate's spheres are left out of the measures. The same with the grains
    re-sorted by cell every 3 frames (--reorder-every): the frames keep the build numbering
    (the plate's bodies stay the last ones) and the lift finds its plate."""
    out = str(tmp_path / "l.h5")
    n, v = 40, 0.5
    sorts = []
    real_reorder = gw.Simulation.reorder
    monkeypatch.setattr(gw.Simulation, "reorder", lambda sim, *a: sorts.append(sim.steps_done) or real_reorder(sim, *a))
    res = collapse.main(["--dim", str(dim), "--grains", str(n), "--L0", "0.03" if dim == 3 else "0.06",
                         "--gate", "lift", "--gate-speed", str(v), "--settle-max", "0.15", "--run-max", "0.3",
                         "--frame-every", "0.01", "--out", out, "--quiet", "--reorder-every", str(reorder)])
    assert (len(sorts) > 5) == bool(reorder) and (not reorder or sorts[:2] == [100, 250])  # frames 3 and 6 (0: the start)
    assert res["n_grains"] == n and res["orientation_n"] == n and res["runout"] > 0.05
    with h5py.File(out) as f:
        x, t = f["frames/x"][()], f["frames/time"][()]
        sx, r = f["frames/sphere_x"][()], f["model/sphere_radius"][()]
    plate = np.arange(x.shape[1]) >= n
    z = x[:, plate, dim - 1]
    assert np.all(x[:, plate, 0] == x[0, plate, 0])
    opened = int(np.argmax(np.any(z != z[0], axis=1))) - 1  # the last frame before it moved
    t_open = t[opened]
    rise = z - z[0]
    moving = (rise[:, 0] > 0) & (rise[:, 0] < rise[-1, 0])
    np.testing.assert_allclose(rise[moving], (v * (t[moving] - t_open))[:, None] * np.ones(plate.sum()), rtol=0.02,
                               atol=v * 0.01)
    top = (sx[opened, : 3 * n, dim - 1] + r[: 3 * n]).max()
    low = (sx[-1, 3 * n:, dim - 1] - r[3 * n:]).min()
    assert top < low < top + 0.05 and np.all(rise[-1] == rise[-2])  # stopped above the column


@DIMS
def test_the_deposit_rest_test_leaves_out_grains_that_rolled_away(dim):
    """Four rods lying end to end on the floor, at rest, and one far beyond them rolling
    away: the run as a whole is not at rest (its rest energy is 1e-4 m g d a grain), the
    deposit is, with one grain detached; a deposit grain moving, or one slower than the
    percentile speed asked, fails it. The roller's energy is 0.5 m v^2 + 0.5 w.I w (its
    axes on the world's), and the whole run's is the engine's."""
    from grainwarp import analysis, guards, mainjob

    d = 0.004
    b = gw.ModelBuilder(dim=dim, mu=0.5)
    t = b.add_shape(rod(dim, 3.0, d, 3), 2500.0)
    up = dim - 1
    for i in range(5):
        p = np.zeros(dim)
        p[0], p[up] = 0.006 + 0.0121 * i + (0.3 if i == 4 else 0.0), 0.5 * d
        spin = (0.0, 40.0, 5.0) if dim == 3 else 40.0
        b.add_grain(t, p, vel=np.eye(dim)[0] * (0.2 if i == 4 else 0.0), omega=spin if i == 4 else None)
    add_floor(b, mu=0.5)
    model = b.finalize("cpu")
    sim = gw.Simulation(model, dt=1e-4)
    st = sim.state.numpy()
    w = np.asarray(spin, np.float64)
    roller = 0.5 * model.body_mass_host[4] * 0.2**2 + 0.5 * np.sum(model.body_inertia.numpy()[4] * w**2)
    assert guards.kinetic_energy(model, st, [4]) == pytest.approx(roller, rel=1e-6)  # float32 state
    assert guards.kinetic_energy(model, st) == pytest.approx(sim.kinetic_energy(), rel=1e-6)  # float32 squares
    assert guards.kinetic_energy(model, st, [0, 1, 2, 3]) == 0
    ke = guards.kinetic_energy(model, st)
    g = mainjob.free_grains(model, st)
    ext = analysis.deposit_extent(g["x"], g["r"])
    assert ext["detached"] == 3 and ext["front"] < 0.1
    rest = 1e-4
    assert ke > mainjob.rest_energy(rest, model.body_mass_host, 3 * d)  # the whole run: not at rest
    dep = mainjob.deposit_rest(model, st, g, ext["front"], rest, 3 * d)
    assert dep == dict(at_rest=True, detached=1, kinetic=0.0)
    st["v"][1, 0] = 0.05  # a deposit grain moving: 0.5 m v^2 = 7.8e-6 J against 4 x 1e-4 m g d = 4.9e-7 J
    moving = mainjob.deposit_rest(model, st, g, ext["front"], rest, 3 * d)
    assert not moving["at_rest"] and moving["kinetic"] == pytest.approx(0.5 * model.body_mass_host[1] * 0.05**2)
    st["v"][1, 0] = 1e-4  # below the rest energy, above a 5e-5 m/s rest speed for 99 % of the grains
    assert mainjob.deposit_rest(model, st, g, ext["front"], rest, 3 * d)["at_rest"]
    assert not mainjob.deposit_rest(model, st, g, ext["front"], rest, 3 * d, rest_speed=5e-5)["at_rest"]


@DIMS
def test_the_rest_test_leaves_out_a_few_grains_moving_alone(dim):
    """A row of 100 rods lying end to end on the floor (each within the alert gap of the
    next), one rod far beyond them thrown along the floor, spinning, and one lying alone at rest:
    the lone grains are the two alone (`mainjob.lone_grains`); the rest test leaves out
    the roller (1 of 102 grains moving alone, at most 1 %) and compares the row's kinetic
    energy with the rest energy of the 101 others, so 0.1 s later the run is at rest
    while its whole kinetic energy, the roller's, is far above the threshold; a second
    roller (2 of 102, above 1 %) and the test is the whole run's again."""
    from grainwarp import guards, mainjob

    d, n, rest, v = 0.004, 100, 1e-4, 0.5
    up = dim - 1

    def run(rollers):
        b = gw.ModelBuilder(dim=dim, mu=0.5)
        t = b.add_shape(rod(dim, 3.0, d, 3), 2500.0)
        for i in range(n + 3):
            p = np.zeros(dim)
            p[0], p[up] = 0.006 + 0.0121 * i + (0.2 if i >= n else 0.0) + 0.1 * (i - n) * (i >= n), 0.5 * d
            roll = n <= i < n + rollers  # thrown along +x, spun end over end
            b.add_grain(t, p, vel=np.eye(dim)[0] * (v if roll else 0.0),
                        omega=((0.0, v / (0.5 * d), 0.0) if dim == 3 else -v / (0.5 * d)) if roll else None)
            if i == n + 1 and rollers == 1:
                break  # rollers 1: the row, the roller and one rod alone at rest
        add_floor(b, mu=0.5)
        sim = gw.Simulation(b.finalize("cpu"), dt=1e-4)
        sim.step(1000)
        return sim

    sim = run(1)
    m = sim.model
    assert m.n_bodies == n + 2
    lone = mainjob.lone_grains(sim)
    assert np.flatnonzero(lone).tolist() == [n, n + 1]
    ke, threshold = sim.kinetic_energy(), mainjob.rest_energy(rest, m.body_mass_host, 3 * d)
    assert ke > 10 * threshold  # the roller keeps the run as a whole from rest
    rt = mainjob.rest_test(sim, rest, 3 * d, ke, threshold)
    row = np.arange(n + 2) != n
    assert rt["left_out"] and rt["lone_moving"] == 1 and 0.5 * v < rt["lone_fastest"] < 2 * v
    st = sim.state.numpy()
    assert rt["kinetic"] == guards.kinetic_energy(m, st, np.flatnonzero(row))
    assert rt["threshold"] == pytest.approx(threshold * (n + 1) / (n + 2))
    assert mainjob.phase_end(0.1, rt["kinetic"], rt["threshold"], 1.0, 1e-4) == (True, True)
    assert mainjob.phase_end(0.1, ke, threshold, 1.0, 1e-4) == (False, False)
    # the deposit's test leaves the same grain out: with every grain inside the front, the
    # roller keeps the deposit from rest unless it is passed as alone (not counted as detached)
    g = mainjob.free_grains(m, st)
    assert not mainjob.deposit_rest(m, st, g, 10.0, rest, 3 * d)["at_rest"]
    assert mainjob.deposit_rest(m, st, g, 10.0, rest, 3 * d, alone=rt["moving"]) == dict(
        at_rest=True, detached=0, kinetic=rt["kinetic"])
    assert rt["moving"].tolist() == [n]
    two = run(2)
    rt2 = mainjob.rest_test(two, rest, 3 * d, two.kinetic_energy(), 1.0)
    assert rt2["lone_moving"] == 2 and not rt2["left_out"] and (rt2["kinetic"], rt2["threshold"]) == (two.kinetic_energy(), 1.0)


def test_a_wide_channels_front_is_the_median_of_its_strips_and_ignores_scattered_rollers():
    """A deposit 0.2 m long across a channel 1 m wide (20,000 spheres of 5 mm) and 2,000
    grains that rolled away, scattered over the next 1.8 m: over the whole width their
    x-intervals leave no gap a diameter wide, so one strip finds the front at the last of
    them; in strips 20 diameters wide (10 of them) the rollers are 9 mm apart on average,
    so each strip's front stops a few of them past the deposit's edge and the median is
    within 3 cm of it, with nearly all the rollers past it and no sphere of the deposit. A
    channel narrower than two strips is one strip: the same front, bits and all."""
    from grainwarp import analysis

    rng = np.random.default_rng(7)
    d, n, m = 0.005, 20000, 2000
    x = np.vstack([np.c_[rng.uniform(0.0, 0.2, n), rng.uniform(0.0, 1.0, n), rng.uniform(0.0, 0.03, n)],
                   np.c_[rng.uniform(0.2, 2.0, m), rng.uniform(0.0, 1.0, m), np.full(m, 0.5 * d)]])
    r = np.full(n + m, 0.5 * d)
    one = analysis.deposit_extent(x, r, strip=10.0)
    assert len(one["front_strips"]) == 1 and one["front"] > 1.9 and one["front"] == one["front_max"]
    ext = analysis.deposit_extent(x, r)
    assert len(ext["front_strips"]) == 10 and np.all((ext["front_strips"] > 0.2) & (ext["front_strips"] < 0.3))
    assert 0.2 < ext["front"] < 0.23 and ext["front_iqr"] < 0.05
    assert ext["detached"] > 0.95 * m and ext["detached"] == ext["beyond"][n:].sum() and not ext["beyond"][:n].any()
    narrow = x[x[:, 1] < 0.05]
    a, b = analysis.deposit_extent(narrow, r[: len(narrow)]), analysis.deposit_extent(narrow, r[: len(narrow)], strip=10.0)
    assert len(a["front_strips"]) == 1 and a["front"] == b["front"] and a["detached"] == b["detached"]


def test_the_alert_gap_reaches_the_simulation_and_bad_values_are_refused(tmp_path, capsys):
    """--alert (solver.alert in a scene file) is the simulation's contact gap; the default is
    0.1 of the smallest sphere radius; a negative one is refused before any run."""
    a = collapse.parse(["--grains", "20", "--alert", "4e-4", "--out", str(tmp_path / "a.h5")])
    sim, _ = collapse.build(a)
    assert sim.alert == pytest.approx(4e-4)
    b = collapse.parse(["--grains", "20", "--out", str(tmp_path / "b.h5")])
    sim_b, _ = collapse.build(b)
    assert sim_b.alert == pytest.approx(0.1 * sim_b.model.r_min)
    with pytest.raises(SystemExit):
        collapse.parse(["--alert", "-1e-3"])
    assert "--alert" in capsys.readouterr().err


def test_the_random_rain_is_a_command_line_choice(tmp_path, capsys):
    """--rain random (column.rain) reaches the column's set-up with --rain-fraction; the
    default is the lattice; a fraction outside (0, 0.5] is refused before any run."""
    from grainwarp import mainjob

    args = ["--grains", "30", "--aspect", "6", "--spheres", "7", "--orientation", "isotropic", "--out", str(tmp_path / "r.h5")]
    lattice = collapse.parse(args)
    rnd = collapse.parse(args + ["--rain", "random", "--rain-fraction", "0.2"])
    assert mainjob.column_setup(lattice).rain == "lattice"
    setup = mainjob.column_setup(rnd)
    assert (setup.rain, setup.rain_fraction) == ("random", 0.2)
    top = [float(collapse.build(a)[0].state.numpy()["x"][:, -1].max()) for a in (lattice, rnd)]
    assert top[1] < 0.5 * top[0]
    with pytest.raises(SystemExit):
        collapse.parse(args + ["--rain-fraction", "0.7"])
    assert "--rain-fraction" in capsys.readouterr().err
