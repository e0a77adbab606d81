"""Contact-network and orientation measures against brute-force loops, analytic limits
and hand-built networks."""

import numpy as np
import pytest
from conftest import DIMS, small_column

import grainwarp as gw
from grainwarp import analysis


def brute_coordination(c, n, dim, tol=1e-6, least=2):
    """Loops over contacts and grains: the definitions of `analysis.coordination`."""
    pn = c["P"][:, 0]
    keep = pn > tol * pn.max()
    nb = [set() for _ in range(n)]
    walls = [set() for _ in range(n)]
    for k in np.flatnonzero(keep):
        a, b = int(c["body_a"][k]), int(c["body_b"][k])
        if b >= 0:
            nb[a].add(b)
            nb[b].add(a)
        else:
            walls[a].add(int(c["partner"][k]))
    pairs = sum(len(s) for s in nb) // 2
    alive = set(range(n))
    changed = True
    while changed:
        changed = False
        for g in sorted(alive):
            if len(nb[g] & alive) + len(walls[g]) < least:
                alive.discard(g)
                changed = True
    live = sum(len(nb[g] & alive) for g in alive) // 2
    return 2 * pairs / n, 2 * live / max(len(alive), 1), 1 - len(alive) / n


@DIMS
def test_coordination_of_a_settled_column_matches_the_loops(dim):
    sim, _ = small_column(dim, n=60)
    sim.step(1500)
    c = sim.contact_arrays()
    got = analysis.coordination(c, sim.model.n_bodies, dim)
    z, z_nr, rattlers = brute_coordination(c, sim.model.n_bodies, dim)
    assert got["z"] == pytest.approx(z) and got["z_no_rattlers"] == pytest.approx(z_nr)
    assert got["rattler_fraction"] == pytest.approx(rattlers)
    assert 2.0 < got["z"] < 8 and got["z_no_rattlers"] >= got["z"] and got["rattler_fraction"] < 0.5
    strict = analysis.coordination(c, sim.model.n_bodies, dim, min_neighbours=dim + 1)
    assert strict["z_no_rattlers"] == pytest.approx(brute_coordination(c, sim.model.n_bodies, dim, least=dim + 1)[1])
    m = analysis.network_measures(sim.model, sim.state.numpy(), c, sim.dt)
    assert 0 <= m["sliding_fraction"] <= 1 and m["mean_force"] > 0 and 0 <= m["nematic_S"] <= 1
    # the mean normal force carries the weight: sum of floor forces = total weight
    floor = (c["body_b"] < 0) & (c["normal"][:, -1] < -0.99)  # n points from the grain to the wall
    weight = float(np.sum(sim.model.body_mass_host)) * 9.81
    assert np.sum(c["P"][floor, 0]) / sim.dt == pytest.approx(weight, rel=0.05)


def test_rattlers_are_removed_repeatedly():
    """A chain 0-1-2-3 in 2D hanging from a wall at 0: grain 3 has one neighbour, and once
    it goes so does each next one; a triangle on walls keeps its grains."""
    P = np.array([[1.0, 0]] * 4)
    chain = dict(P=P, body_a=np.array([0, 1, 2, 0]), body_b=np.array([1, 2, 3, -1]), partner=np.array([0, 0, 0, 100]))
    got = analysis.coordination(chain, 4, 2)
    assert got["z"] == pytest.approx(1.5) and got["rattler_fraction"] == 1.0 and got["z_no_rattlers"] == 0.0
    tri = dict(P=np.array([[1.0, 0]] * 6), body_a=np.array([0, 1, 0, 0, 1, 2]), body_b=np.array([1, 2, 2, -1, -1, -1]),
               partner=np.array([0, 0, 0, 50, 50, 50]))
    got = analysis.coordination(tri, 3, 2)
    assert got["z"] == 2.0 and got["z_with_walls"] == 3.0 and got["rattler_fraction"] == 0.0


