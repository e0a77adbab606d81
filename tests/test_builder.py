"""Model building: shapes and parameters refused where they enter, templates in their
principal frame, the dimension checks of a 2D builder, start overlaps."""

import numpy as np
import pytest
from conftest import G, posed_clump

import grainwarp as gw
from grainwarp import shapes2d
from grainwarp.model import rotate_2d_np


def one_sphere_builder():
    b = gw.ModelBuilder()
    t = b.add_shape(gw.shapes.sphere(0.01), 1000.0)
    return b, t


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize("radius", [0.0, -1.0, np.nan])
def test_bad_radius(radius):
    with pytest.raises(ValueError, match="radius"):
        gw.shapes.sphere(radius)
    with pytest.raises(ValueError, match="radii"):
        gw.shapes.Shape(np.zeros((1, 3)), np.array([radius]))


def test_bad_shapes():
    with pytest.raises(ValueError, match="at least one sphere"):
        gw.shapes.Shape(np.zeros((0, 3)), np.zeros(0))
    with pytest.raises(ValueError, match="shape"):
        gw.shapes.Shape(np.zeros((2, 3)), np.ones(3))
    with pytest.raises(ValueError, match="aspect_ratio"):
        gw.shapes.rod(0.5, 0.01)
    with pytest.raises(ValueError, match="diameter"):
        gw.shapes.rod(3.0, -0.01)
    with pytest.raises(ValueError, match="overlap"):
        gw.shapes.rod(3.0, 0.01, overlap=1.0)


@pytest.mark.parametrize("density", [0.0, -5.0, np.inf])
def test_bad_density(density):
    b = gw.ModelBuilder()
    with pytest.raises(ValueError, match="density"):
        b.add_shape(gw.shapes.sphere(0.01), density)


def test_bad_friction():
    with pytest.raises(ValueError, match="mu"):
        gw.ModelBuilder(mu=-0.1)
    b, t = one_sphere_builder()
    with pytest.raises(ValueError, match="mu"):
        b.add_plane((0, 0, 1), mu=-1.0)
    with pytest.raises(ValueError, match="mu"):
        b.add_box((0, 0, 0), (1, 1, 1), mu=np.nan)


@pytest.mark.parametrize("field,value", [("pos", (np.nan, 0, 0)), ("pos", (np.inf, 0, 0)),
                                         ("vel", (0, np.nan, 0)), ("omega", (0, 0, np.inf))])
def test_non_finite_state(field, value):
    b, t = one_sphere_builder()
    kw = {"pos": (0, 0, 0), field: value}
    with pytest.raises(ValueError, match=field):
        b.add_grain(t, **kw)
    assert b.n_bodies == 0  # nothing half-added


def test_zero_quaternion_and_shapes_of_arrays():
    b, t = one_sphere_builder()
    with pytest.raises(ValueError, match="quat"):
        b.add_grain(t, (0, 0, 0), quat=(0, 0, 0, 0))
    with pytest.raises(ValueError, match="vel has 1 rows but pos has 2"):
        b.add_grains(t, np.zeros((2, 3)), vel=np.zeros((1, 3)))
    with pytest.raises(ValueError, match="template"):
        b.add_grain(7, (0, 0, 0))


def test_empty_scene_and_bad_dt():
    b, t = one_sphere_builder()
    with pytest.raises(ValueError, match="empty"):
        b.finalize("cpu")
    b.add_grain(t, (0, 0, 0.5))
    model = b.finalize("cpu")
    for dt in (0.0, -1e-3, np.nan):
        with pytest.raises(ValueError, match="dt"):
            gw.Simulation(model, dt=dt)
    with pytest.raises(ValueError, match="relaxation"):
        gw.Simulation(model, dt=1e-3, solver=gw.SolverSettings(relaxation=1.5))
    with pytest.raises(ValueError, match="law"):
        gw.Simulation(model, dt=1e-3, law="elastic")


def test_overlapping_start_positions():
    b, t = one_sphere_builder()
    b.add_grain(t, (0, 0, 0))
    b.add_grain(t, (0.0199, 0, 0))  # 0.1 mm overlap = 1% of r: within tolerance
    b.finalize("cpu")
    b.add_grain(t, (0.0, 0.015, 0))  # 5 mm overlap with grain 0
    with pytest.raises(ValueError, match="overlap"):
        b.finalize("cpu")
    b2, t2 = one_sphere_builder()
    b2.add_grain(t2, (0, 0, 0.005))
    b2.add_plane((0, 0, 1))
    with pytest.raises(ValueError, match="wall"):
        b2.finalize("cpu")


