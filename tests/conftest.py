"""Shared fixtures and scene helpers. Helpers that take `dim` build the same scene in 2D
(disks, lines, angles) or 3D (spheres, planes, quaternions), so that a test written once
checks both dimensions."""

import os

import numpy as np
import pytest

import grainwarp as gw
from grainwarp import shapes2d
from grainwarp.scenes import ColumnSetup, column_collapse

G = 9.81
DIMS = pytest.mark.parametrize("dim", [3, 2], ids=["3d", "2d"])
FCLIB = os.path.join(os.path.dirname(__file__), "data", "fclib")  # shipped: tests/data/README.md


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


def has_cuda():
    import warp as wp

    return wp.get_cuda_device_count() > 0


requires_cuda = pytest.mark.skipif(not has_cuda(), reason="no CUDA device")


def doc_script(rel: str):
    """A script of the repository's docs/ (not a package), loaded as a module from its path
    relative to the repository root, e.g. "docs/bench/residual_where.py"."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location(Path(rel).stem, Path(__file__).resolve().parents[1] / rel)
    m = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(m)
    return m


def flat_clump(radii=(0.006, 0.004, 0.005), spread=0.03):
    """Three unequal spheres in a wide triangle, bottoms on one plane (z = 0 of the shape
    frame): the centre of mass is off the centroid of the contacts (coupled W) but far
    enough inside the base that the clump cannot tip on inclines up to 45 degrees."""
    r = np.asarray(radii)
    ang = np.deg2rad([90.0, 210.0, 330.0])
    c = np.stack([spread * np.cos(ang), spread * np.sin(ang), r], 1)
    return gw.shapes.Shape(c, r, name="flat3")


def posed_clump():
    """An asymmetric three-sphere grain placed at pos (1, 2, 3) with a turned quat:
    (model, shape, the world sphere centres expected, float64)."""
    from grainwarp.model import quat_rotate_np

    c = np.array([[0.0, 0, 0], [0.02, 0.02, 0.0], [0.0, 0.0, 0.03]])
    shape = gw.shapes.Shape(c, np.array([0.01, 0.007, 0.005]))
    b = gw.ModelBuilder()
    t = b.add_shape(shape, 1000.0)
    q = np.array([0.1, 0.2, 0.3, 0.9])
    b.add_grain(t, (1.0, 2.0, 3.0), quat=q)
    expect = np.array([1.0, 2.0, 3.0]) + quat_rotate_np(np.tile(q / np.linalg.norm(q), (3, 1)), c)
    return b.finalize("cpu"), shape, expect


def flat_pair(r=(0.006, 0.004), spread=0.02):
    """Two unequal disks whose bottoms touch y = 0: the centre of mass is off the middle of
    the contacts, so W_nt != 0 (a coupled 2D contact problem)."""
    r = np.asarray(r)
    return shapes2d.disk_cluster(np.stack([[-spread, spread], r], 1), r, name="flat2")


def flat_grain(dim):
    """A grain resting on several spheres (disks) with a coupled contact block."""
    return flat_clump() if dim == 3 else flat_pair()


def ball(dim, r):
    return gw.shapes.sphere(r) if dim == 3 else shapes2d.disk(r)


def rod(dim, aspect, d, n):
    return gw.shapes.rod(aspect, d, n_spheres=n) if dim == 3 else shapes2d.rod_2d(aspect, d, n_disks=n)


def vec(dim, along, up):
    """A vector with component `along` on x and `up` on the vertical axis (z or y)."""
    return (along, 0.0, up) if dim == 3 else (along, up)


def add_wall(b, normal, point=None, mu=0.0, **kw):
    """A plane (3D) or line (2D) given by dim-sized normal and point."""
    add = b.add_plane if b.dim == 3 else b.add_line
    return add(normal, point if point is not None else np.zeros(b.dim), mu=mu, **kw)


def add_floor(b, mu=0.0):
    return add_wall(b, vec(b.dim, 0.0, 1.0), mu=mu)


def single_on_floor(dim, shape, mu=0.5, height=0.0, density=2500.0):
    b = gw.ModelBuilder(dim=dim, mu=mu)
    t = b.add_shape(shape, density)
    b.add_grain(t, vec(dim, 0.0, height))
    add_floor(b, mu)
    return b.finalize("cpu")


def small_column(dim=3, n=60, capacity=None, tol=1e-3, max_iter=50, stop="change"):
    """The main job's column, small, with its solver settings (the quick change test)."""
    setup = ColumnSetup(n_grains=n, diameter=0.005, L0=0.05 if dim == 3 else 0.08, width=0.032, dim=dim)
    b, walls = column_collapse(setup)
    model = b.finalize("cpu")
    sim = gw.Simulation(model, dt=2e-4, solver=gw.SolverSettings(tol=tol, max_iter=max_iter, stop=stop),
                        capacity=capacity)
    return sim, walls


def height(sim):
    """The vertical coordinate of every body (z in 3D, y in 2D)."""
    return sim.state.numpy()["x"][:, -1]


def settling_pile(dim, rng, tol=1e-5, mu=0.5):
    """Spheres (disks) and rods on a jittered lattice in a box, with random spins and
    velocities: a small pile that falls, collides and settles (grain-grain friction mu)."""
    b = gw.ModelBuilder(dim=dim, mu=mu)
    ts = b.add_shape(ball(dim, 0.005), 2500.0)
    tr = b.add_shape(rod(dim, 2.5, 0.008, 3), 2500.0)
    grid = (np.arange(3), np.arange(3), np.arange(4)) if dim == 3 else (np.arange(4), np.arange(6))
    pos = np.stack(np.meshgrid(*grid, indexing="ij"), -1).reshape(-1, dim) * 0.024
    pos = pos + 0.0125 + rng.uniform(-0.001, 0.001, pos.shape)
    side = 0.073 if dim == 3 else 0.097
    for i, p in enumerate(pos):
        pose = dict(quat=rng.normal(size=4)) if dim == 3 else dict(angle=rng.uniform(0, np.pi))
        b.add_grain(ts if i % 2 else tr, p, vel=rng.normal(scale=0.1, size=dim), **pose)
    add_floor(b, mu=0.5)
    for axis in range(dim - 1):
        n = np.zeros(dim)
        n[axis] = 1
        add_wall(b, n, mu=0.3)
        add_wall(b, -n, n * side, mu=0.3)
    return gw.Simulation(b.finalize("cpu"), dt=2e-4, solver=gw.SolverSettings(tol=tol, max_iter=300, stop="change"))
