"""Contact detection against an O(n^2) brute-force search, in 2D and 3D; its order,
repeatability and independence of the thread order; buffer regrowth."""

import numpy as np
import pytest
from conftest import DIMS, add_wall, posed_clump, small_column, vec

import grainwarp as gw
from grainwarp import shapes2d, stages
from grainwarp.kernels.enums import Wall
from grainwarp.scenes import packed_column
from grainwarp.simulation import DETECTION_FIELDS


def random_clump(rng, dim, k):
    c = rng.normal(scale=0.01, size=(k, dim))
    r = rng.uniform(0.003, 0.008, k)
    if dim == 2:
        return shapes2d.disk_cluster(c, r)
    vol, com, J = gw.shapes.cluster_mass_properties(c, r)
    # mass properties are irrelevant here; give them to allow overlapping spheres
    return gw.shapes.Shape(c, r, volume=vol, centroid=com, inertia=J)


def brute_force(model, alert):
    """Every (sphere, partner) pair with gap below alert, and its gap, in float64."""
    sx = model.sphere_world(model.x0, model.q0)
    sb = model.sphere_body.numpy()
    r = model.sphere_radius.numpy().astype(np.float64)
    n = len(r)
    pairs = {}
    for i in range(n):
        d = np.linalg.norm(sx[i + 1:] - sx[i], axis=1) - r[i] - r[i + 1:]
        for j in np.nonzero(d < alert)[0] + i + 1:
            if sb[j] != sb[i]:
                pairs[(i, int(j))] = d[j - i - 1]
    for w, wall in enumerate(model.wall_host):
        if wall["kind"] == Wall.PLANE:
            d = sx @ wall["normal"] - wall["offset"] - r
        else:
            cl = np.clip(sx, wall["lo"], wall["hi"])
            inside = np.minimum(sx - wall["lo"], wall["hi"] - sx).min(1)  # centre inside: nearest face
            d = np.where(inside > 0, -inside, np.linalg.norm(sx - cl, axis=1)) - r
        for i in np.nonzero(d < alert)[0]:
            pairs[(int(i), n + w)] = d[i]
    return pairs, sx, r


@DIMS
@pytest.mark.parametrize("grid", ["fitted", "wrapped"])
def test_detection_matches_brute_force(dim, grid, rng, monkeypatch):
    """wrapped: a grid of 2 x 2 (x 2) cells, so every query's box wraps onto itself and
    the spans are capped (each cell visited once, no duplicate contact)."""
    if grid == "wrapped":
        monkeypatch.setattr(stages, "grid_dims", lambda n, d, k, bounds, h: (2, 2, 2) if d == 3 else (2, 2, k))
    b = gw.ModelBuilder(dim=dim, mu=0.3)
    templates = [b.add_shape(random_clump(rng, dim, k), 2000.0) for k in (1, 3, 5)]
    n = 120 if dim == 3 else 300
    lo, hi = (-0.15, 0.05) if dim == 3 else (-0.2, 0.05)
    pos = rng.uniform(lo, hi, size=(n, dim))  # negative coordinates on purpose
    for i in range(n):
        pose = dict(quat=rng.normal(size=4)) if dim == 3 else dict(angle=rng.uniform(0, 2 * np.pi))
        b.add_grain(templates[i % 3], pos[i], **pose)
    add_wall(b, vec(dim, 0.0, 1.0), vec(dim, 0.0, lo + 0.02), mu=0.2)
    add_wall(b, vec(dim, 1.0, 0.0), vec(dim, lo + 0.01, 0.0), mu=0.2)
    box_lo, box_hi = (np.full(dim, -0.1), np.full(dim, -0.06))
    b.add_box(box_lo, box_hi)
    model = b.finalize("cpu", overlap_tol=np.inf)
    alert = 0.004 if dim == 3 else 0.003
    sim = gw.Simulation(model, dt=1e-4, alert=alert, capacity=16)  # tiny capacity: regrowth is exercised
    c = sim.detect()
    assert sim.contacts.capacity > 16
    found = list(zip(c["sphere_a"].tolist(), c["partner"].tolist()))
    assert len(set(found)) == len(found), "duplicate contacts (a cell or z layer visited twice?)"
    ref, sx, r = brute_force(model, alert)
    assert len(ref) > 100
    assert any(j >= model.n_spheres + 2 for _, j in ref), "the box must touch some spheres"
    # pairs right at the alert threshold may differ by float32 rounding
    for pair in set(found) ^ set(ref):
        assert abs(ref.get(pair, alert) - alert) < 1e-6, f"pair {pair} missed or spurious"
    for k, pair in enumerate(found):
        if pair in ref:
            assert abs(c["gap"][k] - ref[pair]) < 1e-6
    # no intra-grain pair; normals from a to b
    sb = model.sphere_body.numpy()
    pa = c["partner"] < model.n_spheres
    i, j = c["sphere_a"][pa], c["partner"][pa]
    assert np.all(sb[i] != sb[j])
    d = sx[j] - sx[i]
    dist = np.linalg.norm(d, axis=1)
    # float32 centres (|x| <= 0.2): the normal's round-off grows as the centres close in
    err = np.linalg.norm(c["normal"][pa] - d / dist[:, None], axis=1)
    assert np.all(err < (1e-5 if dim == 3 else 2e-5) + 1e-7 / dist), err.max()
    assert c["normal"].shape[1] == dim and set(c) == set(DETECTION_FIELDS)  # nothing stale from a step


