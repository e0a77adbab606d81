"""Shape families, clumps fitted to meshes and polygons, spherical-harmonic grains,
shape-error measures and solid fractions."""

import numpy as np
import pytest
import trimesh

import grainwarp as gw
from grainwarp import analysis, fitting, harmonics, shapes, shapes2d, targets
from grainwarp.union import solid_fraction, union_mass_properties


# ------------------------------------------------------------------ reference solids
def test_capsule_and_stadium_mass_properties_are_the_dense_rod_limits():
    cap = targets.Capsule(3.0, 0.5).mass_properties()
    rod = shapes.rod(4.0, 1.0, n_spheres=400)
    assert abs(rod.volume / cap[0] - 1) < 3e-5
    np.testing.assert_allclose(np.diag(rod.inertia), np.diag(cap[2]), rtol=5e-5)
    st = targets.Stadium(3.0, 0.5).mass_properties()
    r2 = shapes2d.rod_2d(4.0, 1.0, n_disks=400)
    assert abs(r2.area / st[0] - 1) < 2e-5
    np.testing.assert_allclose(np.diag(r2.second_moment), np.diag(st[2]), rtol=5e-5)


def test_target_samples_lie_on_their_surfaces(rng):
    for t in (targets.Capsule(2.0, 0.4), targets.Ellipsoid(1.0, 0.6, 0.3), targets.Stadium(1.0, 0.3),
              targets.PolygonTarget([[0, 0], [2, 0], [1.5, 1], [0.2, 0.7]])):
        p = t.sample_surface(2000, rng)
        assert len(p) == 2000
        assert t.distance(p).max() < 1e-9


def test_ellipsoid_distance_is_exact(rng):
    e = targets.Ellipsoid(1.0, 0.6, 0.3)
    np.testing.assert_allclose(e.distance(np.array([[2.0, 0, 0], [0, 0, 0.1], [0, -0.9, 0]])), [1.0, 0.2, 0.3], atol=1e-9)
    # against the nearest of many surface points: never farther, and close
    surf = e.sample_surface(400000, rng)
    p = rng.normal(scale=0.8, size=(50, 3))
    brute = np.min(np.linalg.norm(p[:, None] - surf[None], axis=2), axis=1)
    d = e.distance(p)
    assert np.all(d <= brute + 1e-9)
    assert np.all(brute - d < 0.01)


def test_polygon_mass_properties_closed_forms():
    a, com, J = targets.polygon_mass_properties([[0, 0], [2, 0], [2, 1], [0, 1]])
    assert np.isclose(a, 2.0) and np.allclose(com, [1.0, 0.5])
    np.testing.assert_allclose(J, np.diag([2 * 4 / 12, 2 * 1 / 12]), atol=1e-12)
    # clockwise triangle: same area, centroid, second moment
    a2, c2, J2 = targets.polygon_mass_properties([[0, 0], [0, 3], [3, 0]])
    assert np.isclose(a2, 4.5) and np.allclose(c2, [1, 1])
    # right triangle legs b, h about its centroid: Jxx = b^3 h / 36, Jxy = -b^2 h^2 / 72
    np.testing.assert_allclose(J2, [[27 * 3 / 36, -81 / 72], [-81 / 72, 27 * 3 / 36]], atol=1e-12)


# -------------------------------------------------------------- families: rods, spheroids
def test_rod_shape_error_falls_and_matches_the_valley_depth():
    prev = None
    for n in (3, 5, 9, 17):
        s = shapes.rod(4.0, 1.0, n_spheres=n)
        rep = fitting.shape_error(s.centers, s.radii, targets.Capsule(3.0, 0.5), n_surface=8000)
        if prev is not None:
            assert abs(rep.volume_error) < abs(prev.volume_error)
            assert rep.inertia_error < prev.inertia_error
            assert rep.surface_mean < prev.surface_mean
        assert rep.volume_error < 0  # the rod lies inside its capsule
        # the largest gap is the valley between neighbours: r - sqrt(r^2 - (s/2)^2)
        spacing = 3.0 / (n - 1)
        depth = (0.5 - np.sqrt(max(0.25 - (spacing / 2) ** 2, 0))) if spacing < 1 else 0.5
        assert depth * 0.9 <= rep.surface_max * rep.d_eq <= depth * 1.0001
        prev = rep


