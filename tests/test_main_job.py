"""The main job (`grainwarp collapse`, 3D and 2D) and its HDF5 output, the run writer's
guarantee, and the tutorials in examples/ (each the README's snippet, each run here)."""

import os
import runpy

import h5py
import numpy as np
import pytest
from conftest import DIMS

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
    steps = res["steps"]
    with h5py.File(out) as f:
        assert f["model"].attrs["dim"] == dim
        assert f["frames/x"].shape[1:] == (n, dim) and f["frames/x"].shape[0] == steps // 50 + 1
        assert f["frames/sphere_x"].shape[1:] == (3 * n, 3)
        assert len(f["stats/iterations"]) == steps
        assert f.attrs["grains"] == n and "runout" in f["results"].attrs
        assert f["final/q"].shape == ((n, 4) if dim == 3 else (n,))
        assert f["final/w"].shape == ((n, 3) if dim == 3 else (n,))
        if dim == 2:
            assert f["frames/q"].shape[1:] == (n,) and np.all(f["frames/sphere_x"][:, :, 2] == 0)
    if dim == 3:
        assert steps == 500
    assert os.path.getsize(str(tmp_path / "col.png")) > 10000


def test_grainwarp_collapse_command_line(tmp_path, capsys):
    out = str(tmp_path / "c.h5")
    assert cli(["collapse", "--grains", "12", "--settle-max", "0.01", "--settle-only", "--out", out, "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "runout" in text and f"wrote {out}" in text and os.path.exists(out)
    with pytest.raises(SystemExit):
        cli(["collapse", "--help"])


def test_failed_run_leaves_no_file(tmp_path):
    from grainwarp.io import RunWriter

    b = gw.ModelBuilder()
    t = b.add_shape(gw.shapes.sphere(0.01), 1000.0)
    b.add_grain(t, (0, 0, 0.5))
    model = b.finalize("cpu")
    path = str(tmp_path / "run.h5")
    with RunWriter(path, model, {"a": 1}) as w:
        w.frame(model.state().numpy())
    assert os.path.exists(path)
    size = os.path.getsize(path)
    with pytest.raises(RuntimeError):
        with RunWriter(path, model, {"a": 2}) as w:
            w.frame(model.state().numpy())
            raise RuntimeError("interrupted")
    assert os.path.getsize(path) == size and not os.path.exists(path + ".partial")
    with h5py.File(path) as f:
        assert f.attrs["a"] == 1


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
