"""Contact-network measures on the device (`grainwarp.analysis.device_network_measures`).

The contacts of the last step are reduced to a few numbers per body, each body summing
its own contacts in the fixed order of its sorted body list (deterministic: no float
atomics), so a large run copies O(bodies) numbers to the host instead of its contacts:

- a contact is force-bearing when P_n > tol max P_n over its scene (`scene_max_pn`,
  compared in float64 as the host does);
- per body: its distinct force-bearing grain neighbours (a pair of clumps touching at two
  points is one neighbour; those of higher index counted apart, so each pair is counted
  once), its distinct walls, and over the contacts it owns as side a: the force-bearing
  count, the sum of P_n, n n of the grain-grain ones (fabric), those at the Coulomb limit;
- rattlers: rounds of `rattler_round` remove the grains with fewer than min_neighbours
  living neighbours (walls included), all at once per round, until none is left;
- `force_histogram`: P(f / <f>) per scene with integer atomics (order-free);
- `grain_neighbours`: per body, its contacts (any listed pair, force-bearing or not) with
  free grains: 0 for a grain alone, touching only walls, a glued floor or nothing (the rest
  test's lone grains, `mainjob.rest_test`).
"""

from typing import Any

import warp as wp

from .dim import instantiate
from .scenes import scene_of


@wp.func
def tangential(P: wp.vec3):
    return wp.sqrt(wp.float64(P[1]) * wp.float64(P[1]) + wp.float64(P[2]) * wp.float64(P[2]))


@wp.func
def tangential(P: wp.vec2):
    return wp.abs(wp.float64(P[1]))


@wp.func
def as3d(n: wp.vec3):
    return wp.vec3d(wp.float64(n[0]), wp.float64(n[1]), wp.float64(n[2]))


@wp.func
def as3d(n: wp.vec2):
    return wp.vec3d(wp.float64(n[0]), wp.float64(n[1]), wp.float64(0.0))


@wp.kernel
def scene_max_pn(
    count: wp.array(dtype=int),
    c_P: wp.array(dtype=Any),
    c_scene: wp.array(dtype=int),
    # Out:
    pmax: wp.array(dtype=float),
):
    c = wp.tid()
    if c >= count[0]:
        return
    wp.atomic_max(pmax, scene_of(c, c_scene), c_P[c][0])


@wp.func
def bearing(pn: float, tol: float, pmax: float):
    return wp.float64(pn) > wp.float64(tol) * wp.max(wp.float64(pmax), wp.float64(1.0e-300))


@wp.func
def other_body(e: int, c_body_a: wp.array(dtype=int), c_body_b: wp.array(dtype=int)):
    """The body on the other side of body-list entry e (2 c: side a, 2 c + 1: side b)."""
    c = e / 2
    if e % 2 == 0:
        return c_body_b[c]
    return c_body_a[c]


@wp.func
def first_of_partner(b_start: int, k: int, p: int, wall: int, tol: float, pmax: float,
                     body_list: wp.array(dtype=int), c_body_a: wp.array(dtype=int), c_body_b: wp.array(dtype=int),
                     c_partner: wp.array(dtype=int), c_P: wp.array(dtype=Any)):
    """Whether entry k is the first force-bearing entry of its body's list with partner
    body p (wall >= 0: with that wall)."""
    first = int(1)
    for j in range(b_start, k):
        e = body_list[j]
        c = e / 2
        if bearing(c_P[c][0], tol, pmax):
            if wall >= 0:
                if c_body_b[c] < 0 and c_partner[c] == wall:
                    first = 0
            elif other_body(e, c_body_a, c_body_b) == p:
                first = 0
    return first != 0


@wp.kernel
def body_network(
    tol: float,
    rel: float,
    pmax: wp.array(dtype=float),
    body_inv_mass: wp.array(dtype=float),  # 0: a fixed grain, counted as a wall by its neighbours
    body_scene: wp.array(dtype=int),
    body_start: wp.array(dtype=int),
    body_count: wp.array(dtype=int),
    body_list: wp.array(dtype=int),
    c_body_a: wp.array(dtype=int),
    c_body_b: wp.array(dtype=int),
    c_partner: wp.array(dtype=int),
    c_normal: wp.array(dtype=Any),
    c_P: wp.array(dtype=Any),
    c_mu: wp.array(dtype=float),
    # Out, per body:
    n_grain: wp.array(dtype=int),  # distinct force-bearing grain neighbours
    n_higher: wp.array(dtype=int),  # of them, those of higher index (each pair once)
    n_wall: wp.array(dtype=int),  # distinct walls
    n_bearing: wp.array(dtype=int),  # force-bearing contacts owned (side a)
    n_sliding: wp.array(dtype=int),  # of them at the Coulomb limit
    n_gg: wp.array(dtype=int),  # of them between grains
    sum_pn: wp.array(dtype=wp.float64),
    fabric: wp.array(dtype=wp.mat33d),  # sum of n n over the owned grain-grain ones
):
    b = wp.tid()
    pm = pmax[scene_of(b, body_scene)]
    s = body_start[b]
    n = body_count[b]
    if body_inv_mass[b] == 0.0:  # a fixed grain is no grain of the network
        n = 0
    ng = int(0)
    nh = int(0)
    nw = int(0)
    nb = int(0)
    ns = int(0)
    ngg = int(0)
    spn = wp.float64(0.0)
    F = wp.mat33d()
    for k in range(s, s + n):
        e = body_list[k]
        c = e / 2
        P = c_P[c]
        if not bearing(P[0], tol, pm):
            continue
        p = other_body(e, c_body_a, c_body_b)
        fixed_p = False
        if p >= 0:
            fixed_p = body_inv_mass[p] == 0.0
        if p < 0:
            w = c_partner[c]
            if first_of_partner(s, k, -1, w, tol, pm, body_list, c_body_a, c_body_b, c_partner, c_P):
                nw += 1
        elif fixed_p:  # a fixed grain: one wall, however many of its spheres touch
            if first_of_partner(s, k, p, -1, tol, pm, body_list, c_body_a, c_body_b, c_partner, c_P):
                nw += 1
        elif first_of_partner(s, k, p, -1, tol, pm, body_list, c_body_a, c_body_b, c_partner, c_P):
            ng += 1
            if p > b:
                nh += 1
        if e % 2 == 0 or fixed_p:  # owned: side a, or side b against a fixed side a
            nb += 1
            spn += wp.float64(P[0])
            pt = tangential(P)
            if pt >= (wp.float64(1.0) - wp.float64(rel)) * wp.float64(c_mu[c]) * wp.float64(P[0]):
                ns += 1
            if p >= 0 and not fixed_p:
                ngg += 1
                nd = as3d(c_normal[c])
                F += wp.outer(nd, nd)
    n_grain[b] = ng
    n_higher[b] = nh
    n_wall[b] = nw
    n_bearing[b] = nb
    n_sliding[b] = ns
    n_gg[b] = ngg
    sum_pn[b] = spn
    fabric[b] = F