@DIMS
def test_fixed_grains_meet_the_mobile_ones_and_never_each_other_or_walls(dim, rng):
    """Grains fixed at random indices among mobile ones: detection finds every brute-force
    pair with a mobile side, each once and owned by its mobile sphere (side a, normal from
    it), and no fixed-fixed or fixed-wall pair (a fixed sphere queries nothing)."""
    b = gw.ModelBuilder(dim=dim, mu=0.3)
    t = b.add_shape(random_clump(rng, dim, 3), 2000.0)
    n = 150 if dim == 3 else 300
    pos = rng.uniform(-0.1, 0.0, size=(n, dim))
    fixed = rng.random(n) < 0.4
    for i in range(n):
        pose = dict(quat=rng.normal(size=4)) if dim == 3 else dict(angle=rng.uniform(0, 2 * np.pi))
        b.add_grain(t, pos[i], fixed=bool(fixed[i]), **pose)
    add_wall(b, vec(dim, 0.0, 1.0), vec(dim, 0.0, -0.09), mu=0.2)
    model = b.finalize("cpu", overlap_tol=np.inf)
    alert = 0.004
    c = gw.Simulation(model, dt=1e-4, alert=alert).detect()
    sb = model.sphere_body.numpy()
    fixed_sphere = fixed[sb]
    ref, sx, _ = brute_force(model, alert)
    want = {}
    for (i, j), d in ref.items():
        wall = j >= model.n_spheres
        if fixed_sphere[i] and (wall or fixed_sphere[j]):
            continue  # fixed-wall, fixed-fixed: never a contact
        if not wall and fixed_sphere[i]:
            i, j = j, i  # the mobile sphere owns it
        want[(i, j)] = d
    assert sum(fixed_sphere[j] for _, j in want if j < model.n_spheres) > 20
    found = list(zip(c["sphere_a"].tolist(), c["partner"].tolist()))
    assert len(set(found)) == len(found) and not np.any(fixed_sphere[c["sphere_a"]])
    for pair in set(found) ^ set(want):
        assert abs(want.get(pair, alert) - alert) < 1e-6, f"pair {pair} missed or spurious"
    pa = c["partner"] < model.n_spheres
    d = sx[c["partner"][pa]] - sx[c["sphere_a"][pa]]
    assert np.all(np.einsum("ij,ij->i", c["normal"][pa], d) > 0)  # from the owner to its partner


