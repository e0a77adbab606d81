"""docs/gpu/gather_points.py, which brings a GPU sweep's results back in one small file:
the gathered file carries what the docs' tables and orientation comparison read from the
points' own run files, and gives them the same numbers."""

import os

import h5py
import numpy as np
import pytest

from conftest import doc_script
from grainwarp import sweep

pytest.importorskip("distributed")


def test_a_gathered_sweep_gives_the_run_files_numbers(tmp_path, capsys):
    out = tmp_path / "out"
    toml = tmp_path / "s.toml"
    toml.write_text('[set]\n"grains.dim" = 2\n"grains.grains" = 16\n"grains.aspect" = 3.0\n"grains.spheres" = 3\n'
                    '"column.L0" = 0.03\n"run.settle_max" = 0.06\n"run.run_max" = 0.04\n"run.frame_every" = 0.01\n'
                    '"run.replicas" = 2\n[table]\n"grains.orientation" = ["isotropic", "standing"]\n')
    assert sweep.main([str(toml), "--out", str(out), "--workers", "1", "--quiet"])["exit_code"] == 0
    gather = doc_script("docs/gpu/gather_points.py")
    dest = tmp_path / "g.h5"
    assert gather.gather(out, dest) == 2
    oc = doc_script("docs/bench/orientation_compare.py")
    got = {r["path"].split(":")[-1]: r for r in oc.read_gathered(str(dest))}
    assert len(got) == 2
    for point in sorted((out / "points").glob("p-*")):
        ref = oc.read(str(point / "run.h5"))
        g = got[point.name]
        assert (g["grain"], g["orientation"], g["dim"]) == (ref["grain"], ref["orientation"], 2)
        for name in ("settled", "final"):
            assert len(g[name]) == len(ref[name]) == 2
            for a, b in zip(g[name], ref[name]):
                np.testing.assert_allclose(a, b, rtol=0, atol=1e-6)  # stored as float32
        with h5py.File(dest) as f, h5py.File(point / "run.h5") as r:
            p = f["points"][point.name]
            assert p.attrs["status"] == "complete" and isinstance(p.attrs["warnings"], str)
            assert np.array_equal(p["replicas/runout"][()], r["replicas/runout"][()])
    # the docs' table from the gathered file and the sweep's CSV: one row a point, its runout the replicas' mean
    table = doc_script("docs/bench/points_table.py")
    table.main(["--gathered", str(dest), str(out / "sweep.csv")])
    rows = [x for x in capsys.readouterr().out.splitlines() if x.startswith("| rod 3")]
    assert len(rows) == 2
    with h5py.File(dest) as f:
        means = sorted(f["points"][k]["replicas/runout"][()].mean() for k in f["points"])
    assert sorted(float(x.split("|")[8].split("+-")[0]) for x in rows) == pytest.approx(means, abs=5e-4)
    assert os.path.getsize(dest) < 2**20
