"""Checkpoint and restart: 2N steps in one run and N steps, checkpoint, a fresh process, N
steps give the same bits (2D and 3D, each engine method); bad files are refused."""

import os
import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest
from conftest import requires_cuda, small_column

import grainwarp as gw
from grainwarp.checkpoint import CheckpointError

KEYS = ("x", "q", "v", "w", "L", "time")
HERE = os.path.dirname(__file__)

RESTART = textwrap.dedent("""
    import sys, numpy as np, grainwarp as gw
    sim = gw.Simulation.load_checkpoint(sys.argv[1], device="cpu")
    sim.step(int(sys.argv[3]))
    st = sim.state.numpy()
    np.savez(sys.argv[2], steps=sim.steps_done, extra=sim.checkpoint_extra["phase"],
             **{k: st[k] for k in "xqvwL"}, time=st["time"], **{"s_" + k: v for k, v in sim.stats.arrays().items()})
""")


def column(dim, method):
    sim, walls = small_column(dim, n=30)
    if method != "jacobi":
        sim = sim.fork(solver=gw.SolverSettings(method=method, tol=1e-3, max_iter=50))
    return sim, walls


@pytest.mark.parametrize("dim,method", [(3, "jacobi"), (2, "jacobi"), (3, "gauss_seidel"), (2, "nesterov")])
def test_restart_in_a_fresh_process_is_bit_identical(dim, method, tmp_path):
    n = 100
    ref, walls = column(dim, method)
    ref.step(n)
    ref.remove_wall(walls["gate"])  # the gate's removal time is part of what a checkpoint keeps
    ref.step(n)
    sim, walls = column(dim, method)
    sim.step(n)
    sim.remove_wall(walls["gate"])
    ckpt = tmp_path / "run.ckpt.h5"
    sim.save_checkpoint(ckpt, extra={"phase": "collapse"})
    out = tmp_path / "restart.npz"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([os.path.join(HERE, ".."), os.environ.get("PYTHONPATH", "")]))
    subprocess.run([sys.executable, "-c", RESTART, str(ckpt), str(out), str(n)], check=True, env=env, timeout=300)
    r = np.load(out)
    st = ref.state.numpy()
    for k in KEYS:
        np.testing.assert_array_equal(r[k], st[k], err_msg=k)
    assert int(r["steps"]) == 2 * n and str(r["extra"]) == "collapse"
    for k, v in ref.stats.arrays().items():
        np.testing.assert_array_equal(r["s_" + k], v, err_msg=k)
    assert ref.stats.contacts[-1] > 5


def test_a_checkpoint_reuses_a_given_model_and_refuses_another(tmp_path):
    sim, _ = small_column(3, n=20)
    sim.step(5)
    sim.save_checkpoint(tmp_path / "a.h5")
    again = gw.Simulation.load_checkpoint(tmp_path / "a.h5", model=sim.model)
    assert again.model is sim.model and again.steps_done == 5 and again.time == sim.time
    assert again.settings.overlap_recovery == 0.0
    pushed = sim.fork(overlap_recovery=0.5)  # the law's settings travel with the checkpoint
    pushed.save_checkpoint(tmp_path / "b.h5")
    assert gw.Simulation.load_checkpoint(tmp_path / "b.h5", model=sim.model).settings.overlap_recovery == 0.5
    other, _ = small_column(3, n=21)
    with pytest.raises(CheckpointError, match="another model"):
        gw.Simulation.load_checkpoint(tmp_path / "a.h5", model=other.model)


def test_truncated_damaged_and_foreign_files_are_refused(tmp_path):
    sim, _ = small_column(2, n=20)
    sim.step(3)
    good = tmp_path / "good.h5"
    sim.save_checkpoint(good)
    data = good.read_bytes()
    cut = tmp_path / "cut.h5"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="truncated or damaged"):
        gw.Simulation.load_checkpoint(cut)
    bad = tmp_path / "bad.h5"
    bad.write_bytes(data)
    with h5py.File(bad, "r+") as f:  # one velocity changed after the checksum was taken
        v = f["state/body_v"][()]
        v[0, 0] += 1.0
        f["state/body_v"][...] = v
    with pytest.raises(CheckpointError, match="checksum"):
        gw.Simulation.load_checkpoint(bad)
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["x"] = np.zeros(3)
    with pytest.raises(CheckpointError, match="not a grainwarp checkpoint"):
        gw.Simulation.load_checkpoint(foreign)
    with pytest.raises(CheckpointError, match="no such file"):
        gw.Simulation.load_checkpoint(tmp_path / "missing.h5")
    text = tmp_path / "text.h5"
    text.write_text("not hdf5")
    with pytest.raises(CheckpointError, match="cannot be read"):
        gw.Simulation.load_checkpoint(text)


def test_saving_over_a_checkpoint_is_atomic(tmp_path, monkeypatch):
    """A save that fails half way leaves the previous checkpoint as it was."""
    from grainwarp import checkpoint

    sim, _ = small_column(3, n=20)
    sim.step(3)
    path = tmp_path / "c.h5"
    sim.save_checkpoint(path)
    before = path.read_bytes()
    sim.step(3)

    def fail(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(checkpoint, "_write_extra", fail)
    with pytest.raises(OSError, match="disk full"):
        sim.save_checkpoint(path)
    assert path.read_bytes() == before
    assert gw.Simulation.load_checkpoint(path).steps_done == 3


SHIPPED = os.path.join(HERE, "data", "checkpoint")


def shipped_reference():
    """The 30-rod column's CPU checkpoint and its CPU states (tests/data/checkpoint/make.py
    writes them; a GPU machine may have no CPU compiler for Warp)."""
    return os.path.join(SHIPPED, "cpu_column.h5"), np.load(os.path.join(SHIPPED, "cpu_column_after.npz"))


def test_the_shipped_cpu_checkpoint_loads_and_goes_on_the_cpu():
    """The file the CUDA test loads still loads here and continues as it did when written
    (a format change that breaks old checkpoints fails here; regenerate with make.py only
    when the trajectory itself is meant to change)."""
    path, ref = shipped_reference()
    sim = gw.Simulation.load_checkpoint(path, device="cpu")
    st = sim.state.numpy()
    for k in "xqvwL":
        np.testing.assert_array_equal(st[k], ref["at_" + k])
    sim.step(20)
    np.testing.assert_allclose(sim.state.numpy()["x"], ref["after_x"], atol=1e-6)


@requires_cuda
def test_a_cpu_checkpoint_loads_on_cuda_and_goes_on():
    """A checkpoint written on the CPU loads on CUDA with the same bits and goes on as the
    CPU run went on (to float32 round-off over 20 steps)."""
    path, ref = shipped_reference()
    gpu = gw.Simulation.load_checkpoint(path, device="cuda:0")
    assert gpu.device.is_cuda
    st = gpu.state.numpy()
    for k in "xqvwL":
        np.testing.assert_array_equal(st[k], ref["at_" + k])
    assert st["time"] == ref["at_time"]
    gpu.step(20)
    after = gpu.state.numpy()
    np.testing.assert_allclose(after["x"], ref["after_x"], atol=1e-5)
    np.testing.assert_allclose(after["v"], ref["after_v"], atol=1e-3)
    assert after["time"] == pytest.approx(float(ref["after_time"]), rel=1e-6)