def test_spheroid_clump_is_inscribed_and_converges():
    vols = []
    for n in (3, 9, 33):
        s = shapes.spheroid(4.0, 1.0, n)
        p, _ = fitting.clump_surface(s.centers, s.radii, 20000)
        assert np.max(np.sum((p / [2.0, 0.5, 0.5]) ** 2, 1)) <= 1 + 1e-9  # inside the spheroid
        vols.append(s.volume)
    v_exact = 4 / 3 * np.pi * 2.0 * 0.25
    assert vols[0] < vols[1] < vols[2] < v_exact
    assert vols[2] > 0.99 * v_exact
    # x_m maximises the volume: moving the end balls in or out loses volume
    xs, r = shapes.spheroid_positions(4.0, 1.0, 9)
    c2 = 4.0 - 0.25

    def vol(xm):
        x0 = np.linspace(-xm, xm, 9)
        return shapes.revolution_mass_properties(x0, 0.5 * np.sqrt(np.clip(1 - x0**2 / c2, 0, None)))[0]

    assert vol(xs[-1]) >= max(vol(xs[-1] * 0.97), vol(min(xs[-1] * 1.03, c2 / 2.0)))
    e2 = shapes2d.ellipse_2d(4.0, 1.0, 9)
    assert np.allclose(e2.radii, r) and e2.area < np.pi * 2.0 * 0.5


def test_families_go_into_both_builders():
    b = gw.ModelBuilder()
    fam = (shapes.rod(3, 0.01, n_spheres=5), shapes.spheroid(3, 0.01, 5))
    for s in fam:
        t = b.add_shape(s, 2500.0)
        b.add_grains(t, np.array([[0.05 * t, 0, 0.02]]), np.array([[0, 0, 0, 1.0]]))
    m = b.finalize("cpu")
    for t, s in enumerate(fam):
        assert np.isclose(m.templates[t].mass, 2500.0 * s.volume)
        np.testing.assert_allclose(m.templates[t].axis, [1, 0, 0], atol=1e-12)  # long axis kept along x
    b2 = gw.ModelBuilder(dim=2)
    e2 = shapes2d.ellipse_2d(3, 0.01, 5)
    t2 = b2.add_shape(e2, 2500.0)
    b2.add_grain(t2, pos=(0.0, 0.02))
    assert np.isclose(b2.finalize("cpu").templates[t2].mass, 2500.0 * e2.area)
    with pytest.raises(ValueError, match="n_spheres"):
        shapes.spheroid(3, 0.01, 0)
    with pytest.raises(ValueError, match="aspect_ratio"):
        shapes.spheroid(0.5, 0.01, 3)


# ------------------------------------------------------------------------- mesh fitting
def test_inside_mesh_parity_matches_the_solid(rng):
    m = trimesh.creation.icosphere(3).apply_scale([1.0, 0.6, 0.4])
    axes, _ = fitting._grid(m.bounds[0], m.bounds[1], 20000)
    inside = fitting._inside_mesh(m, axes)
    G = np.stack(np.meshgrid(*axes, indexing="ij"), -1)
    f = np.sum((G / [1.0, 0.6, 0.4]) ** 2, -1)
    # away from the faceted surface the parity test agrees with the smooth solid
    assert np.all(inside[f < 0.9]) and not np.any(inside[f > 1.0])
    assert abs(inside.sum() * np.prod([a[1] - a[0] for a in axes]) / m.volume - 1) < 0.03


def test_from_mesh_box_spheres_are_inscribed_and_fit_improves():
    box = trimesh.creation.box((1.0, 0.7, 0.4))
    reps = fitting.fit_curve(box, [1, 4, 16, 40], n_samples=6000, n_surface=4000)
    assert [r.n_spheres for r in reps] == [1, 4, 16, 40]
    v = [r.volume_error for r in reps]
    assert all(a < b for a, b in zip(v, v[1:])) and v[-1] < 0
    assert reps[-1].surface_mean < reps[0].surface_mean
    s = fitting.from_mesh(box, n_spheres=16, n_samples=6000, mass="clump")
    lo, hi = np.array([-0.5, -0.35, -0.2]), np.array([0.5, 0.35, 0.2])
    assert np.all(s.centers - s.radii[:, None] >= lo - 1e-9) and np.all(s.centers + s.radii[:, None] <= hi + 1e-9)
    # the largest ball is the biggest that fits: radius half the smallest side
    assert np.isclose(s.radii.max(), 0.2, atol=0.02)
    assert np.isclose(s.fit_report.volume_error, reps[2].volume_error, atol=1e-9)
    # mass="clump": the union's properties, against an independent estimate
    v_union = union_mass_properties(s.centers, s.radii)[0]
    assert np.isclose(s.volume, v_union, rtol=1e-6)