def test_detection_is_ordered_and_repeatable(rng):
    b = gw.ModelBuilder()
    t = b.add_shape(gw.shapes.sphere(0.01), 1000.0)
    pos = np.stack(np.meshgrid(np.arange(6), np.arange(6), np.arange(3), indexing="ij"), -1).reshape(-1, 3) * 0.0205
    b.add_grains(t, pos + rng.uniform(-1e-4, 1e-4, pos.shape))
    model = b.finalize("cpu")
    sim = gw.Simulation(model, dt=1e-4, alert=0.001)
    c1 = sim.detect()
    c2 = sim.detect()
    assert len(c1["sphere_a"]) > 0
    np.testing.assert_array_equal(c1["sphere_a"], c2["sphere_a"])
    np.testing.assert_array_equal(c1["partner"], c2["partner"])
    assert np.all(np.diff(c1["sphere_a"]) >= 0), "contacts are grouped by owning sphere"
    assert np.all(c1["partner"] > c1["sphere_a"])


def test_detection_thread_order_does_not_change_the_contacts():
    b, _, _ = packed_column(200, width_rods=4, length_rods=5, shuffle=True)
    sim = gw.Simulation(b.finalize("cpu"), dt=2e-4)
    a = sim.detect()
    sim.settings.cell_order = 0
    s = sim.detect()
    for k in ("sphere_a", "partner", "normal", "gap"):
        np.testing.assert_array_equal(a[k], s[k])


def test_packed_column_is_contact_ready_and_overlap_free():
    b, walls, geo = packed_column(400, width_rods=4, length_rods=5)
    model = b.finalize("cpu")  # with the overlap check
    assert model.n_bodies == 400 and model.n_spheres == 2000 and geo["layers"] == 20
    sim = gw.Simulation(model, dt=2e-4)
    c = sim.detect()
    grain = c["body_b"] >= 0
    # every rod touches its lattice neighbours across and above: 5 sphere pairs each
    assert grain.sum() >= 400 * 5
    b2, _, _ = packed_column(400, width_rods=4, length_rods=5, shuffle=True)
    m2 = b2.finalize("cpu")
    assert not np.array_equal(m2.x0, model.x0)
    np.testing.assert_array_equal(np.sort(m2.x0, axis=0), np.sort(model.x0, axis=0))


@DIMS
def test_capacity_regrowth_drops_nothing(dim):
    """A run that starts with room for 8 contacts regrows and redoes its batches: it is
    bit-identical to one that never ran out."""
    big, _ = small_column(dim, capacity=100000)
    small, _ = small_column(dim, capacity=8)
    big.step(300)
    small.step(300)
    assert small.contacts.capacity > 8 and big.stats.contacts.max() > 8
    for k in ("x", "q", "v", "w"):
        np.testing.assert_array_equal(big.state.numpy()[k], small.state.numpy()[k])
    np.testing.assert_array_equal(big.stats.contacts, small.stats.contacts)


@DIMS
def test_fitted_capacity_keeps_the_bits_and_regrows_when_the_flow_needs_more(dim):
    """fit_capacity sizes the buffers to 1.25 x the largest count measured (+ 16): a run
    fitted after 100 steps of its rain, when few grains touch, needs more later and regrows
    (a batch redone), a run fitted after it settled is much smaller than the 8-per-sphere
    guess (and resized again at once, stays so); both are bit-identical to the run never
    resized, and its memory split adds up."""
    ref, _ = small_column(dim)
    ref.step(600)
    early, _ = small_column(dim)
    early.step(100)
    early_used = int(early.contacts.needed.numpy()[0])
    cap = early.fit_capacity()
    assert cap == max(64, int(1.25 * early_used)) + 16 == early.contacts.capacity
    early.step(500)
    assert early.contacts.capacity > cap  # regrown: the settling column touches more
    late, _ = small_column(dim)
    late.step(300)
    guess = late.contacts.capacity
    fitted = late.fit_capacity()
    assert late.contacts.capacity < 0.5 * guess
    assert late.fit_capacity() == fitted  # a second resize before any step measures the same (the warm start kept)
    late.step(300)
    for sim in (early, late):
        for k in ("x", "q", "v", "w"):
            np.testing.assert_array_equal(ref.state.numpy()[k], sim.state.numpy()[k])
        np.testing.assert_array_equal(ref.stats.contacts, sim.stats.contacts)
    mem = late.memory_bytes()
    assert sum(mem.values()) == late.allocated_bytes() and mem["contacts"] < ref.memory_bytes()["contacts"]
    with pytest.raises(ValueError, match="headroom"):
        late.fit_capacity(0.5)


