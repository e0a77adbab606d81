"""Ready-made scenes: the column-collapse set-up."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import shapes, shapes2d
from .builder import ModelBuilder
from .model import quat_mul_np

RAIN_TILT = np.deg2rad(5.0)  # rad: how far a rained rod may turn from the orientation asked for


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
    largest bounding diameter at uniformly random orientations.

    orientation (rods): how they rain. "lying": horizontal, random azimuth (3D default);
    "flow": lying along the flow (x); "across": lying across it (y, 3D); "standing":
    upright; each within 5 degrees. "isotropic": uniformly random (2D default). "given":
    axes in the plane of the flow (2D: the plane; 3D: x-z, azimuth within 5 degrees of it)
    at angles theta from the flow drawn from P(theta) = (1 + A cos 2(theta - T)) / pi on
    [0, pi), A = orientation_a in [0, 1], T = orientation_theta in degrees (the density the
    main job fits, `analysis.fit_orientation`), on the isotropic start's lattice. None:
    the dimension's default.

    size_spread (rod family and spheres, or one given shape): grain sizes spread uniformly
    over [1 - w, 1 + w] times diameter (and length, at the same aspect ratio; a given shape
    scaled as a whole, `Shape.scaled`), in size_classes classes of equal width (one template
    each, at the class's middle size), each grain's class drawn at random; the rain lattice
    is that of the largest class. 0: one size.

    rain: "lattice" (default): the grains start on the lattices above, a cell as wide as a
    grain's longest extent each (for long rods in 3D a rain many times taller than the
    column); "random": the same orientations, the grains placed one by one at random in a
    box sized for the solid fraction rain_fraction (`rain.random_rain`), none touching;
    "packed": already packed on a lattice of the grains' own boxes, rods exactly along
    the flow, across it or standing (`packed_positions`), for large columns."""

    n_grains: int = 300
    aspect_ratio: float = 3.0
    diameter: float = 0.01
    n_spheres: int = 3
    L0: float = 0.06
    width: float = 0.04
    density: float = 2500.0
    mu: float = 0.4
    mu_wall: float = 0.4
    mu_r: float = 0.0  # grain-grain rolling resistance
    mu_r_wall: float = 0.0  # grain-wall rolling resistance (every wall)
    seed: int = 0
    dim: int = 3
    shape: object = None
    orientation: str | None = None
    orientation_a: float = 0.0  # orientation "given": A of P(theta) = (1 + A cos 2(theta - T)) / pi
    orientation_theta: float = 0.0  # orientation "given": T, degrees
    size_spread: float = 0.0
    size_classes: int = 8
    floor: str = "smooth"  # "glued": a layer of fixed spheres (disks) on the floor (`glued_floor`)
    floor_grain: float | None = None  # the glued spheres' diameter (None: diameter)
    floor_length: float | None = None  # the glued layer's length along x from the back wall (None: 12 L0)
    gate: str = "instant"  # "lift": a plate of fixed spheres to be lifted (`gate_plate`) instead of the gate plane
    rain: str = "lattice"  # "random": each grain's orientation as on the lattice, its place drawn at random (`rain`); "packed"
    rain_fraction: float = 0.25  # rain "random": the solid fraction the rain's box is first sized for

    ORIENTATIONS = ("lying", "flow", "across", "standing", "isotropic", "given")

    def rod_orientation(self) -> str:
        o = self.orientation or ("lying" if self.dim == 3 else "isotropic")
        if o not in self.ORIENTATIONS or (self.dim == 2 and o == "across"):
            valid = [x for x in self.ORIENTATIONS if self.dim == 3 or x != "across"]
            raise ValueError(f"orientation must be one of {valid} in {self.dim}D, got {o!r}")
        return o

    def given_angles(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """n angles in [0, pi) from P(theta) = (1 + A cos 2(theta - T)) / pi (orientation
        "given"), by rejection from the uniform density."""
        A, T = float(self.orientation_a), np.deg2rad(float(self.orientation_theta))
        if not 0.0 <= A <= 1.0:
            raise ValueError(f"orientation_a must lie in [0, 1] (a density), got {self.orientation_a!r}")
        out = np.empty(0)
        while len(out) < n:
            th = rng.uniform(0.0, np.pi, 2 * n)
            keep = rng.uniform(0.0, 1.0 + A, 2 * n) < 1.0 + A * np.cos(2.0 * (th - T))
            out = np.concatenate([out, th[keep]])
        return out[:n]

    def size_scales(self) -> np.ndarray:
        """The size classes' scale factors (one 1.0 without a spread)."""
        w = float(self.size_spread)
        if not 0.0 <= w <= 0.5:
            raise ValueError(f"size_spread must lie in [0, 0.5], got {self.size_spread!r}")
        if w == 0.0:
            return np.ones(1)
        if isinstance(self.shape, (list, tuple)) and len(self.shape) != 1:
            raise ValueError(f"size_spread scales one shape (or the rod family and spheres, shape=None); got a list "
                             f"of {len(self.shape)} shapes")
        k = int(self.size_classes)
        if k != self.size_classes or not 1 <= k <= 64:
            raise ValueError(f"size_classes must be an integer in [1, 64], got {self.size_classes!r}")
        return 1.0 - w + (2.0 * np.arange(k) + 1.0) * w / k

    def grain_shapes(self):
        """The grains' Shapes (3D) or Shape2Ds (2D), as a list (one per size class)."""
        scales = self.size_scales()
        if len(scales) > 1:
            from dataclasses import replace

            if self.shape is not None:  # one given shape: scaled copies (its size is its own, not diameter's)
                one = replace(self, size_spread=0.0).grain_shapes()[0]
                return [one.scaled(f) for f in scales]
            return [replace(self, size_spread=0.0, diameter=self.diameter * f).grain_shapes()[0] for f in scales]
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
        return self.aspect_ratio * self.max_diameter()

    def lattice_room(self):
        """The least L0 (and 3D channel width, but see `width_room`) that holds one grain on
        the rain lattice."""
        return self.grain_length() * (1.02 if self.shape is None and self.aspect_ratio > 1 else 1.1)

    def _rods_in_flow_plane(self) -> bool:
        """3D rods raining with their axes in the flow plane (orientation "given")."""
        return self.dim == 3 and self.shape is None and self.aspect_ratio > 1 and self.rod_orientation() == "given"

    def monolayer(self) -> bool:
        """A 3D channel too narrow for a rod's length, of rods raining with their axes in
        the flow plane: one row of rods, centred across the channel (a slab one grain
        thick, the 3D twin of a 2D column)."""
        return self._rods_in_flow_plane() and self.width < self.lattice_room()

    def width_room(self):
        """The least 3D channel width that holds one grain on the rain lattice: a rod's
        length, or for rods raining in the flow plane the width of the largest one turned
        by the rain's azimuth (RAIN_TILT), plus 5 % (`monolayer`)."""
        if self._rods_in_flow_plane():
            d = self.max_diameter()
            return 1.05 * (d + self.aspect_ratio * d * np.sin(RAIN_TILT))
        return self.lattice_room()

    def max_diameter(self):
        """The largest size class's diameter (the rain lattice's)."""
        return self.diameter * float(self.size_scales().max())


def glued_floor(setup: ColumnSetup) -> tuple:
    """(positions (n, dim), radius) of a rough floor: spheres (2D: disks) of diameter
    floor_grain glued on the floor from the back wall to floor_length, on a triangular
    lattice of pitch floor_grain across the channel (2D: a row), each moved along the floor
    by up to 0.15 of its diameter and sunk into it by up to 0.3 (a random bed; drawn from
    its own stream of the seed, so the rain is that of the smooth floor, lifted by one
    floor grain)."""
    d = setup.floor_grain or setup.diameter
    r = 0.5 * d
    length = setup.floor_length or 12.0 * setup.L0
    rng = np.random.default_rng([setup.seed, 7])
    nx = max(1, int(np.floor((length - d) / d)) + 1)
    if setup.dim == 2:
        x = r + d * np.arange(nx) + rng.uniform(-0.15, 0.15, nx) * d
        return np.stack([x, r - rng.uniform(0.0, 0.3, nx) * d], 1), r
    dy = d * np.sqrt(3.0) / 2.0
    ny = max(1, int(np.floor((setup.width - d) / dy)) + 1)
    ix, iy = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    x = r + d * (ix + 0.5 * (iy % 2)) + rng.uniform(-0.15, 0.15, ix.shape) * d
    y = r + dy * iy + rng.uniform(-0.15, 0.15, ix.shape) * d
    y = np.clip(y, r, setup.width - r)
    z = r - rng.uniform(0.0, 0.3, ix.shape) * d
    return np.stack([x.ravel(), y.ravel(), z.ravel()], 1), r


def _add_floor_grains(b, setup):
    """The glued floor's fixed grains, after the column's (the free grains keep their ids)."""
    if setup.floor == "smooth":
        return
    if setup.floor != "glued":
        raise ValueError(f"floor must be 'smooth' or 'glued', got {setup.floor!r}")
    pos, r = glued_floor(setup)
    shape = shapes.sphere(r) if setup.dim == 3 else shapes2d.disk(r)
    shape.name = "floor"
    t = b.add_shape(shape, setup.density)
    b.add_grains(t, pos, fixed=True)


GATE_MASS = 1e-9  # the gate plate's spheres: their density over the grains' (no weight in kinetic energies)


def gate_plate(setup: ColumnSetup, top: float) -> tuple:
    """(positions, radius) of a lifted gate: spheres (2D: disks) of half the largest grain
    diameter on a square lattice of pitch their radius (their surface ripples by 3 % of
    it), one layer at x = L0 + r, across the channel, from the floor to `top`."""
    r = 0.25 * setup.max_diameter()
    zs = np.arange(r, top + r, r)
    if setup.dim == 2:
        return np.stack([np.full(len(zs), setup.L0 + r), zs], 1), r
    ys = np.arange(r, setup.width - r + 1e-12, r)
    yy, zz = np.meshgrid(ys, zs, indexing="ij")
    return np.stack([np.full(yy.size, setup.L0 + r), yy.ravel(), zz.ravel()], 1), r


def _add_gate(b, setup, pos, walls, wm):
    """The gate: a plane (instant) or a plate of fixed spheres to lift (walls["gate_bodies"])."""
    if setup.gate == "instant":
        if setup.dim == 3:
            walls["gate"] = b.add_plane((-1, 0, 0), (setup.L0, 0, 0), name="gate", **wm)
        else:
            walls["gate"] = b.add_line((-1, 0), (setup.L0, 0), name="gate", **wm)
        return
    if setup.gate != "lift":
        raise ValueError(f"gate must be 'instant' or 'lift', got {setup.gate!r}")
    plate, r = gate_plate(setup, float(pos[:, -1].max()) + setup.grain_length())
    shape = shapes.sphere(r) if setup.dim == 3 else shapes2d.disk(r)
    shape.name = "gate"
    t = b.add_shape(shape, setup.density * GATE_MASS)
    walls["gate_bodies"] = [int(i) for i in b.add_grains(t, plate, fixed=True)]


def _lift(setup) -> float:
    """How far the rain starts above the smooth floor's: one floor grain on a glued floor."""
    return (setup.floor_grain or setup.diameter) if setup.floor == "glued" else 0.0


def grain_classes(setup, n: int, rng=None) -> np.ndarray:
    """Grain k's template: k mod T (T shapes), or with a size spread a size class drawn at
    random (rng)."""
    T = len(setup.grain_shapes())
    return rng.integers(0, T, n) if setup.size_spread > 0 else np.arange(n) % T


def _add_cyclic(b, setup, pos, rng=None, classes=None, **orient):
    """Grain k gets template classes[k] (default `grain_classes`), in one add_grains call
    per template."""
    ts = [b.add_shape(s, setup.density) for s in setup.grain_shapes()]
    k = grain_classes(setup, len(pos), rng) if classes is None else classes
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
    """Rods on a loose lattice above the floor of the column box, so no two start in
    contact: lying (horizontal layers, random azimuth, or along the flow, or across it) or
    standing, within a tilt of 5 degrees; or isotropic (a cubic lattice of pitch 1.02 rod
    lengths, uniformly random orientations). `ColumnSetup.orientation`."""
    o = setup.rod_orientation()
    if o == "isotropic":
        return rain_positions_shape(setup, rng)
    if o == "given":  # the isotropic lattice, axes at the drawn angles in the x-z plane
        pos, _ = rain_positions_shape(setup, rng)
        if setup.monolayer():  # one row across the channel, every centre on its mid-plane
            pos[:, 1] = 0.5 * setup.width
        psi = -setup.given_angles(len(pos), rng)  # the rod axis (x) turned about y to (cos t, 0, sin t)
        phi = RAIN_TILT * rng.uniform(-1.0, 1.0, len(pos))
        qz = np.stack([np.zeros_like(phi), np.zeros_like(phi), np.sin(phi / 2), np.cos(phi / 2)], 1)
        qy = np.stack([np.zeros_like(psi), np.sin(psi / 2), np.zeros_like(psi), np.cos(psi / 2)], 1)
        return pos, quat_mul_np(qz, qy)
    d = setup.max_diameter()
    length = setup.aspect_ratio * d
    tilt = RAIN_TILT
    pitch = 1.02 * length  # a lattice cell holds one grain of any azimuth
    dz = 1.05 * (d + length * np.sin(tilt))
    if o == "standing":
        pitch, dz = 1.1 * (d + length * np.sin(tilt)), 1.02 * length + 1.05 * d
    nx = max(1, int((setup.L0 - 0.02 * d) // pitch))
    ny = max(1, int((setup.width - 0.02 * d) // pitch))
    k = np.arange(setup.n_grains)
    ix, iy, iz = k % nx, (k // nx) % ny, k // (nx * ny)
    # centre the lattice in the box
    x0 = 0.5 * (setup.L0 - nx * pitch) + 0.5 * pitch
    y0 = 0.5 * (setup.width - ny * pitch) + 0.5 * pitch
    pos = np.stack([x0 + ix * pitch, y0 + iy * pitch, 0.6 * dz + iz * dz], 1)
    if o == "standing":
        pos[:, 2] = 0.5 * dz + iz * dz
    phi = rng.uniform(0, 2 * np.pi, setup.n_grains)
    psi = rng.uniform(-tilt, tilt, setup.n_grains)
    if o in ("flow", "across"):  # the azimuth within the tilt of its axis, either way along it
        phi = 0.5 * np.pi * (o == "across") + rng.uniform(-tilt, tilt, setup.n_grains) + np.pi * rng.integers(0, 2, setup.n_grains)
    if o == "standing":
        psi = -0.5 * np.pi + psi  # the rod axis (x) turned up to z, then tilted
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
        o = setup.rod_orientation()
        d, length, tilt = setup.max_diameter(), setup.grain_length(), RAIN_TILT
        pitch = dy = 1.02 * length
        if o in ("lying", "flow"):
            dy = 1.05 * (d + length * np.sin(tilt))
        elif o == "standing":
            pitch, dy = 1.1 * (d + length * np.sin(tilt)), 1.02 * length + 1.05 * d
        nx = max(1, int((setup.L0 - 0.02 * d) // pitch))
        ix, iy = k % nx, k // nx
        x0 = 0.5 * (setup.L0 - nx * pitch) + 0.5 * pitch
        pos = np.stack([x0 + ix * pitch, 0.5 * dy + iy * dy], 1)
        if o == "isotropic":
            return pos, rng.uniform(0, np.pi, setup.n_grains)
        if o == "given":
            return pos, setup.given_angles(setup.n_grains, rng)
        base = 0.5 * np.pi if o == "standing" else 0.0
        return pos, base + rng.uniform(-tilt, tilt, setup.n_grains)
    D = setup.grain_length()
    pitch, dy = 1.1 * D, 1.02 * D
    nx = max(1, int((setup.L0 - 0.01 * D) // pitch))
    ix, iy = k % nx, k // nx
    x0 = 0.5 * (setup.L0 - nx * pitch) + 0.5 * pitch
    pos = np.stack([x0 + ix * pitch + rng.uniform(-0.045 * D, 0.045 * D, setup.n_grains), 0.5 * dy + iy * dy], 1)
    return pos, rng.uniform(0, 2 * np.pi, setup.n_grains)


PACKED_GAP = 0.02  # rain "packed": the gap between neighbours, in the largest grain diameter


def packed_positions(setup: ColumnSetup, rng: np.random.Generator):
    """Rain "packed": the grains start packed on a lattice whose cell is a grain's own box
    in its orientation, with gaps of PACKED_GAP largest diameters (for large columns: no
    fall, a short settling). Rods lie exactly along the flow (x) or across it (y, 3D) or
    stand (orientation "flow", "across" or "standing"; no tilt); spheres and disks sit on
    a cubic (square) lattice. Each row along x is shifted by a random fraction of half a
    cell, and in 3D every other layer by half a cell across, so that no layer stands
    exactly on the one below (a perfect stack would stand after the gate opens). Every array is built at once. Returns (pos, quat) in 3D, (pos,
    angle) in 2D, the first layer on the floor (the glued floor's lift is added by the
    caller)."""
    rods = setup.shape is None and setup.aspect_ratio > 1
    if setup.shape is not None:
        raise ValueError("rain 'packed' places rods, spheres or disks (the rod family), not a given shape; use "
                         "rain 'lattice' or 'random'")
    d = setup.max_diameter()
    length = setup.aspect_ratio * d
    o = setup.rod_orientation() if rods else "flow"
    if setup.dim == 2 and o == "lying":  # in the plane, lying is along the flow
        o = "flow"
    if o not in ("flow", "across", "standing"):
        raise ValueError(f"rain 'packed' needs the rods' orientation 'flow', 'across' or 'standing' (an axis of the "
                         f"lattice), got {o!r}")
    g = 1.0 + PACKED_GAP
    box = {"flow": (length, d, d), "across": (d, length, d), "standing": (d, d, length)}[o]
    if setup.dim == 2:
        box = (box[0], box[2])
    pitch = g * np.asarray(box)
    n = setup.n_grains
    room = setup.L0 - 0.5 * pitch[0] - PACKED_GAP * d  # the rows' random shift needs half a cell
    nx = int(room // pitch[0])
    if nx < 1:
        raise ValueError(f"rain 'packed': L0 = {setup.L0:g} m holds no row of grains of {pitch[0]:g} m with its "
                         f"shift (at least {1.5 * pitch[0] + PACKED_GAP * d:g} m)")
    k = np.arange(n)
    if setup.dim == 2:
        ix, iz = k % nx, k // nx
        shift = rng.uniform(0.0, 0.5 * pitch[0], int(iz.max()) + 1)[iz]
        pos = np.stack([PACKED_GAP * d + (ix + 0.5) * pitch[0] + shift, (iz + 0.5) * pitch[1]], 1)
        return pos, np.full(n, 0.5 * np.pi if o == "standing" else 0.0)
    ny = int((setup.width - PACKED_GAP * d - 0.5 * pitch[1]) // pitch[1])  # with odd layers half a cell over
    if ny < 1:
        raise ValueError(f"rain 'packed': width = {setup.width:g} m holds no grain of {pitch[1]:g} m across with "
                         f"the odd layers' offset (at least {1.5 * pitch[1] + PACKED_GAP * d:g} m)")
    ix, iy, iz = k % nx, (k // nx) % ny, k // (nx * ny)
    rows = int(iz.max() + 1) * ny
    shift = rng.uniform(0.0, 0.5 * pitch[0], rows)[iz * ny + iy]
    y0 = 0.5 * (setup.width - (ny + 0.5) * pitch[1]) + 0.5 * pitch[1] * (iz % 2)  # bricks: no column of grains
    pos = np.stack([PACKED_GAP * d + (ix + 0.5) * pitch[0] + shift, y0 + (iy + 0.5) * pitch[1],
                    (iz + 0.5) * pitch[2]], 1)
    half = np.sqrt(0.5)
    q = {"flow": (0.0, 0.0, 0.0, 1.0), "across": (0.0, 0.0, half, half), "standing": (0.0, -half, 0.0, half)}[o]
    return pos, np.tile(q, (n, 1))


def _rain_places(setup, pos, turns, lo, hi, rng):
    """(pos, classes): the lattice's positions and classes left to `_add_cyclic` (rain
    "lattice"), or the grains' classes drawn and their places drawn at random (rain
    "random", `rain.random_rain`) with the lattice's orientations."""
    if setup.rain in ("lattice", "packed"):
        return pos, None
    if setup.rain != "random":
        raise ValueError(f"rain must be 'lattice', 'random' or 'packed', got {setup.rain!r}")
    from .rain import random_rain

    classes = grain_classes(setup, len(pos), rng)
    return random_rain(setup.grain_shapes(), classes, turns, lo, hi, float(setup.rain_fraction), rng,
                       gap=0.02 * setup.max_diameter()), classes


def column_collapse(setup: ColumnSetup):
    """Builder for the column: returns (builder, walls) with walls a dict of wall ids
    (floor, back, side0, side1, gate)."""
    if setup.n_grains < 1:
        raise ValueError(f"n_grains must be >= 1, got {setup.n_grains}")
    room = setup.lattice_room()
    if setup.L0 < room:
        raise ValueError(f"L0 must hold at least one grain on the rain lattice ({room:g} m), got {setup.L0}")
    if setup.dim not in (2, 3):
        raise ValueError(f"dim must be 2 or 3, got {setup.dim}")
    rng = np.random.default_rng(setup.seed)
    if setup.dim == 2:
        return _column_collapse_2d(setup, rng)
    if setup.width < setup.width_room():
        raise ValueError(f"width must hold one grain on the rain lattice ({setup.width_room():g} m), got {setup.width}")
    b = ModelBuilder(dim=3, mu=setup.mu, mu_r=setup.mu_r)
    wm = dict(mu=setup.mu_wall, mu_r=setup.mu_r_wall)
    rods = setup.shape is None and setup.aspect_ratio > 1
    if setup.rain == "packed":
        pos, quat = packed_positions(setup, rng)
    else:
        pos, quat = rain_positions(setup, rng) if rods else rain_positions_shape(setup, rng)
    pos, classes = _rain_places(setup, pos, quat, (0.0, 0.0), (setup.L0, setup.width), rng)
    pos[:, 2] += _lift(setup)
    _add_cyclic(b, setup, pos, rng, classes, quat=quat)
    _add_floor_grains(b, setup)
    walls = {
        "floor": b.add_plane((0, 0, 1), (0, 0, 0), name="floor", **wm),
        "back": b.add_plane((1, 0, 0), (0, 0, 0), name="back", **wm),
        "side0": b.add_plane((0, 1, 0), (0, 0, 0), name="side0", **wm),
        "side1": b.add_plane((0, -1, 0), (0, setup.width, 0), name="side1", **wm),
    }
    _add_gate(b, setup, pos, walls, wm)
    return b, walls


def column_ensemble(setup: ColumnSetup, seeds):
    """The column of `setup` once per seed, as the scenes of one ensemble
    (`ModelBuilder.combine`): returns (builder, walls) with walls[k] the wall ids of scene
    k in the ensemble (the dict of `column_collapse`). Scene k is the column of
    `replace(setup, seed=seeds[k])`."""
    from dataclasses import replace

    builder, walls, first = ModelBuilder.replicate(lambda v: column_collapse(replace(setup, seed=v)), seeds=seeds)
    body_first = np.concatenate([[0], np.cumsum(builder._scenes[0])[:-1]]).astype(int)
    return builder, [{name: ([b0 + i for i in ids] if name == "gate_bodies" else f + ids) for name, ids in w.items()}
                     for w, f, b0 in zip(walls, first, body_first)]


def _column_collapse_2d(setup: ColumnSetup, rng):
    b = ModelBuilder(dim=2, mu=setup.mu, mu_r=setup.mu_r)
    wm = dict(mu=setup.mu_wall, mu_r=setup.mu_r_wall)
    pos, angle = packed_positions(setup, rng) if setup.rain == "packed" else rain_positions_2d(setup, rng)
    pos, classes = _rain_places(setup, pos, angle, (0.0,), (setup.L0,), rng)
    pos[:, 1] += _lift(setup)
    _add_cyclic(b, setup, pos, rng, classes, angle=angle)
    _add_floor_grains(b, setup)
    walls = {
        "floor": b.add_line((0, 1), (0, 0), name="floor", **wm),
        "back": b.add_line((1, 0), (0, 0), name="back", **wm),
    }
    _add_gate(b, setup, pos, walls, wm)
    return b, walls


def packed_column_positions(n_grains, aspect_ratio=3.0, diameter=0.005, width_rods=40, length_rods=50, gap=0.02,
                            seed=0, shuffle=False):
    """The rod centres of `packed_column` (n_grains, 3), rods along x, and each rod's layer."""
    if n_grains < 1 or width_rods < 1 or length_rods < 1:
        raise ValueError("n_grains, width_rods and length_rods must be >= 1")
    if not 0 < gap < 0.05:
        raise ValueError(f"gap must be in (0, 0.05) (a fraction of the diameter), got {gap}")
    length = aspect_ratio * diameter
    px, py, pz = (1 + gap) * length, (1 + gap) * diameter, (1 + gap) * diameter
    rng = np.random.default_rng(seed)
    k = np.arange(n_grains)
    ix, iy, iz = k % length_rods, (k // length_rods) % width_rods, k // (length_rods * width_rods)
    rows = (iz.max() + 1) * width_rods
    shift = rng.uniform(0.0, 0.5 * px, rows)[iz * width_rods + iy]
    pos = np.stack([0.5 * px + ix * px + shift, 0.5 * py + iy * py, 0.5 * pz + iz * pz], 1)
    if shuffle:
        pos = pos[rng.permutation(n_grains)]
    return pos, iz


def packed_column(n_grains: int, aspect_ratio: float = 3.0, diameter: float = 0.005, n_spheres: int = 5,
                  width_rods: int = 40, length_rods: int = 50, gap: float = 0.02, density: float = 2500.0,
                  mu: float = 0.4, mu_wall: float = 0.4, seed: int = 0, shuffle: bool = False):
    """A column of rods already packed, for large runs: rods along x on a lattice of
    length_rods x width_rods rods per layer (pitches (1 + gap) rod lengths along x and
    (1 + gap) diameters across and up), each row along x shifted by a random fraction of a
    rod length so that no two layers line up end to end, in a channel behind a gate. Every
    array is built at once (no per-grain Python), so a million rods take seconds; the
    lattice cannot overlap, so finalize(overlap_tol=inf) may skip its check. The gaps
    (gap * diameter) are below the default alert distance (0.1 r), so every neighbour is
    a contact from the first step. shuffle=True numbers the grains in random order (as a
    long mixed flow leaves them) instead of lattice order. Returns (builder, walls,
    geometry dict)."""
    rod = shapes.rod(aspect_ratio, diameter, n_spheres=n_spheres)
    pos, iz = packed_column_positions(n_grains, aspect_ratio, diameter, width_rods, length_rods, gap, seed, shuffle)
    length = aspect_ratio * diameter
    px, py, pz = (1 + gap) * length, (1 + gap) * diameter, (1 + gap) * diameter
    L0 = (length_rods + 0.5) * px + gap * diameter
    width = width_rods * py + gap * diameter
    b = ModelBuilder(dim=3, mu=mu)
    t = b.add_shape(rod, density)
    b.add_grains(t, pos, np.tile([0.0, 0.0, 0.0, 1.0], (n_grains, 1)))
    walls = {
        "floor": b.add_plane((0, 0, 1), (0, 0, 0), mu=mu_wall, name="floor"),
        "back": b.add_plane((1, 0, 0), (0, 0, 0), mu=mu_wall, name="back"),
        "side0": b.add_plane((0, 1, 0), (0, 0, 0), mu=mu_wall, name="side0"),
        "side1": b.add_plane((0, -1, 0), (0, width, 0), mu=mu_wall, name="side1"),
        "gate": b.add_plane((-1, 0, 0), (L0, 0, 0), mu=mu_wall, name="gate"),
    }
    return b, walls, dict(L0=L0, width=width, height=(iz.max() + 1) * pz, layers=int(iz.max() + 1))