@wp.kernel
def rattler_round(
    min_neighbours: int,
    tol: float,
    pmax: wp.array(dtype=float),
    body_scene: wp.array(dtype=int),
    body_start: wp.array(dtype=int),
    body_count: wp.array(dtype=int),
    body_list: wp.array(dtype=int),
    c_body_a: wp.array(dtype=int),
    c_body_b: wp.array(dtype=int),
    c_partner: wp.array(dtype=int),
    c_P: wp.array(dtype=Any),
    n_wall: wp.array(dtype=int),
    alive: wp.array(dtype=int),
    # Out:
    alive_next: wp.array(dtype=int),
    n_alive_higher: wp.array(dtype=int),  # distinct living grain neighbours of higher index
    changed: wp.array(dtype=int),
):
    """One round: a living grain with fewer than min_neighbours living neighbours (walls
    included) dies in alive_next; n_alive_higher counts the living pairs of this round."""
    b = wp.tid()
    if alive[b] == 0:
        alive_next[b] = 0
        n_alive_higher[b] = 0
        return
    pm = pmax[scene_of(b, body_scene)]
    s = body_start[b]
    deg = n_wall[b]
    nh = int(0)
    for k in range(s, s + body_count[b]):
        e = body_list[k]
        c = e / 2
        if not bearing(c_P[c][0], tol, pm):
            continue
        p = other_body(e, c_body_a, c_body_b)
        if p >= 0 and alive[p] != 0:
            if first_of_partner(s, k, p, -1, tol, pm, body_list, c_body_a, c_body_b, c_partner, c_P):
                deg += 1
                if p > b:
                    nh += 1
    n_alive_higher[b] = nh
    if deg < min_neighbours:
        alive_next[b] = 0
        wp.atomic_add(changed, 0, 1)
    else:
        alive_next[b] = 1


@wp.kernel
def force_histogram(
    count: wp.array(dtype=int),
    tol: float,
    f_max: float,
    pmax: wp.array(dtype=float),
    mean_pn: wp.array(dtype=wp.float64),
    c_P: wp.array(dtype=Any),
    c_scene: wp.array(dtype=int),
    # Out: (scenes, bins) counts, and per scene the forces above the mean
    hist: wp.array2d(dtype=int),
    strong: wp.array(dtype=int),
):
    c = wp.tid()
    if c >= count[0]:
        return
    sc = scene_of(c, c_scene)
    pn = c_P[c][0]
    if not bearing(pn, tol, pmax[sc]):
        return
    x = wp.float64(pn) / mean_pn[sc]
    if x > wp.float64(1.0):
        wp.atomic_add(strong, sc, 1)
    bins = hist.shape[1]
    if x <= wp.float64(f_max):
        k = wp.min(int(x / wp.float64(f_max) * wp.float64(bins)), bins - 1)
        wp.atomic_add(hist, sc, k, 1)


@wp.kernel
def grain_neighbours(
    body_inv_mass: wp.array(dtype=float),  # 0: a fixed grain (a glued floor's), no neighbour
    body_start: wp.array(dtype=int),
    body_count: wp.array(dtype=int),
    body_list: wp.array(dtype=int),
    c_body_a: wp.array(dtype=int),
    c_body_b: wp.array(dtype=int),
    # Out, per body: its listed contacts with free grains
    n_free: wp.array(dtype=int),
):
    b = wp.tid()
    s = body_start[b]
    n = int(0)
    for k in range(s, s + body_count[b]):
        p = other_body(body_list[k], c_body_a, c_body_b)
        if p >= 0:
            if body_inv_mass[p] > 0.0:
                n += 1
    n_free[b] = n


for _k in (scene_max_pn, body_network, rattler_round, force_histogram):
    instantiate(_k)