def test_sphere_positions_stage_places_the_shape_by_pos_and_quat():
    model, _, expect = posed_clump()
    sim = gw.Simulation(model, dt=1e-3)
    stages.sphere_positions(*sim.stage_args)
    np.testing.assert_allclose(sim.scratch.sphere_x.numpy(), expect, atol=1e-6)


def test_planar_sphere_positions_lie_in_the_grid_layer():
    b = gw.ModelBuilder(dim=2)
    t = b.add_shape(shapes2d.rod_2d(3.0, 0.01, n_disks=3), 1000.0)
    b.add_grain(t, (0.1, 0.2), angle=0.4)
    sim = gw.Simulation(b.finalize("cpu"), dt=1e-3)
    stages.sphere_positions(*sim.stage_args)
    sx = sim.scratch.sphere_x.numpy()
    np.testing.assert_allclose(sx[:, :2], sim.model.sphere_world(sim.model.x0, sim.model.q0), atol=1e-6)
    assert np.all(sx[:, 2] == np.float32(sim.scratch.grid_z)) and sim.scratch.grid_z > sim.settings.query_radius


@pytest.mark.parametrize("dim", [3, 2])
def test_alert_distance_decides_what_is_a_contact(dim):
    b = gw.ModelBuilder(dim=dim)
    t = b.add_shape(gw.shapes.sphere(0.01) if dim == 3 else shapes2d.disk(0.01), 1.0)
    b.add_grain(t, vec(dim, 0.0, 0.0))
    b.add_grain(t, vec(dim, 0.0203, 0.0))  # gap 0.3 mm
    assert len(gw.Simulation(b.finalize("cpu"), dt=1e-4, alert=2e-4).detect()["gap"]) == 0
    c = gw.Simulation(b.finalize("cpu"), dt=1e-4, alert=4e-4).detect()
    assert len(c["gap"]) == 1 and abs(c["gap"][0] - 3e-4) < 1e-7


def test_grid_dims_span_the_start_box_within_the_cell_budget():
    """stages.grid_dims: every axis at least the cells the start's box spans (Warp's grid
    is periodic: a narrower axis aliases cells onto each other); the rest of the budget
    (GRID_CELLS_PER_SPHERE cells per sphere) raises the shortest axes to one common length;
    a box beyond the budget shrinks, never below 8 a side; 2D: one z layer per scene."""
    h = 0.01
    n = 1_000_000
    budget = stages.GRID_CELLS_PER_SPHERE * n
    dims = np.array(stages.grid_dims(n, 3, 1, (np.zeros(3), np.array([0.8, 0.2, 15.0])), h))
    ext = np.ceil(np.array([0.8, 0.2, 15.0]) / h) + 2
    assert np.all(dims >= ext) and 0.95 * budget < np.prod(dims) <= budget
    raised = dims > ext
    assert raised.tolist() == [False, True, False]  # the shortest axis took the rest, up to the next one's length
    dims = np.array(stages.grid_dims(n, 3, 1, (np.zeros(3), np.array([0.5, 0.2, 1.0])), h))  # room for all three
    assert np.all(dims > np.ceil(np.array([0.5, 0.2, 1.0]) / h) + 2) and np.ptp(dims) <= 1
    # a box larger than the budget: shrunk, the thin axis kept at 8
    small = stages.grid_dims(1000, 3, 1, (np.zeros(3), np.array([10.0, 0.05, 10.0])), h)
    assert small[1] == 8 and small[0] == small[2] < 1002 and np.prod(small) <= stages.GRID_CELLS_PER_SPHERE * 1000
    d2 = stages.grid_dims(5000, 2, 3, (np.zeros(3), np.array([1.0, 0.3, 0.0])), h)
    assert d2[2] == 3 and d2[0] >= 102 and d2[1] >= 32 and d2[0] * d2[1] * 3 <= stages.GRID_CELLS_PER_SPHERE * 5000


