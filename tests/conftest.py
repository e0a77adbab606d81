import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import grainwarp as gw  # noqa: E402


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


def has_cuda():
    import warp as wp

    return wp.get_cuda_device_count() > 0


requires_cuda = pytest.mark.skipif(not has_cuda(), reason="no CUDA device")


def flat_clump(radii=(0.006, 0.004, 0.005), spread=0.03):
    """Three unequal spheres in a wide triangle, bottoms on one plane (z = 0 of the shape
    frame): the centre of mass is off the centroid of the contacts (coupled W) but far
    enough inside the base that the clump cannot tip on inclines up to 45 degrees."""
    r = np.asarray(radii)
    ang = np.deg2rad([90.0, 210.0, 330.0])
    c = np.stack([spread * np.cos(ang), spread * np.sin(ang), r], 1)
    return gw.shapes.Shape(c, r, name="flat3")
