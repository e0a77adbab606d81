"""The slab decomposition's measures (grainwarp.decomposition) against brute force, and
the cost model's limits."""

import numpy as np
import pytest

from grainwarp.decomposition import predicted_efficiency, slab_halos


def test_slab_halos_match_a_brute_force_count(rng):
    n, m = 500, 3000
    x = rng.uniform(0.0, 1.0, n)
    a = rng.integers(0, n, m)
    near = np.clip(a + rng.integers(-20, 21, m), 0, n - 1)  # mostly nearby partners (sorted x below)
    order = np.argsort(x)
    a, b = order[a], order[near]
    b[rng.random(m) < 0.1] = -1  # walls
    keep = a != b
    a, b = a[keep], b[keep]
    for P in (1, 2, 4, 7):
        r = slab_halos(x, a, b, P)
        assert sum(r["owned"]) == n and max(r["owned"]) - min(r["owned"]) <= 1
        edges = np.asarray(r["edges"])
        slab = np.array([sum(xi >= e for e in edges) for xi in x])
        halo = [set() for _ in range(P)]
        held = [0] * P
        cross = far = 0
        for i, j in zip(a, b):
            held[slab[i]] += 1
            if j < 0 or slab[i] == slab[j]:
                continue
            cross += 1
            far += abs(slab[i] - slab[j]) > 1
            held[slab[j]] += 1
            halo[slab[i]].add(j)
            halo[slab[j]].add(i)
        assert r["halo"] == [len(h) for h in halo]
        assert r["contacts_held"] == held and r["cross_contacts"] == cross and r["far_contacts"] == far
        assert r["bytes_per_sweep_max"] == 24 * (max(len(h) for h in halo) if P > 1 else 0)
    assert slab_halos(x, a, b, 1)["cross_contacts"] == 0


def test_the_cost_model_is_ideal_without_exchange_and_falls_with_latency():
    kw = dict(t_iteration=1e-3, t_rest=10e-3, sweeps=50, link_bandwidth=4e11, pack_bandwidth=2e12)
    ideal = predicted_efficiency(4, held_fraction=0.25, halo_bytes=0.0, latency=0.0, **kw)
    assert ideal["efficiency"] == pytest.approx(1.0)
    slow = predicted_efficiency(4, held_fraction=0.26, halo_bytes=1e6, latency=20e-6, **kw)
    slower = predicted_efficiency(4, held_fraction=0.26, halo_bytes=1e6, latency=200e-6, **kw)
    assert 1.0 > slow["efficiency"] > slower["efficiency"] > 0.0
    assert predicted_efficiency(1, held_fraction=1.0, halo_bytes=0, latency=0, **kw)["efficiency"] == 1.0
