"""The fast local solvers against the independent float64 enumeration of all solutions.

Default: 3000 problems per family. GRAINWARP_FULL=1: 100000 per family (the full check).
"""

import os
import zlib

import numpy as np
import pytest

from grainwarp import local, reference

N = 100_000 if os.environ.get("GRAINWARP_FULL") else 3000


@pytest.mark.parametrize("kind", reference.KINDS)
def test_3d_fast_path_matches_enumeration(kind):
    rng = np.random.default_rng(zlib.crc32(kind.encode()))  # stable across processes
    W, q, mu = reference.random_problems(rng, N, kind)
    res = local.solve_3d(W, q, mu)
    rel, count = reference.compare_fast_path(W, q, mu, res)
    # the sampled enumeration can miss sliding roots only where P_n blows up near a zero of
    # W_nn + mu W_nT . d, which requires an ill-posed contact
    assert np.all(res.ill_posed[count == 0])
    ok = (count == 1) & ~res.ill_posed
    assert ok.mean() > 0.5
    # float32 work: the impulse error is bounded by the conditioning of W times float32's
    # epsilon (tiny_Wtt reaches cond(W) ~ 1e4)
    bound = np.maximum(2e-5, 20 * np.finfo(np.float32).eps * np.linalg.cond(W))
    worst = np.nanmax(np.where(ok, rel / bound, np.nan))
    assert worst < 1.0, f"worst error {np.nanmax(rel[ok]):.2e}, {worst:.2f} of its bound"
    assert np.all(np.isfinite(res.P))
    wellposed = ~res.ill_posed
    assert np.mean(res.path[wellposed] == 4) < 1e-3  # unresolved only where uniqueness is lost
    if kind in ("spheres", "small_mu", "tiny_Wtt"):
        assert not res.ill_posed.any()


def test_2d_closed_form_matches_enumeration(rng):
    n = N
    W3, q3, mu = reference.random_problems(rng, n, "clumps")
    W, q = W3[:, :2, :2].copy(), q3[:, :2].copy()
    res = local.solve_2d(W, q, mu)
    sols = reference.enumerate_2d(W, q, mu)
    count = np.array([len(s) for s in sols])
    ref = np.array([s[0] if len(s) == 1 else np.full(2, np.nan) for s in sols])
    np.testing.assert_array_equal(res.ill_posed, local.ill_posed_2d(W, mu))
    ok = (count == 1) & ~res.ill_posed
    rel = np.linalg.norm(res.P - ref, axis=1) / np.linalg.norm(ref, axis=1).clip(1e-300)
    assert np.nanmax(np.where(ok, rel, np.nan)) < 1e-5
    # where two solutions coexist the problem is ill-posed (Painleve)
    assert np.all(res.ill_posed[count > 1])
    assert np.all(np.isfinite(res.P))
    err = local.natural_map_residual(W, q, mu, res.P)
    assert err[~res.ill_posed].max() < 1e-5


def test_2d_lecture_cases():
    W = np.array([[1.0, 0.2], [0.2, 2.0]])
    # separation
    r = local.solve_2d(W, [0.5, 1.0], 0.3)
    assert r.path[0] == 0 and np.all(r.P[0] == 0)
    # stick: P = -W^-1 q inside the cone
    q = np.array([-1.0, 0.1])
    r = local.solve_2d(W, q, 0.5)
    np.testing.assert_allclose(r.P[0], -np.linalg.solve(W, q), rtol=1e-6)
    # slide on the side P_t = -mu P_n: P_n = -q_n / (W_nn - mu W_nt)
    q = np.array([-1.0, 5.0])
    r = local.solve_2d(W, q, 0.5)
    np.testing.assert_allclose(r.P[0], [1 / (1 - 0.5 * 0.2), -0.5 / (1 - 0.5 * 0.2)], rtol=1e-6)
    # and on the other side P_t = +mu P_n: P_n = -q_n / (W_nn + mu W_nt)
    q = np.array([-1.0, -5.0])
    r = local.solve_2d(W, q, 0.5)
    np.testing.assert_allclose(r.P[0], [1 / (1 + 0.5 * 0.2), 0.5 / (1 + 0.5 * 0.2)], rtol=1e-6)
    # Painleve: mu |W_nt| >= W_nn is flagged and never returns NaN
    Wp = np.array([[1.0, 0.8], [0.8, 1.0]])
    r = local.solve_2d(Wp, [-1.0, 3.0], 1.5)
    assert r.ill_posed[0] and np.all(np.isfinite(r.P))
