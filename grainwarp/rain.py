"""A random rain: grains placed one by one at random in the column's box, none touching
another or a wall (random sequential addition), in a box only as tall as a given solid
fraction asks.

The lattice rain of `scenes` gives each grain a cell as wide as its longest extent, so
that no orientation can make two touch: for long rods in 3D that is a cell of (length)^3
per grain, a rain tens of times taller than the column it makes (rods of aspect 6 in a
channel 8 diameters wide: one rod per layer, 5 m of rain for a 6 cm column), whose grains
land at several metres per second. The random rain keeps each grain's orientation from
the same rules (`scenes.rain_positions` and friends) and draws only its place: uniformly
in x (and y) within the walls and in height within the box, retried until its spheres
clear every sphere placed before by `gap`; a grain that fails `TRIES` places makes the
box taller by a tenth. The box's first height is the grains' solid volume over
(fraction x L0 x width) (2D: area over fraction x L0).
"""

from __future__ import annotations

import numpy as np

from .model import quat_rotate_np, rotate_2d_np

TRIES = 200  # places tried per grain before the box grows
GROW = 1.1  # the box's growth when a grain finds no place


class _Spheres:
    """The placed spheres, hashed in cells of one largest diameter plus the gap (integer
    keys; the box's horizontal extent fixes the key's strides, its height is open)."""

    def __init__(self, cell: float, lo: np.ndarray, hi: np.ndarray, capacity: int):
        self.cell, self.lo = cell, lo
        n = np.floor((hi - lo) / cell).astype(np.int64) + 3  # cells across, with one beyond each wall
        self.stride = np.r_[1, np.cumprod(n)]  # the height's stride last
        dim = len(lo) + 1
        steps = np.array(np.meshgrid(*[[-1, 0, 1]] * dim, indexing="ij")).reshape(dim, -1).T
        self.near = steps @ self.stride
        self.cells = {}
        self.x = np.empty((capacity, dim))
        self.r = np.empty(capacity)
        self.n = 0

    def _keys(self, c: np.ndarray) -> np.ndarray:
        k = np.floor((c - np.r_[self.lo, 0.0]) / self.cell).astype(np.int64) + 1
        return k @ self.stride

    def clear(self, centres: np.ndarray, radii: np.ndarray, gap: float) -> bool:
        """No placed sphere within gap of these."""
        cells = self.cells
        ids = [i for key in np.unique((self._keys(centres)[:, None] + self.near).ravel()).tolist()
               for i in cells.get(key, ())]
        if not ids:
            return True
        ids = np.asarray(ids)
        dist = np.linalg.norm(centres[:, None, :] - self.x[ids][None, :, :], axis=-1)
        return bool(np.all(dist >= radii[:, None] + self.r[ids][None, :] + gap))

    def add(self, centres: np.ndarray, radii: np.ndarray):
        first = self.n
        for j, key in enumerate(self._keys(centres).tolist()):
            self.cells.setdefault(key, []).append(first + j)
        self.x[first:first + len(radii)] = centres
        self.r[first:first + len(radii)] = radii
        self.n = first + len(radii)


def _place(placed, rng, c_lo, c_hi, local, r, gap):
    """A centre drawn uniformly in [c_lo, c_hi] whose spheres clear the placed ones, within
    TRIES draws, or None."""
    for _ in range(TRIES):
        c = rng.uniform(c_lo, c_hi)
        if placed.clear(c + local, r, gap):
            return c
    return None


def random_rain(shapes, classes: np.ndarray, turns: np.ndarray, box_lo, box_hi, fraction: float,
                rng: np.random.Generator, gap: float, z0: float = 0.0) -> np.ndarray:
    """Centres (the shape frames' origins, n x dim) of grains placed one by one at random.

    shapes: the templates' Shapes (3D) or Shape2Ds; classes: each grain's template (n,);
    turns: each grain's orientation (quaternions xyzw (n, 4) in 3D, angles (n,) in 2D),
    kept through every try; box_lo, box_hi: the horizontal extent the spheres must stay
    in (x, or x and y); the vertical range starts at z0. fraction: the solid fraction the
    box's first height is sized for, in (0, 0.5]."""
    if not 0.0 < fraction <= 0.5:
        raise ValueError(f"rain_fraction must lie in (0, 0.5], got {fraction!r}")
    dim = 3 if np.ndim(turns) == 2 else 2
    lo, hi = np.asarray(box_lo, float), np.asarray(box_hi, float)
    size = [float(getattr(s, "volume", None) or s.area) for s in shapes]
    solid = float(np.sum(np.asarray(size)[classes]))
    height = solid / (fraction * float(np.prod(hi - lo)))
    r_max = max(float(np.max(s.radii)) for s in shapes)
    placed = _Spheres(2.0 * r_max + gap, lo, hi, int(sum(len(shapes[k].radii) for k in classes)))
    out = np.empty((len(classes), dim))
    for i, (k, turn) in enumerate(zip(classes, turns)):
        s = shapes[k]
        local = (quat_rotate_np(np.broadcast_to(turn, (len(s.radii), 4)), s.centers) if dim == 3 else
                 rotate_2d_np(np.full(len(s.radii), turn), s.centers))
        r = np.asarray(s.radii, float)
        # the centre's range that keeps every sphere inside the walls and above the floor by the gap
        c_lo = np.r_[lo - (local[:, :-1] - r[:, None]).min(0) + gap, z0 - (local[:, -1] - r).min() + gap]
        c_hi = np.r_[hi - (local[:, :-1] + r[:, None]).max(0) - gap, np.inf]
        if np.any(c_hi[:-1] < c_lo[:-1]):
            raise ValueError(f"a grain of template {k} in this orientation does not fit between the walls "
                             f"({lo} to {hi})")
        c = None
        while c is None:
            c = _place(placed, rng, c_lo, np.r_[c_hi[:-1], max(z0 + height - (local[:, -1] + r).max(), c_lo[-1])],
                       local, r, gap)
            if c is None:
                height *= GROW
        placed.add(c + local, r)
        out[i] = c
    return out