@pytest.mark.parametrize("bad", [dict(centers=[[0, 0]], radii=[-1.0]), dict(centers=np.zeros((0, 2)), radii=[]),
                                 dict(centers=[[0, 0, 0]], radii=[1.0]), dict(centers=[[np.nan, 0]], radii=[1.0])])
def test_bad_planar_shapes(bad):
    with pytest.raises(ValueError, match="radii|centers|empty"):
        shapes2d.Shape2D(**bad)


# ---------------------------------------------------------------- templates and dimensions
def test_template_stored_in_principal_frame_3d():
    model, shape, expect = posed_clump()
    # the world sphere centres equal the shape placed by (pos, quat)
    np.testing.assert_allclose(model.sphere_world(model.x0, model.q0), expect, atol=1e-12)
    # inertia of the template is diagonal in its principal frame
    tm = model.templates[0]
    R = np.linalg.eigh(shape.inertia)[1]
    assert np.allclose(np.sort(tm.inertia), np.sort(np.linalg.eigvalsh(shape.inertia)) * 1000.0)
    assert R.shape == (3, 3)


def test_template_stored_in_principal_frame_2d():
    # a rod drawn at 30 degrees: the template's long axis is x, the grain keeps its pose
    ang = np.deg2rad(30.0)
    xs = np.linspace(-0.01, 0.01, 3)
    c = np.stack([xs * np.cos(ang), xs * np.sin(ang)], 1) + [0.1, 0.2]
    s = shapes2d.disk_cluster(c, np.full(3, 0.005))
    b = gw.ModelBuilder(dim=2)
    t = b.add_shape(s, 1000.0)
    tm = b.templates[t]
    assert abs(tm.offsets[:, 1]).max() < 1e-12
    assert tm.q_principal[0] == pytest.approx(ang)
    b.add_grain(t, (0.0, 0.0), angle=0.0)
    model = b.finalize("cpu")
    world = model.sphere_world(model.x0, model.q0)
    np.testing.assert_allclose(world, c, atol=1e-7)
    assert model.body_inertia.numpy()[0] == pytest.approx(1000.0 * s.polar_moment, rel=1e-6)


