"""Opening a run's HDF5 file, whatever state its writer left it in (`grainwarp.io`)."""

from __future__ import annotations

import h5py


def open_run(path: str) -> h5py.File:
    """Open a run's file for reading: a complete or interrupted one, or the partial file
    of a run that was killed (still marked as open for writing: read in SWMR mode)."""
    try:
        return h5py.File(path, "r")
    except OSError:
        return h5py.File(path, "r", swmr=True, locking=False)
