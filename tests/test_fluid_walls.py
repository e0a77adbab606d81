"""Walls inside the fluid's box as fluid boundaries (`Fluid.walls`): the blocked cells
against a float64 reference, a wall inside the box against the box's own side, and a
gate that holds the fluid until it is removed."""

import numpy as np
import pytest

from grainwarp import shapes
from grainwarp.builder import ModelBuilder
from grainwarp.simulation import Simulation

from conftest import requires_cuda

H = 0.006  # cell width (3 grain diameters)
D = 2e-3


def _model(grains, lo, hi, walls, sides=None, coupling="mixture", fluid_walls=True, vel=None, device="cpu"):
    """Spheres of diameter D at `grains` in a fluid box [lo, hi]; walls: (normal, point,
    remove_at) planes and ("box", lo, hi) solids."""
    b = ModelBuilder(mu=0.3)
    t = b.add_shape(shapes.sphere(D / 2), 2500.0)
    for i, x in enumerate(grains):
        b.add_grain(t, x, vel=None if vel is None else vel[i])
    for w in walls:
        if w[0] == "box":
            b.add_box(w[1], w[2])
        else:
            b.add_plane(w[0], w[1], remove_at=w[2] if len(w) > 2 else np.inf)
    b.add_fluid(1000.0, 1e-2, H, lo, hi, sides=sides or {}, coupling=coupling, walls=fluid_walls)
    return b.finalize(device)


def _reference_blocked(lo, shape, planes, boxes):
    """Cells wholly behind a plane (n . x <= offset at every corner) or inside a box, float64."""
    idx = np.stack(np.meshgrid(*[np.arange(k) for k in shape], indexing="ij"), axis=-1).astype(np.float64)
    c_lo = np.asarray(lo) + H * idx
    corners = [c_lo + H * np.array(bits, dtype=np.float64) for bits in np.ndindex(2, 2, 2)]
    out = np.zeros(shape, bool)
    for n, p in planes:
        n = np.asarray(n, np.float64) / np.linalg.norm(n)
        out |= np.all([x @ n <= n @ np.asarray(p) + 1e-9 for x in corners], axis=0)
    for blo, bhi in boxes:
        out |= np.all(c_lo >= np.asarray(blo) - 1e-9, axis=-1) & np.all(c_lo + H <= np.asarray(bhi) + 1e-9, axis=-1)
    return out


def test_blocked_cells_match_a_float64_reference():
    """An inclined plane and a solid box inside the box block exactly the cells wholly in
    their solid; walls on the box's sides block nothing; Fluid(walls=False) blocks nothing."""
    lo, shape = np.zeros(3), (8, 3, 6)
    hi = lo + H * np.array(shape)
    incline = ([0.4, 0.1, 1.0], [0.0, 0.0, 0.011])
    box = ([0.030, 0.0, 0.012], [0.042, 0.012, 0.030])
    walls = [incline, ("box", *box), ([0, 0, 1], [0, 0, 0]), ([1, 0, 0], [0, 0, 0]), ([-1, 0, 0], [hi[0], 0, 0])]
    m = _model([[0.02, 0.009, 0.03]], lo, hi, walls)
    sim = Simulation(m, 2.5e-4)
    sim.step(2)
    got = sim.scratch.fluid.fields()["blocked"]
    want = _reference_blocked(lo, shape, [incline], [box])
    assert want.sum() >= 10 and (~want).sum() >= 60  # both kinds present
    np.testing.assert_array_equal(got, want)
    off = Simulation(_model([[0.02, 0.009, 0.03]], lo, hi, walls, fluid_walls=False), 2.5e-4)
    off.step(2)
    assert not off.scratch.fluid.fields()["blocked"].any()
    # the velocity is zero on every face of a blocked cell
    vel = sim.scratch.fluid.fields()["vel"]
    for a in range(3):
        lo_side = [slice(0, shape[b]) for b in range(3)]
        hi_side = list(lo_side)
        lo_side[a], hi_side[a] = slice(0, shape[a]), slice(1, shape[a] + 1)
        assert np.all(vel[a][tuple(lo_side)][got] == 0.0) and np.all(vel[a][tuple(hi_side)][got] == 0.0)
    assert sim.stats.fluid["unconverged_solves"] == 0


