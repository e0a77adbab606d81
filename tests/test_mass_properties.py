"""Mass properties of grains: unions of overlapping spheres (3D, over the power diagram)
and of disks (2D, exact), cluster sums for separate ones, dense rows tending to capsules
and stadia, and the solid fraction of unions."""

import numpy as np
import pytest

import grainwarp as gw
from grainwarp import shapes2d
from grainwarp.union import solid_fraction, union_mass_properties


def test_shape_mass_properties():
    s = gw.shapes.sphere(0.02)
    assert np.isclose(s.volume, 4 / 3 * np.pi * 0.02**3)
    np.testing.assert_allclose(s.inertia, np.eye(3) * 0.4 * s.volume * 0.02**2, rtol=1e-12)
    # two overlapping spheres: lens subtracted once
    r, dd = 1.0, 1.0
    rod = gw.shapes.rod(1.5, 2.0, n_spheres=2)  # centres 1 apart, radius 1
    lens = np.pi * (4 * r + dd) * (2 * r - dd) ** 2 / 12
    assert np.isclose(rod.volume, 2 * 4 / 3 * np.pi - lens, rtol=1e-10)
    # a dense rod of spheres tends to the capsule
    cap = gw.shapes.rod(4.0, 1.0, n_spheres=200)
    L, R = 3.0, 0.5
    assert np.isclose(cap.volume, np.pi * R**2 * L + 4 / 3 * np.pi * R**3, rtol=1e-4)
    ix = np.pi * R**4 * L / 2 + 8 / 15 * np.pi * R**5
    assert np.isclose(cap.inertia[0, 0], ix, rtol=1e-3)
    # separate spheres: sums with the parallel-axis term
    cl = gw.shapes.Shape(np.array([[-1.0, 0, 0], [1.0, 0, 0]]), np.array([0.5, 0.5]))
    v1 = 4 / 3 * np.pi * 0.125
    assert np.isclose(cl.inertia[1, 1], 2 * (0.4 * v1 * 0.25 + v1 * 1.0))


def test_two_sphere_lens():
    r, d = 1.0, 1.0
    v, c, J, err = union_mass_properties([[0, 0, 0], [d, 0, 0]], [r, r])
    lens = np.pi * (4 * r + d) * (2 * r - d) ** 2 / 12
    assert abs(v - (2 * 4 / 3 * np.pi * r**3 - lens)) < 1e-5 * v
    # 1e-5, not 1e-6: each sphere's quadrature nodes are turned differently, so the
    # exact left-right cancellation of the centroid's y, z parts is gone (2.9e-6 here)
    np.testing.assert_allclose(c, [0.5, 0, 0], atol=1e-5)
    assert err < 1e-3
    # the same union as a solid of revolution (rod)
    rod = gw.shapes.rod(1.5, 2.0, n_spheres=2)
    np.testing.assert_allclose(np.diag(J), np.diag(rod.inertia), rtol=1e-4)


def test_random_clump_against_monte_carlo(rng):
    cc = rng.normal(scale=0.6, size=(6, 3))
    rr = rng.uniform(0.4, 0.9, 6)
    v, c, J, err = union_mass_properties(cc, rr)
    n = 1_000_000
    lo, hi = (cc - rr[:, None]).min(0), (cc + rr[:, None]).max(0)
    p = rng.uniform(lo, hi, (n, 3))
    inside = np.zeros(n, bool)
    for ci, ri in zip(cc, rr):
        inside |= ((p - ci) ** 2).sum(1) <= ri**2
    box = np.prod(hi - lo)
    f = inside.mean()
    sigma = box * np.sqrt(f * (1 - f) / n)
    assert abs(v - f * box) < 4 * sigma
    q = p[inside]
    assert np.linalg.norm(c - q.mean(0)) < 4 * q.std(0).max() / np.sqrt(len(q))
    # a union is smaller than the sum of its spheres
    assert v < np.sum(4 / 3 * np.pi * rr**3)


def test_shape_uses_the_union_for_overlapping_spheres():
    s = gw.shapes.Shape(np.array([[0, 0, 0], [1.0, 0, 0]]), np.array([1.0, 1.0]))
    assert s.mass_method.startswith("union")
    lens = np.pi * 5 / 12
    assert abs(s.volume - (8 / 3 * np.pi - lens)) < 1e-4
    sep = gw.shapes.Shape(np.array([[0, 0, 0], [3.0, 0, 0]]), np.array([1.0, 1.0]))
    assert sep.mass_method == "cluster-sum"


def test_solid_fraction_counts_overlap_once():
    # two overlapping spheres inside a box of 8^3 cells
    c = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    r = np.array([1.0, 1.0])
    frac = solid_fraction(c, r, lo=(-1.5, -1.5, -1.5), hi=(2.5, 1.5, 1.5), shape=(16, 12, 12), sub=6)
    cell = (4.0 / 16) * (3.0 / 12) * (3.0 / 12)
    v_union = 8 / 3 * np.pi - np.pi * 5 / 12
    assert abs(frac.sum() * cell - v_union) < 0.01 * v_union
    assert frac.max() <= 1.0 and frac.min() >= 0.0
    assert np.isclose(frac[6, 6, 6], 1.0)  # a cell deep inside


