"""Opening a run's HDF5 file, whatever state its writer left it in (`grainwarp.io`)."""

from __future__ import annotations

import os

import h5py


def open_existing(path, error: type = OSError, label: str = "file") -> h5py.File:
    """Open an HDF5 file for reading, or raise `error` naming it (`label` first): a missing
    file, or one that is not readable as HDF5 (truncated or damaged)."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise error(f"{label} {path!r}: no such file")
    try:
        return h5py.File(path, "r")
    except OSError as e:
        raise error(f"{label} {path!r} cannot be read as HDF5 (truncated or damaged?): {e}") from None


def open_run(path: str) -> h5py.File:
    """Open a run's file for reading: a complete or interrupted one, or the partial file
    of a run that was killed (still marked as open for writing: read in SWMR mode)."""
    try:
        return h5py.File(path, "r")
    except OSError:
        return h5py.File(path, "r", swmr=True, locking=False)