@pytest.mark.parametrize("top,coupling", [("open", "mixture"), ("wall", "mixture"), ("wall", "set_i")])
def test_walls_inside_the_box_act_as_its_sides(top, coupling):
    """The same spheres, moving beside the walls x = 0 and x = L, once in a box [0, L] (the
    walls on its sides) and once in a box two cells wider on each side (the walls inside
    it, the extra cells blocked): the grains and the fluid of [0, L] agree to the pressure
    solve's round-off (a closed box's pressure pinned at its first fluid cell in both;
    measured: the fluid's velocity within 1.3e-5 of its largest value and the pressure
    within 1.8e-6 with the mixture coupling, 3.6e-4 and 9.3e-5 with set I, whose explicit
    pressure force amplifies the float32 differences of the two solves; the bounds below
    are 3 to 11 times those)."""
    nx, ny, nz = 4, 2, 5
    L, W, Z = nx * H, ny * H, nz * H
    rng = np.random.default_rng(7)
    x = np.array([[0.4 * D, 0.004, 0.012], [L - 0.4 * D, 0.008, 0.02], [0.5 * L, 0.006, 0.016],
                  [0.55 * D, 0.010, 0.024], [L - 0.6 * D, 0.003, 0.009]])
    x[:, 0] = np.clip(x[:, 0], 0.5 * D + 1e-5, L - 0.5 * D - 1e-5)
    v = rng.normal(0.0, 0.02, (len(x), 3))
    walls = [([1, 0, 0], [0, 0, 0]), ([-1, 0, 0], [L, 0, 0]), ([0, 0, 1], [0, 0, 0])]
    sides = {"z_hi": top}
    a = Simulation(_model(x, [0, 0, 0], [L, W, Z], walls, sides, coupling, vel=v), 5e-4)
    b = Simulation(_model(x, [-2 * H, 0, 0], [L + 2 * H, W, Z], walls, sides, coupling, vel=v), 5e-4)
    a.step(40)
    b.step(40)
    sa = {k: getattr(a.state, k).numpy() for k in ("body_x", "body_v")}
    sb = {k: getattr(b.state, k).numpy() for k in ("body_x", "body_v")}
    assert np.max(np.abs(sa["body_v"])) > 0.01  # the grains moved
    np.testing.assert_allclose(sb["body_x"], sa["body_x"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(sb["body_v"], sa["body_v"], rtol=0, atol=1e-5 * np.max(np.abs(sa["body_v"])))
    fa, fb = a.scratch.fluid.fields(), b.scratch.fluid.fields()
    assert fb["blocked"][[0, 1, -2, -1]].all() and not fb["blocked"][2:-2].any()
    np.testing.assert_allclose(fb["eps"][2:-2], fa["eps"], rtol=0, atol=1e-6)
    scale = np.max(np.abs(fa["u"]))
    assert scale > 2e-4
    tol_u, tol_p = (1e-4, 2e-5) if coupling == "mixture" else (1e-3, 5e-4)
    np.testing.assert_allclose(fb["u"][2:-2], fa["u"], rtol=0, atol=tol_u * scale)
    pa = fa["p"] - fa["p"].mean()
    pb = fb["p"][2:-2] - fb["p"][2:-2].mean()
    np.testing.assert_allclose(pb, pa, rtol=0, atol=tol_p * np.max(np.abs(pa)))
    assert np.all(fb["vel"][:, :2] == 0.0) and np.all(fb["vel"][:, -2:] == 0.0)
    assert a.stats.fluid["unconverged_solves"] == 0 == b.stats.fluid["unconverged_solves"]


def test_a_gate_holds_the_fluid_until_it_is_removed():
    """A closed box halved by a gate (the plane x = L / 2, grains on its low side): spheres
    settling behind it move the fluid of their half only (the other half stays exactly at
    rest) until the gate is removed, then the fluid of both halves moves; without
    Fluid.walls the fluid crosses the gate from the start."""
    nx, ny, nz = 6, 2, 5
    L, W, Z = nx * H, ny * H, nz * H
    x = np.array([[xi, yi, zi] for xi in (0.25 * L, 0.4 * L) for yi in (0.25 * W, 0.75 * W) for zi in (0.008, 0.014, 0.02)])
    walls = [([0, 0, 1], [0, 0, 0]), ([-1, 0, 0], [0.5 * L, 0, 0], 0.02)]
    sim = Simulation(_model(x, [0, 0, 0], [L, W, Z], walls), 5e-4)
    sim.step(30)  # t = 0.015: the gate stands
    f = sim.scratch.fluid.fields()
    assert f["blocked"][3:].all() and not f["blocked"][:3].any()
    assert np.max(np.abs(f["u"][:3])) > 1e-3
    assert np.all(f["vel"][:, 3:] == 0.0)
    sim.step(30)  # t = 0.03: the gate went at 0.02
    f = sim.scratch.fluid.fields()
    assert not f["blocked"].any()
    assert np.max(np.abs(f["u"][3:])) > 1e-4
    assert sim.stats.fluid["unconverged_solves"] == 0
    assert sim.stats.fluid["max_continuity"] < 1e-4
    free = Simulation(_model(x, [0, 0, 0], [L, W, Z], walls, fluid_walls=False), 5e-4)
    free.step(30)
    assert np.max(np.abs(free.scratch.fluid.fields()["u"][3:])) > 1e-4


def test_deposits_fold_out_of_blocked_cells_and_count_spheres_inside_them():
    """A sphere beside a blocked cell puts none of its volume there and keeps its total;
    one whose centre lies in a blocked cell is counted (stats[9]: the run warns)."""
    import warp as wp

    from grainwarp.kernels import fluid_grid as kg

    n = wp.vec3i(3, 2, 2)
    blocked = np.zeros((3, 2, 2), np.int32)
    blocked[2] = 1  # the cells x in [2h, 3h]
    x = np.array([[1.9 * H, 0.7 * H, 1.2 * H], [2.5 * H, 1.0 * H, 1.0 * H]], np.float32)
    with wp.ScopedDevice("cpu"):
        solid = wp.zeros(12, dtype=wp.int64)
        stats = wp.zeros(10, dtype=float)
        vol = wp.array([1e-9, 0.0], dtype=float)
        wp.launch(kg.deposit_volume, dim=2, inputs=[wp.vec3(0.0, 0.0, 0.0), H, n, wp.array(x, dtype=wp.vec3), vol,
                  wp.array(blocked.ravel(), dtype=int), solid, stats])
        got = solid.numpy().reshape(3, 2, 2).astype(np.float64) / float(kg.VOL_UNITS) * H**3
        st = stats.numpy()
    assert np.all(got[2] == 0.0) and got[1].sum() > 0.4e-9
    assert abs(got.sum() - 1e-9) < 1e-15
    assert st[9] == 1.0 and st[7] == 0.0


@requires_cuda
def test_cuda_gate_in_a_graph_equals_eager_and_holds_the_fluid():
    """On a GPU, the gate scene run as a captured graph (the wall removed by its time, a
    device value, inside the graph) gives the eager run's grains and fluid; the half
    beyond the gate is at rest while it stands."""
    nx, ny, nz = 6, 2, 5
    L, W, Z = nx * H, ny * H, nz * H
    x = np.array([[xi, yi, zi] for xi in (0.25 * L, 0.4 * L) for yi in (0.25 * W, 0.75 * W) for zi in (0.008, 0.014, 0.02)])
    walls = [([0, 0, 1], [0, 0, 0]), ([-1, 0, 0], [0.5 * L, 0, 0], 0.02)]

    def run(use_graph):
        sim = Simulation(_model(x, [0, 0, 0], [L, W, Z], walls, device="cuda:0"), 5e-4, use_graph=use_graph)
        sim.step(30)
        held = sim.scratch.fluid.fields()
        sim.step(30)
        return held, sim.state.body_x.numpy().copy(), sim.scratch.fluid.vel.numpy().copy()

    (h1, x1, v1), (h2, x2, v2) = run(True), run(False)
    for h in (h1, h2):
        assert h["blocked"][3:].all() and np.all(h["vel"][:, 3:] == 0.0)
    np.testing.assert_allclose(x1, x2, rtol=0, atol=1e-6)
    np.testing.assert_allclose(v1, v2, rtol=0, atol=1e-6)
    assert np.max(np.abs(v1[:, 4:])) > 1e-4  # the gate went inside the graph


@pytest.mark.parametrize("coupling", ["mixture", "set_i"])
def test_the_pressure_operator_is_symmetric_positive_definite_with_walls(coupling):
    """The matrix-free operator that the pressure solve uses equals its assembled matrix,
    which is symmetric and positive definite with blocked cells, an open top and grains
    (so conjugate gradients apply), and without an open side once pinned."""
    import warp as wp

    nx, ny, nz = 6, 2, 5
    L, W, Z = nx * H, ny * H, nz * H
    x = np.array([[xi, yi, zi] for xi in (0.25 * L, 0.4 * L) for yi in (0.25 * W, 0.75 * W) for zi in (0.008, 0.014)])
    walls = [([0, 0, 1], [0, 0, 0]), ([-1, 0, 0], [0.5 * L, 0, 0]), ("box", [0.0, 0.0, 0.024], [H, W, Z])]
    rng = np.random.default_rng(2)
    for top in ("open", "wall"):
        sim = Simulation(_model(x, [0, 0, 0], [L, W, Z], walls, {"z_hi": top}, coupling), 5e-4)
        sim.step(5)
        fr = sim.scratch.fluid
        assert fr.fields()["blocked"].sum() == 3 * ny * nz + ny  # beyond the gate, and the box's top cells
        A = fr.assemble()
        v = rng.normal(size=fr.cells).astype(np.float32)
        with wp.ScopedDevice("cpu"):
            xw, zw = wp.array(v, dtype=float), wp.zeros(fr.cells, dtype=float)
        fr._matvec(xw, zw, zw, 1.0, 0.0)
        np.testing.assert_allclose(zw.numpy(), A @ v, rtol=1e-5, atol=1e-5 * np.abs(A @ v).max())
        dense = A.toarray().astype(np.float64)
        np.testing.assert_allclose(dense, dense.T, rtol=0, atol=1e-6 * np.abs(dense).max())
        assert np.linalg.eigvalsh(dense).min() > 1e-6 * np.abs(dense).max()
