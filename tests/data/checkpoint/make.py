"""Writes the CPU checkpoint the cross-device test loads on CUDA (a GPU machine may have no
CPU compiler for Warp, so the CPU side is made here and shipped):

    python tests/data/checkpoint/make.py

cpu_column.h5: the 30-rod 3D column of tests/conftest.small_column after 20 steps on the
CPU; cpu_column_after.npz: its state at that checkpoint and 20 CPU steps later."""

import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", ".."))  # tests/, for conftest
from conftest import small_column  # noqa: E402

KEYS = ("x", "q", "v", "w", "L")

if __name__ == "__main__":
    sim, _ = small_column(3, n=30)
    sim.step(20)
    sim.save_checkpoint(os.path.join(HERE, "cpu_column.h5"))
    at = sim.state.numpy()
    sim.step(20)
    after = sim.state.numpy()
    np.savez(os.path.join(HERE, "cpu_column_after.npz"), **{"at_" + k: at[k] for k in KEYS},
             **{"after_" + k: after[k] for k in KEYS}, at_time=at["time"], after_time=after["time"])
    print("wrote", HERE)