def test_two_contacts_between_one_pair_are_one_neighbour_and_idle_contacts_do_not_count():
    c = dict(P=np.array([[1.0, 0, 0], [2.0, 0, 0], [0.0, 0, 0]]), body_a=np.array([0, 0, 1]),
             body_b=np.array([1, 1, 2]), partner=np.array([0, 0, 0]))
    got = analysis.coordination(c, 3, 3)
    assert got["z"] == pytest.approx(2 / 3) and got["force_bearing_contacts"] == 2


@pytest.mark.parametrize("d,aligned", [(2, 2.0), (3, 7.5)])
def test_fabric_and_nematic_limits(d, aligned):
    rng = np.random.default_rng(1)
    u = rng.normal(size=(40000, d))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    iso = analysis.fabric(u)
    np.testing.assert_allclose(iso["F"], np.eye(d) / d, atol=0.01)
    assert iso["anisotropy"] < 0.1 and abs(analysis.nematic(u)["S"]) < 0.02
    one = np.tile(np.eye(d)[-1], (10, 1))
    assert analysis.fabric(one)["anisotropy"] == pytest.approx(aligned)
    assert analysis.nematic(one)["S"] == pytest.approx(1.0)
    # the 2D fabric fit: normals drawn from (1 + a cos 2 theta) / 2 pi give back a
    if d == 2:
        a = 0.6
        th = rng.uniform(0, 2 * np.pi, 400000)
        th = th[rng.uniform(0, 1 + a, len(th)) < 1 + a * np.cos(2 * th)]
        assert analysis.fabric(np.stack([np.cos(th), np.sin(th)], 1))["anisotropy"] == pytest.approx(a, abs=0.01)