def test_from_mesh_ellipsoid_report_and_mass_choice():
    m = trimesh.creation.icosphere(3).apply_scale([1.0, 0.6, 0.4])
    s = fitting.from_mesh(m, n_spheres=30, n_samples=8000)
    rep = s.fit_report
    assert rep.n_spheres == 30 and rep.coverage > 0.9
    assert -0.12 < rep.volume_error < 0 and rep.inertia_error < 0.2 and rep.surface_mean < 0.02
    # mass="mesh": the grain has the mesh's own mass properties
    assert np.isclose(s.volume, m.volume) and np.allclose(s.inertia, m.moment_inertia)
    assert abs(abs(s.axis[0]) - 1) < 1e-6  # long axis along x
    b = gw.ModelBuilder()
    t = b.add_shape(s, 2000.0)
    b.add_grains(t, np.zeros((1, 3)), np.array([[0, 0, 0, 1.0]]))
    assert np.isclose(b.finalize("cpu").templates[t].mass, 2000.0 * m.volume)
    # coverage stop
    s2 = fitting.from_mesh(m, coverage=0.8, n_samples=8000)
    assert s2.fit_report.coverage >= 0.8 and len(s2.radii) < 30


def test_bad_meshes_and_fit_arguments_are_refused():
    m = trimesh.creation.icosphere(2)
    open_mesh = trimesh.Trimesh(m.vertices, m.faces[:-3], process=False)
    with pytest.raises(ValueError, match="watertight"):
        fitting.from_mesh(open_mesh, n_spheres=3)
    with pytest.raises(TypeError, match="trimesh.Trimesh"):
        fitting.from_mesh(np.zeros((4, 3)), n_spheres=3)
    inv = m.copy()
    inv.invert()
    with pytest.raises(ValueError, match="volume must be > 0"):
        fitting.from_mesh(inv, n_spheres=3)
    with pytest.raises(ValueError, match="empty"):
        fitting.from_mesh(trimesh.Trimesh(), n_spheres=3)
    with pytest.raises(ValueError, match="n_spheres"):
        fitting.from_mesh(m, n_spheres=0)
    with pytest.raises(ValueError, match="coverage"):
        fitting.from_mesh(m, coverage=1.5)
    with pytest.raises(ValueError, match="mass"):
        fitting.from_mesh(m, n_spheres=2, mass="foo")
    with pytest.raises(ValueError, match="radii must be > 0"):
        shapes.Shape(np.zeros((2, 3)), np.array([0.1, -0.1]))
    with pytest.raises(ValueError, match="at least one"):
        shapes.Shape(np.zeros((0, 3)), np.zeros(0))


# ---------------------------------------------------------------------- polygons (2D)
def test_from_polygon_square_disks_inscribed_and_fit_improves():
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1.0]])
    reps = fitting.fit_curve(sq, [1, 5, 20], n_samples=6000, n_surface=4000)
    v = [r.volume_error for r in reps]
    assert v[0] < v[1] < v[2] < 0
    assert np.isclose(v[0], np.pi / 4 - 1, atol=0.01)  # one disk: the inscribed circle
    s = fitting.from_polygon(sq, n_disks=20, n_samples=6000, mass="clump")
    assert np.all(s.centers - s.radii[:, None] >= -1e-9) and np.all(s.centers + s.radii[:, None] <= 1 + 1e-9)
    assert np.isclose(s.area, shapes2d.union_mass_properties_2d(s.centers, s.radii)[0])
    sp = fitting.from_polygon(sq, n_disks=20, n_samples=6000)
    assert np.isclose(sp.area, 1.0) and np.allclose(sp.centroid, [0.5, 0.5])
    gw.ModelBuilder(dim=2).add_shape(sp, 1000.0)


def test_bad_polygons_are_refused():
    with pytest.raises(ValueError, match="simple"):
        fitting.from_polygon([[0, 0], [1, 1], [1, 0], [0, 1]], n_disks=3)
    with pytest.raises(ValueError, match="at least 3"):
        fitting.from_polygon([[0, 0], [1, 1]], n_disks=3)
    with pytest.raises(ValueError, match="area must be > 0"):
        fitting.from_polygon([[0, 0], [1, 1], [2, 2]], n_disks=3)
    with pytest.raises(ValueError, match="finite"):
        fitting.from_polygon([[0, 0], [1, np.nan], [2, 0]], n_disks=3)
    with pytest.raises(ValueError, match="shape"):
        fitting.from_polygon(np.zeros((4, 3)), n_disks=3)