def test_the_cell_list_places_each_point_in_its_cell_in_index_order(rng):
    """The CPU's cell list (kernels/cells.py) against NumPy: each cell's points are those
    whose floor(x / w), wrapped into the grid's dimensions, is that cell, in increasing
    index; a non-finite point lands in cell 0 instead of writing out of bounds."""
    import warp as wp

    from grainwarp.kernels import cells as kc

    shape, w = (5, 3, 4), 0.01
    x = rng.uniform(-0.2, 0.2, size=(500, 3)).astype(np.float32)
    x[7] = np.nan
    x[11] = (np.inf, 0.0, -np.inf)
    cl = stages.CellList.allocate(shape, len(x), w)
    pts = wp.array(x, dtype=wp.vec3, device="cpu")
    wp.launch(kc.build_cells, 1, [pts, cl.inv_width, cl.dims, cl.cell_fill, cl.point_cell, cl.cell_start,
                                  cl.cell_points], device="cpu")
    start, order = cl.cell_start.numpy(), cl.cell_points.numpy()
    with np.errstate(invalid="ignore"):
        ijk = np.floor(x * np.float32(cl.inv_width)).astype(np.float64)
    ijk = np.where(np.isfinite(ijk), ijk, 0).astype(np.int64) % np.array(shape)
    cell = (ijk[:, 2] * shape[1] + ijk[:, 1]) * shape[0] + ijk[:, 0]
    assert cell[7] == 0 and cell[11] == 0
    assert start[0] == 0 and start[-1] == len(x) and np.all(np.diff(start) >= 0)
    for c in range(int(np.prod(shape))):
        np.testing.assert_array_equal(order[start[c]:start[c + 1]], np.nonzero(cell == c)[0])


@DIMS
def test_the_cell_list_gives_the_bits_of_the_hash_grid(dim, monkeypatch):
    """The CPU's cell list and Warp's HashGrid (CUDA's search, still available on the CPU)
    find the same contacts, so a rain and collapse on a glued floor (fixed grains) and a
    two-scene ensemble end with the same bits; the CPU uses the cell list."""
    from grainwarp.scenes import ColumnSetup, column_collapse, column_ensemble

    def cfg(n, **kw):
        return ColumnSetup(n_grains=n, diameter=0.005, L0=0.04 if dim == 3 else 0.08, width=0.032, dim=dim, **kw)

    def run(cells):
        monkeypatch.setattr(stages, "CELL_LIST_ON_CPU", cells)
        out = []
        for b, walls in (column_collapse(cfg(50, floor="glued")), column_ensemble(cfg(30), (1, 2))):
            sim = gw.Simulation(b.finalize("cpu"), dt=2e-4, solver=gw.SolverSettings(tol=1e-3, max_iter=30))
            assert (sim.scratch.cells is not None) == cells and (sim.scratch.grid is None) == cells
            sim.step(250)
            for w in walls if isinstance(walls, list) else [walls]:
                sim.remove_wall(w["gate"])
            sim.step(80)
            assert sim.contacts.count.numpy()[0] > 20  # grains in contact (the 2D ensemble has the fewest: 27)
            out.append(sim.state.numpy())
        return out

    for a, b in zip(run(True), run(False)):
        for k in ("x", "q", "v", "w"):
            np.testing.assert_array_equal(a[k], b[k])