def test_builder_checks_dimensions():
    b = gw.ModelBuilder(dim=2)
    with pytest.raises(TypeError, match="Shape2D"):
        b.add_shape(gw.shapes.sphere(0.01), 1000.0)
    t = b.add_shape(shapes2d.disk(0.01), 1000.0)
    with pytest.raises(ValueError, match="pos"):
        b.add_grain(t, (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="angle"):
        b.add_grains(t, np.zeros((1, 2)), quat=np.array([[0, 0, 0, 1.0]]))
    with pytest.raises(ValueError, match="normal"):
        b.add_line((0, 0, 1))
    with pytest.raises(ValueError, match="lo"):
        b.add_box((0, 0, 0), (1, 1, 1))
    with pytest.raises(ValueError, match="vel"):
        b.add_grains(t, np.zeros((2, 2)) + [[0, 0], [0.1, 0]], vel=np.zeros((3, 2)))
    with pytest.raises(TypeError, match="Shape "):
        gw.ModelBuilder(dim=3).add_shape(shapes2d.disk(0.01), 1000.0)
    with pytest.raises(ValueError, match="dim"):
        gw.ModelBuilder(dim=4)
    b.add_grain(t, (0.0, 0.0))
    with pytest.raises(ValueError, match="overlap"):
        b.add_grain(t, (0.015, 0.0))
        b.finalize("cpu")
    model = gw.ModelBuilder(dim=2)
    model.add_grain(model.add_shape(shapes2d.disk(0.01), 1.0), (0.0, 0.0))
    with pytest.raises(ValueError, match="gravity"):
        gw.Simulation(model.finalize("cpu"), dt=1e-4, gravity=(0, 0, -G))


def test_planar_rotation_helper():
    v = np.array([[1.0, 0.0], [0.0, 2.0]])
    np.testing.assert_allclose(rotate_2d_np(np.array([np.pi / 2, np.pi / 2]), v), [[0, 1], [-2, 0]], atol=1e-15)


@pytest.mark.parametrize("dim,orientation", [(3, "lying"), (3, "flow"), (3, "across"), (3, "standing"),
                                             (3, "isotropic"), (2, "lying"), (2, "flow"), (2, "standing"),
                                             (2, "isotropic")])
def test_rods_rain_in_the_orientation_asked_for(dim, orientation):
    """ColumnSetup.orientation: the rained rods' axes lie within 5 degrees of what was
    asked (isotropic: no preferred direction), and no two grains start in contact."""
    from grainwarp.scenes import ColumnSetup, column_collapse

    setup = ColumnSetup(n_grains=400, diameter=0.005, L0=0.06, width=0.032, dim=dim, orientation=orientation)
    b, _ = column_collapse(setup)
    model = b.finalize("cpu", overlap_tol=0.0)  # refuses any overlap at the start
    ax = np.abs(model.body_axes(model.q0))
    tol = np.sin(np.deg2rad(5.0)) + 1e-9
    up = ax[:, -1]
    if orientation == "lying":
        assert up.max() <= tol and (dim == 2 or np.ptp(np.arctan2(ax[:, 1], ax[:, 0])) > 1.0)
    elif orientation == "flow":
        assert np.all(ax[:, 0] >= np.cos(np.deg2rad(5.0)) * np.cos(np.deg2rad(5.0)) - 1e-9)
    elif orientation == "across":
        assert np.all(ax[:, 1] >= np.cos(np.deg2rad(5.0)) ** 2 - 1e-9)
    elif orientation == "standing":
        assert np.all(up >= np.cos(np.deg2rad(5.0)) - 1e-9)
    else:
        from grainwarp.analysis import nematic

        assert nematic(model.body_axes(model.q0))["S"] < 0.15 and up.max() > 0.9 and up.min() < 0.1


@pytest.mark.parametrize("dim", [3, 2])
@pytest.mark.parametrize("A,T", [(0.6, 30.0), (1.0, 120.0), (0.0, 0.0)])
def test_rods_rain_from_a_given_p_theta(dim, A, T):
    """orientation "given": the rained axes lie in the flow plane, and the main job's fit
    of P(theta) = (1 + a cos 2(theta - theta*)) / pi gives back A and T within its
    standard error (sqrt(2 / n) for a); no two grains in contact at the start."""
    from grainwarp.analysis import fit_orientation, orientation_angles
    from grainwarp.scenes import ColumnSetup, column_collapse

    n = 2000
    setup = ColumnSetup(n_grains=n, diameter=0.005, L0=0.06, width=0.032, dim=dim, orientation="given",
                        orientation_a=A, orientation_theta=T)
    model = column_collapse(setup)[0].finalize("cpu", overlap_tol=0.0)
    ax = model.body_axes(model.q0)
    if dim == 3:
        assert np.abs(ax[:, 1]).max() <= np.sin(np.deg2rad(5.0)) + 1e-9  # in the x-z plane, within 5 degrees
    fit = fit_orientation(orientation_angles(ax))
    se = np.sqrt(2.0 / n)
    assert fit["n"] == n and abs(fit["a"] - A) < 4 * se + (0.02 if A == 0 else 0.0)
    if A > 0.3:
        d = (np.degrees(fit["theta_star"]) - T + 90.0) % 180.0 - 90.0
        assert abs(d) < 3.0
    with pytest.raises(ValueError, match="orientation_a must lie in"):
        column_collapse(ColumnSetup(n_grains=4, dim=dim, orientation="given", orientation_a=1.5))


def test_a_channel_narrower_than_a_rod_rains_one_row_of_rods_in_the_flow_plane():
    """orientation "given" in a 3D channel narrower than a rod's length: one row of rods,
    every centre on the mid-plane, axes within 5 degrees of the x-z plane, every sphere
    inside the side walls and no two grains touching; after a short fall they are still
    between the walls. Narrower than one turned rod: refused, naming the least width.
    A channel that holds a rod's length keeps the usual lattice."""
    from grainwarp import Simulation, SolverSettings
    from grainwarp.scenes import ColumnSetup, column_collapse

    base = dict(n_grains=60, aspect_ratio=3.0, diameter=0.005, n_spheres=5, L0=0.06, dim=3, orientation="given",
                size_spread=0.2)
    setup = ColumnSetup(width=0.008, **base)
    assert setup.monolayer() and 0.0077 < setup.width_room() < 0.008
    model = column_collapse(setup)[0].finalize("cpu", overlap_tol=0.0)
    free = ~model.body_fixed
    np.testing.assert_allclose(model.x0[free, 1], 0.004, rtol=0, atol=1e-12)
    ax = model.body_axes(model.q0)[free]
    assert np.abs(ax[:, 1]).max() <= np.sin(np.deg2rad(5.0)) + 1e-6
    r = model.sphere_radius.numpy()

    def inside(x, q):
        y = model.sphere_world(x, q)[:, 1]
        mobile = ~model.sphere_fixed
        return (y[mobile] - r[mobile]).min(), (y[mobile] + r[mobile]).max()

    lo, hi = inside(model.x0.astype(np.float64), model.q0.astype(np.float64))
    assert lo >= 0.0 and hi <= 0.008
    sim = Simulation(model, dt=2e-4, solver=SolverSettings())
    sim.step(300)
    st = sim.state.numpy()
    lo, hi = inside(st["x"].astype(np.float64), st["q"].astype(np.float64))
    assert lo > -0.01 * 0.005 and hi < 0.008 + 0.01 * 0.005  # the walls hold them (overlap < 1 % of d)
    with pytest.raises(ValueError, match="width must hold one grain on the rain lattice"):
        column_collapse(ColumnSetup(width=0.007, **base))
    wide = ColumnSetup(width=0.032, **base)
    assert not wide.monolayer()
    assert len(np.unique(np.round(column_collapse(wide)[0].finalize("cpu").x0[:, 1], 6))) > 1


def test_orientation_is_checked():
    from grainwarp.scenes import ColumnSetup, column_collapse

    with pytest.raises(ValueError, match="orientation must be one of"):
        column_collapse(ColumnSetup(n_grains=4, dim=2, orientation="across"))
    with pytest.raises(ValueError, match="orientation must be one of"):
        column_collapse(ColumnSetup(n_grains=4, orientation="upright"))


@pytest.mark.parametrize("dim,aspect,orientation", [(3, 3.0, "lying"), (3, 3.0, "standing"), (3, 1.0, None),
                                                    (2, 3.0, "isotropic"), (2, 3.0, "lying"), (2, 1.0, None)])
def test_a_size_spread_rains_grains_of_every_class_and_none_touch(dim, aspect, orientation):
    """ColumnSetup.size_spread: grains of size_classes sizes (diameter and length scaled
    together) spread uniformly over [1 - w, 1 + w] d, each class drawn about equally often,
    no two grains in contact at the start, and the same setup without a spread unchanged."""
    from grainwarp.scenes import ColumnSetup, column_collapse

    base = dict(n_grains=400, aspect_ratio=aspect, diameter=0.005, L0=0.06, width=0.032, dim=dim, orientation=orientation)
    setup = ColumnSetup(size_spread=0.3, size_classes=4, **base)
    b, _ = column_collapse(setup)
    model = b.finalize("cpu", overlap_tol=0.0)  # refuses any overlap at the start
    assert len(model.templates) == 4
    r = np.array([model.templates[t].radii.max() for t in model.body_template])
    np.testing.assert_allclose(np.unique(r) / 0.0025, [0.775, 0.925, 1.075, 1.225], rtol=1e-6)
    counts = np.bincount(model.body_template, minlength=4)
    assert counts.min() > 0.15 * 400  # 100 expected per class
    if aspect > 1:  # the length scales with the diameter
        ext = [np.ptp(model.templates[t].offsets @ model.templates[t].axis) + 2 * model.templates[t].radii.max()
               for t in range(4)]
        np.testing.assert_allclose(np.array(ext) / (2 * np.array(sorted(set(r)))), aspect, rtol=1e-6)
    one = column_collapse(ColumnSetup(**base))[0].finalize("cpu")
    again = column_collapse(ColumnSetup(size_spread=0.0, **base))[0].finalize("cpu")
    np.testing.assert_array_equal(one.x0, again.x0)


@pytest.mark.parametrize("dim,aspect,orientation", [(3, 6.0, "isotropic"), (3, 3.0, "standing"), (3, 1.0, None),
                                                    (2, 3.0, "isotropic"), (2, 1.0, None)])
def test_a_random_rain_keeps_the_lattices_orientations_and_gaps_in_a_lower_box(dim, aspect, orientation):
    """ColumnSetup.rain = "random": the same grains (classes) at the lattice rain's
    orientations, bit for bit, placed at random with every sphere pair at least 2 % of a
    diameter apart (brute force) and inside the walls; for rods of aspect 6 in 3D a rain
    many times lower than the lattice's; a bad rain or fraction is refused."""
    from grainwarp.scenes import ColumnSetup, column_collapse

    base = dict(n_grains=120, aspect_ratio=aspect, n_spheres=11 if aspect == 6 else 3, diameter=0.005, L0=0.06,
                width=0.04, dim=dim, orientation=orientation, size_spread=0.2, seed=4)
    lat = column_collapse(ColumnSetup(**base))[0].finalize("cpu")
    rnd = column_collapse(ColumnSetup(rain="random", **base))[0].finalize("cpu", overlap_tol=0.0)
    np.testing.assert_array_equal(rnd.q0, lat.q0)
    x = rnd.sphere_world(rnd.x0, rnd.q0)[:, :dim].astype(np.float64)
    r = rnd.sphere_radius.numpy().astype(np.float64)
    body = rnd.sphere_body.numpy()
    dist = np.linalg.norm(x[:, None] - x[None], axis=-1) - r[:, None] - r[None]
    other = body[:, None] != body[None]
    assert dist[other].min() >= 0.02 * ColumnSetup(**base).max_diameter() - 1e-6  # the gap: 2 % of the largest class's d
    assert (x[:, 0] - r).min() > 0 and (x[:, 0] + r).max() < 0.06 and (x[:, -1] - r).min() > 0
    if dim == 3:
        assert (x[:, 1] - r).min() > 0 and (x[:, 1] + r).max() < 0.04
    top = lambda m: float(m.x0[:, -1].max())  # noqa: E731
    if aspect == 6.0:
        assert top(rnd) < 0.25 * top(lat)
    with pytest.raises(ValueError, match="rain"):
        column_collapse(ColumnSetup(rain="poured", **base))
    with pytest.raises(ValueError, match="rain_fraction"):
        column_collapse(ColumnSetup(rain="random", rain_fraction=0.8, **base))


@pytest.mark.parametrize("dim,aspect,orientation", [(3, 3.0, "flow"), (3, 3.0, "across"), (3, 3.0, "standing"),
                                                    (3, 1.0, None), (2, 3.0, "lying"), (2, 3.0, "standing"),
                                                    (2, 1.0, None)])
def test_a_packed_rain_places_the_grains_packed_along_an_axis_none_touching(dim, aspect, orientation):
    """ColumnSetup.rain = "packed": every grain placed, exactly along the axis asked for,
    every sphere pair of two grains at least the 2 % gap apart (brute force), inside the walls
    and the box behind the gate, from the floor up; the rods fill more than 0.4 of the box
    they stand in, 1.5 times the lattice rain's fraction or more (2D: 1.2); the rows are shifted so
    that no two layers line up; the same seed gives the same bits (a resumed run rebuilds
    it); rods lying at random azimuths (3D) or isotropic refused."""
    from grainwarp.scenes import PACKED_GAP, ColumnSetup, column_collapse

    d = 0.005
    base = dict(n_grains=600, aspect_ratio=aspect, n_spheres=5 if aspect > 1 else 1, diameter=d, L0=0.12,
                width=0.08, dim=dim, orientation=orientation, seed=3)
    model = column_collapse(ColumnSetup(rain="packed", **base))[0].finalize("cpu", overlap_tol=0.0)
    assert model.n_bodies == 600
    again = column_collapse(ColumnSetup(rain="packed", **base))[0].finalize("cpu")  # a resume rebuilds it
    np.testing.assert_array_equal(again.x0, model.x0)
    ax = model.body_axes(model.q0)
    want = {"flow": 0, "lying": 0, "across": 1, "standing": dim - 1}.get(orientation)
    if want is not None:
        np.testing.assert_allclose(np.abs(ax[:, want]), 1.0, atol=1e-6)
    x = model.sphere_world(model.x0, model.q0)[:, :dim].astype(np.float64)
    r = model.sphere_radius.numpy().astype(np.float64)
    body = model.sphere_body.numpy()
    dist = np.linalg.norm(x[:, None] - x[None], axis=-1) - r[:, None] - r[None]
    other = body[:, None] != body[None]
    assert dist[other].min() >= PACKED_GAP * d * (1 - 1e-3)
    assert (x[:, 0] - r).min() > 0 and (x[:, 0] + r).max() < 0.12 and (x[:, -1] - r).min() >= -1e-9
    if dim == 3:
        assert (x[:, 1] - r).min() > 0 and (x[:, 1] + r).max() < 0.08
    if aspect > 1:  # grains' volume over the box they fill
        vol = float(np.sum([model.templates[t].mass / model.templates[t].density for t in model.body_template]))
        top = float((x[:, -1] + r).max())
        box = 0.12 * top * (0.08 if dim == 3 else 1.0)
        lat = column_collapse(ColumnSetup(**base))[0].finalize("cpu")
        xl = lat.sphere_world(lat.x0, lat.q0)[:, :dim].astype(np.float64)
        box_lat = 0.12 * float((xl[:, -1] + r).max()) * (0.08 if dim == 3 else 1.0)
        assert vol / box > 0.4 and vol / box > (1.5 if dim == 3 else 1.2) * vol / box_lat
    layer = np.floor(model.x0[:, dim - 1] / (2 * model.x0[:, dim - 1].min()) + 1e-6)  # centres at (k + 1/2) pitches
    firsts = [model.x0[layer == k, 0].min() for k in np.unique(layer)[:4]]
    assert len(set(np.round(firsts, 6))) > 1  # the rows are shifted
    with pytest.raises(ValueError, match="packed"):
        if dim == 3 and aspect > 1:
            column_collapse(ColumnSetup(rain="packed", **{**base, "orientation": "lying"}))
        else:
            column_collapse(ColumnSetup(rain="packed", **{**base, "orientation": "isotropic", "aspect_ratio": 3.0,
                                                          "n_spheres": 3}))


def test_size_spread_is_checked():
    from grainwarp import shapes
    from grainwarp.scenes import ColumnSetup, column_collapse

    with pytest.raises(ValueError, match=r"size_spread must lie in \[0, 0.5\], got 0.6"):
        column_collapse(ColumnSetup(n_grains=4, size_spread=0.6))
    with pytest.raises(ValueError, match="size_classes must be an integer"):
        column_collapse(ColumnSetup(n_grains=4, size_spread=0.1, size_classes=0))
    with pytest.raises(ValueError, match="scales one shape .* got a list of 2 shapes"):
        column_collapse(ColumnSetup(n_grains=4, size_spread=0.1, shape=[shapes.sphere(0.005), shapes.sphere(0.004)]))
    with pytest.raises(ValueError, match="factor must be > 0, got -1"):
        shapes.sphere(0.005).scaled(-1)


@pytest.mark.parametrize("dim", [2, 3])
def test_a_size_spread_of_one_given_shape_scales_it_as_a_whole(dim):
    """ColumnSetup(shape=S, size_spread=w): the templates are S scaled by the class factors,
    with the mass properties of the same shape built at that size from scratch (the union's
    own computation, not the scaling formulas), and no two grains touch at the start."""
    from grainwarp import shapes, shapes2d
    from grainwarp.scenes import ColumnSetup, column_collapse

    make = (lambda d: shapes2d.ellipse_2d(3.0, d, 5)) if dim == 2 else (lambda d: shapes.spheroid(3.0, d, 5))
    setup = ColumnSetup(n_grains=200, dim=dim, shape=make(0.005), size_spread=0.2, size_classes=4, L0=0.06,
                        width=0.04)
    scales = setup.size_scales()
    np.testing.assert_allclose(scales, [0.85, 0.95, 1.05, 1.15])
    for got, f in zip(setup.grain_shapes(), scales):
        ref = make(0.005 * f)
        # (the inscribed balls come from a numerical fit, linear in the size to about 1e-9)
        np.testing.assert_allclose(got.radii, ref.radii, rtol=1e-7)
        np.testing.assert_allclose(got.centers, ref.centers, rtol=1e-7, atol=1e-10)
        if dim == 2:
            np.testing.assert_allclose(got.area, ref.area, rtol=1e-7)
            np.testing.assert_allclose(got.second_moment, ref.second_moment, rtol=1e-7, atol=1e-7 * ref.polar_moment)
        else:
            np.testing.assert_allclose(got.volume, ref.volume, rtol=1e-7)
            np.testing.assert_allclose(got.inertia, ref.inertia, rtol=1e-7, atol=1e-7 * np.abs(ref.inertia).max())
        assert got.mass_method == ref.mass_method
    b, _ = column_collapse(setup)
    model = b.finalize("cpu", overlap_tol=0.0)
    assert np.bincount(model.body_template, minlength=4).min() > 0.15 * 200