def test_union_rays_dense_rod_tends_to_the_capsule_within_its_error_estimate():
    from grainwarp.targets import Capsule

    x = np.linspace(-1.0, 1.0, 41)
    c = np.stack([x, 0 * x, 0 * x], 1)
    v, com, J, err = union_mass_properties(c, np.full(41, 0.5))
    # the 41-ball rod against its capsule: the gap is the valleys between balls,
    # computed exactly for the same rod by the solid of revolution
    vr, _, Jr = gw.shapes.revolution_mass_properties(x, np.full(41, 0.5))
    assert abs(v - vr) <= max(10 * err * vr, 1e-6 * vr)
    np.testing.assert_allclose(np.diag(J), np.diag(Jr), rtol=max(10 * err, 1e-5))
    vc, _, Jc = Capsule(2.0, 0.5).mass_properties()
    assert -2e-3 < v / vc - 1 < 0  # the capsule is the limit, from below


def test_union_of_nested_and_repeated_spheres_is_the_outer_sphere():
    c = np.array([[0.0, 0, 0], [0.2, 0.1, 0], [0.0, 0, 0], [0.0, 0, 0]])
    r = np.array([1.0, 0.3, 1.0, 0.5])  # a sphere inside, a duplicate, a concentric one
    v, com, J, err = union_mass_properties(c, r)
    assert abs(v / (4 / 3 * np.pi) - 1) < 1e-9
    np.testing.assert_allclose(com, 0, atol=1e-9)
    np.testing.assert_allclose(J, 0.4 * 4 / 3 * np.pi * np.eye(3), atol=1e-9)


# ---------------------------------------------------------------------- 2D unions (exact)
def test_union_of_two_disks_is_disk_area_minus_lens():
    r, d = 0.01, 0.012
    A, com, J = shapes2d.union_mass_properties_2d([[0, 0], [d, 0]], [r, r])
    lens = 2 * r * r * np.arccos(d / (2 * r)) - 0.5 * d * np.sqrt(4 * r * r - d * d)
    assert abs(A - (2 * np.pi * r * r - lens)) < 1e-12 * A
    np.testing.assert_allclose(com, [d / 2, 0], atol=1e-15)
    # the sum of two disks would count the lens twice
    A_sum = shapes2d.cluster_mass_properties_2d([[0, 0], [d, 0]], [r, r])[0]
    assert A_sum - A == pytest.approx(lens, rel=1e-9)


def test_dense_rod_of_disks_tends_to_the_stadium():
    r, span = 1.0, 2.0
    # stadium: a 2r x span rectangle and two half disks
    area = np.pi * r * r + 2 * r * span
    half = np.pi * r * r / 2 * span**2 / 4 + span * 2 / 3 * r**3 + np.pi * r**4 / 4
    polar = 2 * half + span * 2 * r * (span**2 + 4 * r * r) / 12
    errs = []
    for n in (5, 20, 80):
        s = shapes2d.rod_2d(1 + span / (2 * r), 2 * r, n_disks=n)
        errs.append((abs(s.area - area) / area, abs(s.polar_moment - polar) / polar))
        assert s.mass_method.startswith("union")
    errs = np.array(errs)
    assert np.all(np.diff(errs, axis=0) < 0), errs  # converges as disks are added
    assert errs[-1].max() < 2e-4


def test_union_matches_monte_carlo(rng):
    c = rng.uniform(-1, 1, (6, 2))
    r = rng.uniform(0.4, 0.9, 6)
    A, com, J = shapes2d.union_mass_properties_2d(c, r)
    n = 400_000
    p = rng.uniform(-2, 2, (n, 2))
    inside = (np.linalg.norm(p[:, None] - c[None], axis=2) < r).any(1)
    frac = inside.mean()
    assert abs(A - 16 * frac) < 4 * 16 * np.sqrt(frac * (1 - frac) / n)
    pin = p[inside]
    np.testing.assert_allclose(com, pin.mean(0), atol=4 * pin.std(0).max() / np.sqrt(len(pin)))
    np.testing.assert_allclose(J / A, np.cov(pin.T), atol=6e-3)


def test_disjoint_disks_use_the_cluster_sum_and_agree_with_the_union():
    c = np.array([[0.0, 0.0], [0.03, 0.0], [0.0, 0.025]])
    r = np.array([0.01, 0.008, 0.012])
    s = shapes2d.disk_cluster(c, r)
    assert s.mass_method == "cluster-sum"
    A, com, J = shapes2d.union_mass_properties_2d(c, r)
    assert s.area == pytest.approx(A, rel=1e-12)
    np.testing.assert_allclose(s.second_moment, J, rtol=1e-10, atol=1e-18)