# ------------------------------------------------------------------ spherical harmonics
def test_real_harmonics_are_orthonormal_and_match_the_complex_basis(rng):
    x, w = np.polynomial.legendre.leggauss(20)
    ph = (np.arange(40) + 0.5) * 2 * np.pi / 40
    ct, pp = np.meshgrid(x, ph, indexing="ij")
    wd = np.repeat(w, 40) * 2 * np.pi / 40
    Y = harmonics.real_harmonics(4, np.arccos(ct.ravel()), pp.ravel()).reshape(len(wd), -1)
    n, m = np.meshgrid(range(5), range(-4, 5), indexing="ij")
    ok = (np.abs(m) <= n).ravel()
    G = np.einsum("p,pi,pj->ij", wd, Y[:, ok], Y[:, ok])
    np.testing.assert_allclose(G, np.eye(ok.sum()), atol=1e-12)
    # a real surface written in the complex basis: a_n,-m = (-1)^m conj(a_nm)
    N = 3
    ac = np.zeros((N + 1, 2 * N + 1), complex)
    ac[0, N] = 3.0
    ac[2, N + 1] = 0.2 + 0.1j
    ac[2, N - 1] = -np.conj(ac[2, N + 1])
    ac[3, N] = 0.15
    th, phi = rng.uniform(0, np.pi, 50), rng.uniform(-np.pi, np.pi, 50)
    r_c = harmonics.sh_radius(ac, th, phi, basis="complex")
    # the same surface in the real basis: a_real(n, +-m) from Re / Im of the complex pair
    ar = np.zeros((N + 1, 2 * N + 1))
    ar[0, N], ar[3, N] = 3.0, 0.15
    ar[2, N + 1] = -np.sqrt(2) * ac[2, N + 1].real
    ar[2, N - 1] = np.sqrt(2) * ac[2, N + 1].imag
    np.testing.assert_allclose(harmonics.sh_radius(ar, th, phi), r_c, atol=1e-12)


def test_sh_mesh_sphere_and_errors():
    N = 2
    a = np.zeros((N + 1, 2 * N + 1))
    a[0, N] = np.sqrt(4 * np.pi)  # r = 1
    m = harmonics.sh_mesh(a, subdivisions=4)
    assert m.is_watertight and abs(m.volume / (4 / 3 * np.pi) - 1) < 3e-3  # facets: -2.2e-3
    st = harmonics.shape_statistics(m)
    assert st["elongation"] > 0.99 and st["sphericity"] > 0.995
    a[2, N] = 2 * np.sqrt(4 * np.pi)  # r = 1 + 2 * sqrt(5) P2(cos theta): negative at the equator
    with pytest.raises(ValueError, match="star-shaped"):
        harmonics.sh_mesh(a)
    with pytest.raises(ValueError, match="shape"):
        harmonics.sh_mesh(np.zeros((3, 4)))
    bad = np.zeros((3, 5))
    bad[0, 0] = 1.0
    with pytest.raises(ValueError, match=r"\|m\| > n"):
        harmonics.sh_mesh(bad)


def test_shape_statistics_of_an_ellipsoid():
    m = trimesh.creation.icosphere(5).apply_scale([1.0, 0.6, 0.4])
    st = harmonics.shape_statistics(m)
    assert np.isclose(st["elongation"], 0.6, atol=2e-3) and np.isclose(st["flatness"], 0.4 / 0.6, atol=3e-3)


def test_random_grains_meet_the_requested_statistics():
    gs = harmonics.random_grains(6, elongation=0.65, flatness=0.75, roughness=0.04, beta=1.5, degree=8,
                                 seed=2, subdivisions=3)
    s = gs.summary()
    assert abs(s["elongation"]["mean"] - 0.65) < 0.01 and abs(s["flatness"]["mean"] - 0.75) < 0.01
    assert s["elongation"]["std"] > 0  # statistically identical, not identical
    D = np.array(s["descriptors_mean"])
    np.testing.assert_allclose(D[3:], 0.04 * (np.arange(3, 9) / 3.0) ** -1.5, rtol=1e-9)
    for mesh in gs.meshes:
        assert mesh.is_watertight and np.isclose((6 * mesh.volume / np.pi) ** (1 / 3), 1.0)
    again = harmonics.random_grains(6, elongation=0.65, flatness=0.75, roughness=0.04, beta=1.5, degree=8,
                                    seed=2, subdivisions=3)
    assert all(np.array_equal(a, b) for a, b in zip(gs.coeffs, again.coeffs))
    # a fitted clump of one of them goes into the builder
    c = fitting.from_mesh(gs.meshes[0], n_spheres=8, n_samples=4000, report=False)
    gw.ModelBuilder().add_shape(c, 2500.0)
    with pytest.raises(ValueError, match="elongation"):
        harmonics.random_grains(2, elongation=0.2)