def test_a_tall_column_gets_a_grid_as_tall_and_the_contacts_of_the_old_one(monkeypatch):
    """A column 500 layers tall: the grid spans its height (the old cubic grid of
    2 S^(1/3) a side wrapped it) and finds the same contacts, in the same order."""
    b, _, geo = packed_column(2000, width_rods=2, length_rods=2)
    model = b.finalize("cpu")
    sim = gw.Simulation(model, dt=2e-4)
    height_cells = geo["height"] / sim.scratch.cell_width
    dims = stages.grid_dims(model.n_spheres, 3, 1, stages.grid_bounds(model, np.zeros((1, 3)), sim.settings.query_radius),
                            sim.scratch.cell_width)
    g_old = int(np.ceil(2.0 * model.n_spheres ** (1.0 / 3.0)))
    assert dims[2] > height_cells > 2 * g_old
    new = sim.detect()
    monkeypatch.setattr(stages, "grid_dims", lambda n, dim, k, bounds, h: (g_old, g_old, g_old))
    old = gw.Simulation(model, dt=2e-4).detect()
    for k in ("sphere_a", "partner", "gap", "normal"):
        np.testing.assert_array_equal(new[k], old[k])


@DIMS
def test_a_collapse_is_bit_identical_with_the_old_cubic_grid(dim, monkeypatch):
    """The grid's dimensions change which buckets a query reads, not the contacts or their
    order: a column's rain and collapse end with the same bits as with the old cubic grid."""
    from grainwarp.scenes import ColumnSetup, column_collapse

    def run():
        b, walls = column_collapse(ColumnSetup(n_grains=60, diameter=0.005, L0=0.04, width=0.032, dim=dim))
        sim = gw.Simulation(b.finalize("cpu"), dt=2e-4, solver=gw.SolverSettings(tol=1e-3, max_iter=30))
        sim.step(250)
        sim.remove_wall(walls["gate"])
        sim.step(100)
        return sim.state.numpy(), sim.scratch.grid_shape

    new, shape = run()

    def cubic(n, d, k, bounds, h):
        g = int(np.clip(np.ceil(2.0 * n ** (1.0 / 3.0)), 8, 256))
        return (g, g, g) if d == 3 else (g, g, min(k, 256))

    monkeypatch.setattr(stages, "grid_dims", cubic)
    old, old_shape = run()
    assert shape != old_shape
    for k in ("x", "q", "v", "w"):
        np.testing.assert_array_equal(new[k], old[k])


@DIMS
def test_a_grid_refitted_to_the_flow_keeps_the_bits_and_spans_where_the_grains_went(dim):
    """Simulation.fit_grid sizes the hash grid from where the spheres are now: after the
    gate opens and the column spreads, the refitted grid spans the deposit's box, and the
    run keeps the bits of the run that kept its start grid (the grid's size never changes
    the contacts)."""
    from grainwarp.scenes import ColumnSetup, column_collapse

    def run(refit):
        b, walls = column_collapse(ColumnSetup(n_grains=60, diameter=0.005, L0=0.04, width=0.032, dim=dim))
        sim = gw.Simulation(b.finalize("cpu"), dt=2e-4, solver=gw.SolverSettings(tol=1e-3, max_iter=30))
        sim.step(250)
        sim.remove_wall(walls["gate"])
        for _ in range(3):
            sim.step(60)
            if refit:
                sim.fit_grid()
        return sim

    a, b = run(False), run(True)
    for k in ("x", "q", "v", "w"):
        np.testing.assert_array_equal(a.state.numpy()[k], b.state.numpy()[k])
    st = b.state.numpy()
    x = b.model.sphere_world(st["x"], st["q"])  # on the host, apart from fit_grid's own positions
    span = np.ceil((x.max(0) - x.min(0) + 2 * b.settings.query_radius) / b.scratch.cell_width)
    assert np.all(np.asarray(b.scratch.grid_shape[:dim]) >= span)
    assert b.scratch.grid_shape != a.scratch.grid_shape  # the box moved: the grid followed it
    # the CPU's cell list, refitted too: a start and a fill per cell (and the end), two ints a sphere
    assert b.scratch.cells.cell_fill.shape[0] == int(np.prod(b.scratch.grid_shape))
    assert b.memory_bytes()["grid"] == 8 * int(np.prod(b.scratch.grid_shape)) + 4 + 8 * b.model.n_spheres
