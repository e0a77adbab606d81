"""The cell list: the CPU's neighbour search (the hash grid's job, without its fixed cost).

Warp's wp.HashGrid builds on the CPU with a radix sort of two 16-bit passes, each over
65,536 buckets whatever the number of points: about 85 us a build on the development
machine, two thirds of a 40-sphere tower's step. This list is built by one counting sort
over the grid's own cells, O(points + cells), in one launch (a CPU launch runs its
threads in order, so a one-thread kernel is no slower than a wide one there).

The layout is the hash grid's: cells of width w = 1 / inv_width, a point's cell
(floor(x / w), floor(y / w), floor(z / w)) wrapped into dims (periodic, as Warp's grid),
cell c holding cell_points[cell_start[c] : cell_start[c + 1]] in increasing point index
(the sort is stable, so the list is a function of the positions alone). A query visits
the cells its box [x - R, x + R] overlaps, each at most once (`cell_box` caps a span at
the grid's size), as Warp's query does.

Fields: cell_start (cells + 1,) int; cell_points (points,) int; cell_fill (cells,) int and
point_cell (points,) int: the build's work arrays.
"""

import warp as wp

COORD_LIMIT = 1.0e9  # a coordinate (in cells) beyond this, or not finite, counts as cell 0


@wp.func
def cell_coord(v: float):
    """floor(v) as an int; 0 for a non-finite or huge v (a diverged sphere still lands in
    a valid cell: the step's finiteness check reports it)."""
    c = wp.floor(v)
    if c > -COORD_LIMIT and c < COORD_LIMIT:
        return int(c)
    return int(0)


@wp.func
def wrap(c: int, n: int):
    k = c % n
    if k < 0:
        k += n
    return k


@wp.func
def next_cell(k: int, n: int):
    """The wrapped coordinate after k on an axis n cells long."""
    if k + 1 == n:
        return int(0)
    return k + 1


@wp.func
def cell_index(dims: wp.vec3i, x: int, y: int, z: int):
    """The cell of integer cell coordinates (x, y, z), wrapped into dims."""
    return (wrap(z, dims[2]) * dims[1] + wrap(y, dims[1])) * dims[0] + wrap(x, dims[0])


@wp.func
def span_end(lo: int, hi: int, n: int):
    """The last coordinate of a span [lo, hi] visited, capped so that no wrapped cell of an
    axis n cells long comes twice."""
    if hi - lo >= n:
        return lo + n - 1
    return hi


@wp.func
def cell_box(x: wp.vec3, radius: float, inv_width: float, dims: wp.vec3i):
    """(lo, hi): the integer cell coordinates of the box [x - radius, x + radius], each
    span capped at its axis's length."""
    lo = wp.vec3i(cell_coord((x[0] - radius) * inv_width), cell_coord((x[1] - radius) * inv_width),
                  cell_coord((x[2] - radius) * inv_width))
    hi = wp.vec3i(cell_coord((x[0] + radius) * inv_width), cell_coord((x[1] + radius) * inv_width),
                  cell_coord((x[2] + radius) * inv_width))
    hi = wp.vec3i(span_end(lo[0], hi[0], dims[0]), span_end(lo[1], hi[1], dims[1]), span_end(lo[2], hi[2], dims[2]))
    return lo, hi


@wp.kernel
def build_cells(
    points: wp.array(dtype=wp.vec3),
    inv_width: float,
    dims: wp.vec3i,
    # Work arrays:
    cell_fill: wp.array(dtype=int),
    point_cell: wp.array(dtype=int),
    # Out:
    cell_start: wp.array(dtype=int),
    cell_points: wp.array(dtype=int),
):
    """One thread: count the points per cell, scan, place each point (in index order)."""
    n_cells = cell_fill.shape[0]
    n = points.shape[0]
    for c in range(n_cells):
        cell_fill[c] = 0
    for i in range(n):
        p = points[i]
        c = cell_index(dims, cell_coord(p[0] * inv_width), cell_coord(p[1] * inv_width), cell_coord(p[2] * inv_width))
        point_cell[i] = c
        cell_fill[c] = cell_fill[c] + 1
    total = int(0)
    for c in range(n_cells):
        k = cell_fill[c]
        cell_start[c] = total
        cell_fill[c] = total
        total += k
    cell_start[n_cells] = total
    for i in range(n):
        c = point_cell[i]
        cell_points[cell_fill[c]] = i
        cell_fill[c] = cell_fill[c] + 1
