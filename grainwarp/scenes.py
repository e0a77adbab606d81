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
    line x = L0 on a floor line y = 0; width is not used, density is per unit area.

    shape: any Shape (3D) or Shape2D (2D), or a list of them (a set of statistically
    identical grains, used in turn), instead of the rod family (aspect_ratio, diameter,
    n_spheres are then not used); such grains rain from a lattice of pitch 1.02 of the
    largest bounding diameter at uniformly random orientations."""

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
    shape: object = None

    def grain_shapes(self):
        """The grains' Shapes (3D) or Shape2Ds (2D), as a list."""
        if self.shape is not None:
            want = shapes.Shape if self.dim == 3 else shapes2d.Shape2D
            out = list(self.shape) if isinstance(self.shape, (list, tuple)) else [self.shape]
            for s in out:
                if not isinstance(s, want):
                    raise TypeError(f"shape must be a {want.__name__} (or a list of them) for dim={self.dim}, "
                                    f"got {type(s).__name__}")
            if not out:
                raise ValueError("shape is an empty list")
            return out
        if self.dim == 2:
            if self.aspect_ratio == 1.0:
                return [shapes2d.disk(self.diameter / 2)]
            return [shapes2d.rod_2d(self.aspect_ratio, self.diameter, n_disks=self.n_spheres)]
        if self.aspect_ratio == 1.0:
            return [shapes.sphere(self.diameter / 2)]
        return [shapes.rod(self.aspect_ratio, self.diameter, n_spheres=self.n_spheres)]

    def grain_length(self):
        """Lattice length of one grain: rod length, or the largest bounding diameter."""
        if self.shape is not None:
            return 2.0 * max(s.bounding_radius for s in self.grain_shapes())
        return self.aspect_ratio * self.diameter


def _add_cyclic(b, setup, pos, **orient):
    """Grain k gets template k mod T (T shapes), in one add_grains call per template."""
    ts = [b.add_shape(s, setup.density) for s in setup.grain_shapes()]
    k = np.arange(len(pos))
    for i, t in enumerate(ts):
        sel = k % len(ts) == i
        if sel.any():
            b.add_grains(t, pos[sel], **{key: val[sel] for key, val in orient.items()})


def random_rotations(n: int, rng: np.random.Generator):
    """n uniformly random unit quaternions (x, y, z, w)."""
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def rain_positions_shape(setup: ColumnSetup, rng: np.random.Generator):
    """Grains of any shape (and spheres) on a lattice of horizontal pitch 1.1 and vertical
    pitch 1.02 bounding diameters D, each grain moved by a random horizontal offset of at
    most 0.045 D (so no two can touch whatever their orientation, and no two stand exactly
    on top of each other: a perfect stack of spheres would stand after the gate opens),
    at uniformly random orientations."""
    D = setup.grain_length()
    pitch, dz = 1.1 * D, 1.02 * D
    nx = max(1, int((setup.L0 - 0.01 * D) // pitch))
    ny = max(1, int((setup.width - 0.01 * D) // pitch))
    k = np.arange(setup.n_grains)
    ix, iy, iz = k % nx, (k // nx) % ny, k // (nx * ny)
    x0 = 0.5 * (setup.L0 - nx * pitch) + 0.5 * pitch
    y0 = 0.5 * (setup.width - ny * pitch) + 0.5 * pitch
    jitter = rng.uniform(-0.045 * D, 0.045 * D, (setup.n_grains, 2))
    pos = np.stack([x0 + ix * pitch + jitter[:, 0], y0 + iy * pitch + jitter[:, 1], 0.5 * dz + iz * dz], 1)
    return pos, random_rotations(setup.n_grains, rng)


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
    comes from the flow, not from the start). Disks and general shapes get the lattice of
    `rain_positions_shape` instead (horizontal pitch 1.1 D, random offsets of at most
    0.045 D, angles in [0, 2 pi)). Returns (pos (n, 2), angle (n,))."""
    k = np.arange(setup.n_grains)
    if setup.shape is None and setup.aspect_ratio > 1:
        pitch = 1.02 * setup.grain_length()
        nx = max(1, int((setup.L0 - 0.02 * setup.diameter) // pitch))
        ix, iy = k % nx, k // nx
        x0 = 0.5 * (setup.L0 - nx * pitch) + 0.5 * pitch
        pos = np.stack([x0 + ix * pitch, 0.5 * pitch + iy * pitch], 1)
        return pos, rng.uniform(0, np.pi, setup.n_grains)
    D = setup.grain_length()
    pitch, dy = 1.1 * D, 1.02 * D
    nx = max(1, int((setup.L0 - 0.01 * D) // pitch))
    ix, iy = k % nx, k // nx
    x0 = 0.5 * (setup.L0 - nx * pitch) + 0.5 * pitch
    pos = np.stack([x0 + ix * pitch + rng.uniform(-0.045 * D, 0.045 * D, setup.n_grains), 0.5 * dy + iy * dy], 1)
    return pos, rng.uniform(0, 2 * np.pi, setup.n_grains)


def column_collapse(setup: ColumnSetup):
    """Builder for the column: returns (builder, walls) with walls a dict of wall ids
    (floor, back, side0, side1, gate)."""
    if setup.n_grains < 1:
        raise ValueError(f"n_grains must be >= 1, got {setup.n_grains}")
    room = setup.grain_length() * (1.02 if setup.shape is None and setup.aspect_ratio > 1 else 1.1)
    if setup.L0 < room:
        raise ValueError(f"L0 must hold at least one grain on the rain lattice ({room:g} m), got {setup.L0}")
    if setup.dim not in (2, 3):
        raise ValueError(f"dim must be 2 or 3, got {setup.dim}")
    rng = np.random.default_rng(setup.seed)
    if setup.dim == 2:
        return _column_collapse_2d(setup, rng)
    if setup.width < room:
        raise ValueError(f"width must hold at least one grain length, got {setup.width}")
    b = ModelBuilder(dim=3, mu=setup.mu)
    rods = setup.shape is None and setup.aspect_ratio > 1
    pos, quat = rain_positions(setup, rng) if rods else rain_positions_shape(setup, rng)
    _add_cyclic(b, setup, pos, quat=quat)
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
    pos, angle = rain_positions_2d(setup, rng)
    _add_cyclic(b, setup, pos, angle=angle)
    walls = {
        "floor": b.add_line((0, 1), (0, 0), mu=setup.mu_wall, name="floor"),
        "back": b.add_line((1, 0), (0, 0), mu=setup.mu_wall, name="back"),
        "gate": b.add_line((-1, 0), (setup.L0, 0), mu=setup.mu_wall, name="gate"),
    }
    return b, walls
