"""Contact detection against an O(n^2) brute-force search."""

import numpy as np

import grainwarp as gw
from grainwarp.model import quat_rotate_np


def random_clump(rng, k):
    c = rng.normal(scale=0.01, size=(k, 3))
    r = rng.uniform(0.003, 0.008, k)
    vol, com, J = gw.shapes.cluster_mass_properties(c, r)
    # mass properties are irrelevant here; give them to allow overlapping spheres
    return gw.shapes.Shape(c, r, volume=vol, centroid=com, inertia=J)


def brute_force(model, x, q, alert, walls_active):
    sb = model.sphere_body.numpy()
    sx = x[sb] + quat_rotate_np(q[sb], model.sphere_offset.numpy().astype(np.float64))
    r = model.sphere_radius.numpy().astype(np.float64)
    pairs = set()
    n = len(r)
    for i in range(n):
        d = np.linalg.norm(sx[i + 1:] - sx[i], axis=1) - r[i] - r[i + 1:]
        for j in np.nonzero(d < alert)[0] + i + 1:
            if sb[j] != sb[i]:
                pairs.add((i, int(j)))
    for w, wall in enumerate(model.wall_host):
        if not walls_active[w]:
            continue
        d = sx @ wall["normal"] - wall["offset"] - r
        for i in np.nonzero(d < alert)[0]:
            pairs.add((int(i), n + w))
    return pairs, sx, r


def test_detection_matches_brute_force(rng):
    b = gw.ModelBuilder(mu=0.3)
    templates = [b.add_shape(random_clump(rng, k), 2000.0) for k in (1, 3, 5)]
    n = 120
    pos = rng.uniform(-0.15, 0.05, size=(n, 3))  # negative coordinates on purpose
    quat = rng.normal(size=(n, 4))
    for i in range(n):
        b.add_grain(templates[i % 3], pos[i], quat[i])
    b.add_plane((0, 0, 1), (0, 0, -0.12), mu=0.2)
    b.add_plane((1, 0, 0), (-0.13, 0, 0), mu=0.2)
    model = b.finalize("cpu", overlap_tol=np.inf)
    alert = 0.004
    sim = gw.Simulation(model, dt=1e-4, alert=alert, capacity=16)  # tiny capacity: regrowth is exercised
    c = sim.detect()
    found = set(zip(c["sphere_a"].tolist(), c["partner"].tolist()))
    assert len(found) == len(c["sphere_a"]), "duplicate contacts"
    st = sim.state.numpy()
    ref, sx, r = brute_force(model, st["x"].astype(np.float64), st["q"].astype(np.float64), alert, [True, True])
    # pairs right at the alert threshold may differ by float32 rounding
    sb = model.sphere_body.numpy()
    assert len(ref) > 100
    sym = found ^ ref
    for i, j in sym:
        if j < model.n_spheres:
            d = np.linalg.norm(sx[i] - sx[j]) - r[i] - r[j]
        else:
            w = model.wall_host[j - model.n_spheres]
            d = sx[i] @ w["normal"] - w["offset"] - r[i]
        assert abs(d - alert) < 1e-6, f"pair {(i, j)} gap {d} missed or spurious"
    # no intra-grain pair
    pa = c["partner"] < model.n_spheres
    assert np.all(sb[c["sphere_a"][pa]] != sb[c["partner"][pa]])
    # the geometry of each contact: gap and normal from a to b
    for k in np.nonzero(pa)[0][:200]:
        i, j = c["sphere_a"][k], c["partner"][k]
        d = sx[j] - sx[i]
        assert abs(c["gap"][k] - (np.linalg.norm(d) - r[i] - r[j])) < 1e-6
        np.testing.assert_allclose(c["normal"][k], d / np.linalg.norm(d), atol=1e-5)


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