# ----------------------------------------------------------------------- solid fraction
def test_solid_fraction_cells_cut_by_a_sphere_are_exact_eighths():
    # a sphere centred on a grid node: each of the 8 cells around it holds V / 8
    r = 0.8
    f = solid_fraction([[0.0, 0, 0]], [r], lo=(-1, -1, -1), hi=(1, 1, 1), shape=(2, 2, 2), sub=40)
    np.testing.assert_allclose(f, np.full((2, 2, 2), 4 / 3 * np.pi * r**3 / 8), rtol=2e-3)
    # 2D: a disk centred on a node, four quarters
    f2 = solid_fraction([[0.0, 0.0]], [r], lo=(-1, -1), hi=(1, 1), shape=(2, 2), sub=200)
    np.testing.assert_allclose(f2, np.full((2, 2), np.pi * r**2 / 4), rtol=1e-3)
    with pytest.raises(ValueError, match="entries"):
        solid_fraction([[0.0, 0.0]], [r], lo=(-1, -1, -1), hi=(1, 1, 1), shape=(2, 2, 2))
    with pytest.raises(ValueError, match="radii"):
        solid_fraction([[0.0, 0, 0]], [-1.0], lo=(-1, -1, -1), hi=(1, 1, 1), shape=(2, 2, 2))


def test_solid_fraction_field_of_a_packing_counts_overlap_once():
    b = gw.ModelBuilder()
    t = b.add_shape(shapes.rod(3.0, 0.01, n_spheres=5), 2500.0)  # overlapping spheres
    b.add_grains(t, np.array([[0.0, 0, 0.01], [0.0, 0.03, 0.01]]), np.tile([0, 0, 0, 1.0], (2, 1)))
    model = b.finalize("cpu")
    st = {"x": model.x0, "q": model.q0}
    f = analysis.solid_fraction_field(model, st, lo=(-0.02, -0.01, 0.0), hi=(0.02, 0.04, 0.02),
                                         cells=(4, 5, 2), sub=12)
    vol = f.sum() * (0.04 / 4) * (0.05 / 5) * (0.02 / 2)
    v_rod = model.templates[0].mass / 2500.0
    assert abs(vol / (2 * v_rod) - 1) < 0.01


# ------------------------------------------------------------------- shapes in scenes
def test_column_of_fitted_grains_settles_without_overlap_or_energy_gain():
    from grainwarp.scenes import ColumnSetup, column_collapse

    gs = harmonics.random_grains(2, degree=6, size=0.006, seed=4, subdivisions=3)
    clumps = [fitting.from_mesh(m, n_spheres=6, n_samples=3000, report=False) for m in gs.meshes]
    setup = ColumnSetup(n_grains=12, shape=clumps, L0=0.03, width=0.03, density=2650.0)
    b, walls = column_collapse(setup)
    model = b.finalize("cpu")  # the builder refuses overlapping starts
    assert model.n_bodies == 12 and len(model.templates) == 2
    assert np.bincount(model.body_template).tolist() == [6, 6]
    sim = gw.Simulation(model, dt=2e-4, solver=gw.SolverSettings(tol=1e-4, max_iter=200))
    heights = []
    for _ in range(6):
        sim.step(100)
        st = sim.state.numpy()
        heights.append(st["x"][:, 2].mean())
    st = sim.state.numpy()
    assert np.all(np.isfinite(st["x"])) and np.all(np.isfinite(st["v"]))
    assert heights[-1] < heights[0]  # they fell
    sx = model.sphere_world(st["x"], st["q"])
    r = model.sphere_radius.numpy()
    assert np.min(sx[:, 2] - r) > -0.1 * r.min()  # nothing sank through the floor
    s = sim.stats.summary()
    assert s["path_unresolved"] == 0 and s["ill_posed_total"] == 0


def test_sphere_and_disk_columns_do_not_start_as_perfect_stacks():
    from grainwarp.scenes import ColumnSetup, column_collapse

    for dim in (3, 2):
        b, _ = column_collapse(ColumnSetup(n_grains=40, aspect_ratio=1.0, diameter=0.005, L0=0.03, width=0.03, dim=dim))
        x = b.finalize("cpu").x0
        # grains one layer apart are never exactly above each other
        order = np.lexsort((x[:, 0], x[:, -1]))
        assert np.unique(np.round(x[order, 0], 9)).size > 0.9 * len(x)
