"""Ready-made scenes: the column-collapse set-up."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import shapes, shapes2d
from .builder import ModelBuilder
from .model import quat_mul_np


@dataclass
class ColumnSetup:
    """Geometry of a column collapse in a channel (x: flow, y: across, z: up).

    The column fills 0 <= x <= L0 between side walls y = 0 and y = width, behind a gate at
    x = L0, on a floor z = 0. Lengths are in metres.

    dim = 2: the planar column (x: flow, y: up) of 2D rods (disks in a row) behind a gate
    line x = L0 on a floor line y = 0; width is not used, density is per unit area."""

    n_grains: int = 300
    aspect_ratio: float = 3.0
    diameter: float = 0.01
    n_spheres: int = 3
    L0: float = 0.06
    width: float = 0.04
    density: float = 2500.0
    mu: float = 0.4
    mu_wall: float = 0.4
    seed: int = 0
    dim: int = 3


def rain_positions(setup: ColumnSetup, rng: np.random.Generator):
    """Grains on a loose lattice above the floor of the column box: horizontal layers,
    random azimuth and a tilt of at most 5 degrees, so no two start in contact."""
    d = setup.diameter
    length = setup.aspect_ratio * d
    pitch = 1.02 * length  # a lattice cell holds one grain of any azimuth
    nx = max(1, int((setup.L0 - 0.02 * d) // pitch))
    ny = max(1, int((setup.width - 0.02 * d) // pitch))
    tilt = np.deg2rad(5.0)
    dz = 1.05 * (d + length * np.sin(tilt))
    k = np.arange(setup.n_grains)
    ix, iy, iz = k % nx, (k // nx) % ny, k // (nx * ny)
    # centre the lattice in the box
    x0 = 0.5 * (setup.L0 - nx * pitch) + 0.5 * pitch
    y0 = 0.5 * (setup.width - ny * pitch) + 0.5 * pitch
    pos = np.stack([x0 + ix * pitch, y0 + iy * pitch, 0.6 * dz + iz * dz], 1)
    phi = rng.uniform(0, 2 * np.pi, setup.n_grains)
    psi = rng.uniform(-tilt, tilt, setup.n_grains)
    # rotate the rod axis (x) by tilt psi about y, then azimuth phi about z
    qz = np.stack([np.zeros_like(phi), np.zeros_like(phi), np.sin(phi / 2), np.cos(phi / 2)], 1)
    qy = np.stack([np.zeros_like(psi), np.sin(psi / 2), np.zeros_like(psi), np.cos(psi / 2)], 1)
    quat = quat_mul_np(qz, qy)
    return pos, quat


def rain_positions_2d(setup: ColumnSetup, rng: np.random.Generator):
    """Planar grains on a square lattice of pitch 1.02 grain lengths above the floor, at
    uniformly random angles in [0, pi) (a random-angle lattice, so that the deposit's order
    comes from the flow, not from the start). Returns (pos (n, 2), angle (n,))."""
    pitch = 1.02 * setup.aspect_ratio * setup.diameter
    nx = max(1, int((setup.L0 - 0.02 * setup.diameter) // pitch))
    k = np.arange(setup.n_grains)
    ix, iy = k % nx, k // nx
    x0 = 0.5 * (setup.L0 - nx * pitch) + 0.5 * pitch
    pos = np.stack([x0 + ix * pitch, 0.5 * pitch + iy * pitch], 1)
    return pos, rng.uniform(0, np.pi, setup.n_grains)


def column_collapse(setup: ColumnSetup):
    """Builder for the column: returns (builder, walls) with walls a dict of wall ids
    (floor, back, side0, side1, gate)."""
    if setup.n_grains < 1:
        raise ValueError(f"n_grains must be >= 1, got {setup.n_grains}")
    if setup.L0 < setup.aspect_ratio * setup.diameter * 1.02:
        raise ValueError(f"L0 must hold at least one grain length ({setup.aspect_ratio * setup.diameter * 1.02:g} m), got {setup.L0}")
    if setup.dim not in (2, 3):
        raise ValueError(f"dim must be 2 or 3, got {setup.dim}")
    rng = np.random.default_rng(setup.seed)
    if setup.dim == 2:
        return _column_collapse_2d(setup, rng)
    if setup.width < setup.aspect_ratio * setup.diameter * 1.02:
        raise ValueError(f"width must hold at least one grain length, got {setup.width}")
    b = ModelBuilder(dim=3, mu=setup.mu)
    if setup.aspect_ratio == 1.0:
        shape = shapes.sphere(setup.diameter / 2)
    else:
        shape = shapes.rod(setup.aspect_ratio, setup.diameter, n_spheres=setup.n_spheres)
    t = b.add_shape(shape, setup.density)
    pos, quat = rain_positions(setup, rng)
    b.add_grains(t, pos, quat)
    walls = {
        "floor": b.add_plane((0, 0, 1), (0, 0, 0), mu=setup.mu_wall, name="floor"),
        "back": b.add_plane((1, 0, 0), (0, 0, 0), mu=setup.mu_wall, name="back"),
        "side0": b.add_plane((0, 1, 0), (0, 0, 0), mu=setup.mu_wall, name="side0"),
        "side1": b.add_plane((0, -1, 0), (0, setup.width, 0), mu=setup.mu_wall, name="side1"),
        "gate": b.add_plane((-1, 0, 0), (setup.L0, 0, 0), mu=setup.mu_wall, name="gate"),
    }
    return b, walls


def _column_collapse_2d(setup: ColumnSetup, rng):
    b = ModelBuilder(dim=2, mu=setup.mu)
    if setup.aspect_ratio == 1.0:
        shape = shapes2d.disk(setup.diameter / 2)
    else:
        shape = shapes2d.rod_2d(setup.aspect_ratio, setup.diameter, n_disks=setup.n_spheres)
    t = b.add_shape(shape, setup.density)
    pos, angle = rain_positions_2d(setup, rng)
    b.add_grains(t, pos, angle=angle)
    walls = {
        "floor": b.add_line((0, 1), (0, 0), mu=setup.mu_wall, name="floor"),
        "back": b.add_line((1, 0), (0, 0), mu=setup.mu_wall, name="back"),
        "gate": b.add_line((-1, 0), (setup.L0, 0), mu=setup.mu_wall, name="gate"),
    }
    return b, walls