def test_force_distribution_and_sliding_fraction():
    P = np.array([[1.0, 0.5, 0.0], [3.0, 0.3, 0.0], [2.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    c = dict(P=P, mu=np.array([0.5, 0.5, 0.5, 0.5]))
    f = analysis.force_distribution(c, dt=0.5, bins=10, f_max=5.0)
    assert f["mean"] == pytest.approx(4.0) and f["strong"] == pytest.approx(1 / 3)
    assert np.sum(f["density"] * np.diff(f["edges"])) == pytest.approx(1.0)
    assert analysis.sliding_fraction(c) == pytest.approx(1 / 3)  # only the first is at |P_T| = mu P_n


@pytest.mark.parametrize("dim,floor", [(3, "smooth"), (2, "smooth"), (3, "glued"), (2, "glued")])
def test_device_network_measures_match_the_host_ones_per_scene(dim, floor):
    """The contact network reduced on the device gives, for each scene of an ensemble, the
    host measures of that scene's contacts: the same counts, the same fabric and forces to
    round-off; on a glued floor both count its fixed grains as walls, not as grains."""
    from grainwarp.scenes import ColumnSetup, column_ensemble

    setup = ColumnSetup(n_grains=30, diameter=0.005, L0=0.05 if dim == 3 else 0.08, width=0.032, dim=dim,
                        floor=floor, floor_length=0.06 if dim == 3 else 0.1)
    b, _ = column_ensemble(setup, (1, 4))
    sim = gw.Simulation(b.finalize("cpu"), dt=2e-4, solver=gw.SolverSettings(tol=1e-3, max_iter=60))
    sim.step(400 if floor == "smooth" else 800)  # on the bed, the rain lands later
    dev = analysis.device_network_measures(sim)
    assert len(dev) == 2
    for k in range(2):
        c = sim.contact_arrays(scene=k)
        host = analysis.network_measures(sim.model, sim.scene_state(k), c, sim.dt, scene=k)
        forces = analysis.force_distribution(c, sim.dt)
        got = dev[k]
        assert got["force_bearing_contacts"] == host["force_bearing_contacts"] > 20
        for key in ("z", "z_with_walls", "z_no_rattlers", "rattler_fraction", "nematic_S", "orientation_a"):
            assert got[key] == host[key], key
        for key in ("fabric_anisotropy", "sliding_fraction", "mean_force"):
            assert got[key] == pytest.approx(host[key], rel=1e-9, abs=1e-12), key
        np.testing.assert_allclose(got["fabric"], host["fabric"], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(got["force_density"], forces["density"], rtol=1e-9)
        assert got["strong"] == pytest.approx(forces["strong"])
    assert dev[0]["z"] != dev[1]["z"] or dev[0]["fabric_anisotropy"] != dev[1]["fabric_anisotropy"]
    if floor == "glued":  # the grains on the bed touch it: walls in the count, not grains
        assert all(d["z_with_walls"] > d["z"] for d in dev) and sim.model.body_fixed.sum() > 30


@pytest.mark.parametrize("dim", [3, 2])
@pytest.mark.parametrize("theta", [15.0, 30.0])
def test_surface_angle_of_a_heap_with_a_known_slope(dim, theta):
    """Spheres (disks) filling the region under a plane falling at theta towards +x: the
    fitted surface angle is theta within a degree and its standard error is small."""
    rng = np.random.default_rng(3)
    r = 0.5
    xs = np.arange(0.5, 60, 1.0)
    pts = []
    for x in xs:
        top = np.tan(np.radians(theta)) * (60 - x)
        for z in np.arange(0.5, max(top - r, 0.5) + 1e-9, 1.0):
            pts.append((x + rng.uniform(-0.05, 0.05), z) if dim == 2 else (x, rng.uniform(0, 5), z))
    sx = np.array(pts)
    got = analysis.surface_angle(sx, np.full(len(sx), r))
    assert got["angle"] == pytest.approx(theta, abs=1.0) and got["angle_stderr"] < 0.5 and got["bins"] > 20


def test_orientation_in_plane_weighs_out_the_rods_across_the_channel():
    """In the flow plane it is fit_orientation exactly; half the rods along the flow and half
    across the channel (tilted by 0.05 in a random direction): the projected angles give a = 1
    (the across half votes uniformly), the plane's tensor a = 2 to within the tilt's weight and
    the share out of the plane 1/2; isotropic 3D axes give a ~ 0 and <u_y^2> ~ 1/3."""
    rng = np.random.default_rng(3)
    t = rng.uniform(0.0, np.pi, 4000)
    in_plane = np.c_[np.cos(t), np.zeros_like(t), np.sin(t)]
    got, ref = analysis.orientation_in_plane(in_plane), analysis.fit_orientation(analysis.orientation_angles(in_plane))
    assert got["a"] == pytest.approx(ref["a"], abs=1e-12) and got["out_of_plane"] == pytest.approx(0.0, abs=1e-12)
    assert got["theta_star"] == pytest.approx(ref["theta_star"], abs=1e-9)
    flat2d = analysis.orientation_in_plane(np.c_[np.cos(t), np.sin(t)])
    assert flat2d["a"] == pytest.approx(ref["a"], abs=1e-12) and flat2d["out_of_plane"] == 0.0

    n, eps = 2000, 0.05
    phi = rng.uniform(0.0, 2 * np.pi, n)
    across = np.c_[eps * np.cos(phi), np.ones(n), eps * np.sin(phi)]
    along = np.tile([1.0, 0.0, 0.0], (n, 1))
    mixed = np.r_[along, across]
    proj = analysis.fit_orientation(analysis.orientation_angles(mixed))
    assert proj["a"] == pytest.approx(1.0, abs=0.05)  # the across half: uniform projected angles
    plane = analysis.orientation_in_plane(mixed)
    w = eps**2 / (1 + eps**2)  # an across rod's weight in the plane
    assert plane["a"] == pytest.approx(2.0 / (1 + w), abs=2 * w)
    assert plane["theta_star"] == pytest.approx(0.0, abs=1e-2) or plane["theta_star"] == pytest.approx(np.pi, abs=1e-2)
    assert plane["out_of_plane"] == pytest.approx(0.5 * (1 - w), abs=1e-9)

    iso = rng.normal(size=(6000, 3))
    o = analysis.orientation_in_plane(iso)
    assert o["a"] < 4 * o["a_stderr"] and o["out_of_plane"] == pytest.approx(1 / 3, abs=0.02)
    assert np.isnan(analysis.orientation_in_plane(np.zeros((0, 3)))["a"])
