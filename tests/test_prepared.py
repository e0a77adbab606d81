"""`grainwarp collapse --column-from`: a run that starts from an earlier run's settled column
(grainwarp/prepared.py)."""

import h5py
import numpy as np
import pytest
from conftest import DIMS

from grainwarp import collapse
from grainwarp.cli import main as cli


def small(dim):
    if dim == 3:
        return ["--grains", "30", "--L0", "0.04", "--settle-max", "0.3", "--frame-every", "0.02", "--quiet",
                "--no-network"]
    return ["--dim", "2", "--grains", "30", "--L0", "0.05", "--settle-max", "0.3", "--frame-every", "0.02",
            "--quiet", "--no-network"]


@pytest.fixture(scope="module")
def sources(tmp_path_factory):
    """A settled column of each dimension (settle-only runs)."""
    d = tmp_path_factory.mktemp("prepared")
    out = {}
    for dim in (2, 3):
        path = str(d / f"src{dim}.h5")
        res = collapse.main(small(dim) + ["--settle-only", "--out", path])
        out[dim] = (path, res)
    return out


@DIMS
def test_a_run_starts_from_the_settled_column_of_an_earlier_one(dim, sources, tmp_path):
    """The first frame holds the earlier run's column at its gate frame bit for bit, at rest,
    with the gate already gone; the column's measures are the earlier run's and the
    settling took no time here."""
    src, res0 = sources[dim]
    out = str(tmp_path / "b.h5")
    res = collapse.main(small(dim) + ["--column-from", src, "--mu", "0.2", "--run-max", "0.04", "--out", out])
    with h5py.File(src) as f, h5py.File(out) as g:
        t = f["frames/time"][()]
        k = int(np.flatnonzero(t >= res0["settle_time"] - 1e-6)[0])
        for name in ("x", "q"):
            assert np.array_equal(g[f"frames/{name}"][0], f[f"frames/{name}"][k]), name
        assert np.all(g["frames/velocity3"][0] == 0) and np.all(g["frames/spin3"][0] == 0)
        assert g["frames/time"][0] == 0.0
        assert g["frames/wall_active"][0].sum() == f["frames/wall_active"][0].sum() - 1  # the gate is gone
        assert g.attrs["column_from"] == src
    assert res["settle_time"] == 0.0 and res["settle_steps"] == 0
    assert res["column_from_settle_time"] == pytest.approx(res0["settle_time"])
    assert res["H0"] == pytest.approx(res0["H0"], rel=1e-6)
    assert res["packing_fraction"] == pytest.approx(res0["packing_fraction"], rel=1e-6)
    assert res["orientation_a_initial"] == pytest.approx(res0["orientation_a_initial"], rel=1e-6)
    assert res["steps"] == round(0.04 / 2e-4)


def test_one_packing_runs_farther_at_lower_friction(sources, tmp_path):
    """The point of the option: settings compared on one packing. The same settled 2D
    column runs out farther at grain friction 0.1 than at 1.0."""
    src, _ = sources[2]
    run = {mu: collapse.main(small(2) + ["--column-from", src, "--mu", mu, "--mu-wall", mu, "--run-max", "0.4",
                                         "--out", str(tmp_path / f"mu{mu}.h5")])
           for mu in ("0.1", "1.0")}
    assert run["0.1"]["runout"] > run["1.0"]["runout"] + 0.1, {k: v["runout"] for k, v in run.items()}
    assert run["0.1"]["H0"] == run["1.0"]["H0"]


def status(args) -> int:
    """The exit status of `grainwarp ARGS` (a refusal of the parser exits through SystemExit)."""
    try:
        return cli(args)
    except SystemExit as e:
        return e.code


def test_column_from_refuses_another_column_and_unfinished_or_missing_files(sources, tmp_path, capsys):
    src, _ = sources[3]
    cases = [
        (["--aspect", "4"], "holds another column"),  # other grains (masses)
        (["--grains", "31"], "holds another column"),
        (["--width", "0.04"], "holds another column"),  # another channel (walls)
        (["--settle-only"], "--settle-only"),
        (["--prepare-mu", "0"], "--prepare-mu"),
    ]
    for extra, says in cases:
        args = ["collapse"] + small(3) + ["--column-from", src, "--out", str(tmp_path / "x.h5")] + extra
        assert status(args) == 2, extra
        err = capsys.readouterr().err
        assert "--column-from" in err and says in err and "Traceback" not in err, err
    assert not (tmp_path / "x.h5").exists()
    missing = str(tmp_path / "none.h5")
    assert status(["collapse", "--column-from", missing, "--out", str(tmp_path / "y.h5")]) == 2
    assert "no such file" in capsys.readouterr().err
    with h5py.File(tmp_path / "running.h5", "w") as f:
        f.create_group("results").attrs["status"] = "running"
    assert status(["collapse", "--column-from", str(tmp_path / "running.h5"), "--out", str(tmp_path / "z.h5")]) == 2
    assert "not a finished" in capsys.readouterr().err
