"""The exact local solvers of one frictional contact (the very Warp functions the engine's
sweeps call): Signorini-Coulomb satisfied on random problems, closed forms, the
stick-slip boundary, bad input, and agreement with the independent float64 enumeration
of all solutions (`grainwarp.reference`).

Default: 3000 problems per family for the enumeration. GRAINWARP_FULL=1: 100000 per family
(the full check).
"""

import os
import zlib

import numpy as np
import pytest

from grainwarp import local, reference
from grainwarp.reference import random_problems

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


@pytest.mark.parametrize("kind", ["clumps", "spheres"])
def test_local_solver_satisfies_signorini_coulomb(rng, kind):
    n = 20000
    W, q, mu = random_problems(rng, n, kind)  # friction in [0, 2]
    res = local.solve_3d(W, q, mu)
    err = local.natural_map_residual(W, q, mu, res.P)
    ill = local.ill_posed_3d(W, mu)
    np.testing.assert_array_equal(res.ill_posed, ill)  # the engine flags exactly the ill-posed ones
    ok = ~ill
    assert ok.sum() > 0.8 * n
    assert err[ok].max() < 1e-5, f"worst well-posed residual {err[ok].max():.2e}"
    counts = res.path_counts()
    assert counts["newton"] > 0.1 * n and counts["stick"] > 0.05 * n and counts["separate"] > 0.3 * n
    # never a NaN, even where the problem is ill-posed
    assert np.all(np.isfinite(res.P))
    if kind == "spheres":
        assert not ill.any()  # no coupling, W_nt = W_ns = 0
        np.testing.assert_allclose(W[:, 0, 1:], 0, atol=1e-12)
    # the signs: P_n >= 0, inside the cone
    assert np.all(res.P[:, 0] >= 0)
    assert np.all(np.hypot(res.P[:, 1], res.P[:, 2]) <= mu * res.P[:, 0] * (1 + 1e-5) + 1e-12)


def test_local_solver_near_stick_slip_boundary(rng):
    """Stick solutions just outside the cone: the hardest float32 case."""
    n = 20000
    W, _, _ = random_problems(rng, n, "clumps")
    mu = rng.uniform(0.05, 1.5, n)
    phi = rng.uniform(0, 2 * np.pi, n)
    eps = 10 ** rng.uniform(-7, -1, n)
    pn = rng.uniform(0.1, 1.0, n)
    P_out = np.stack([pn, mu * pn * (1 + eps) * np.cos(phi), mu * pn * (1 + eps) * np.sin(phi)], 1)
    q = -np.einsum("nij,nj->ni", W, P_out)
    res = local.solve_3d(W, q, mu)
    ok = ~res.ill_posed
    err = local.natural_map_residual(W, q, mu, res.P)
    assert err[ok].max() < 1e-5
    assert res.path_counts()["unresolved"] < 1e-3 * n


def test_known_closed_forms():
    # sphere on a wall, unit mass: W = diag(1, 3.5, 3.5) (solid sphere, r = 1, I = 2/5)
    W = np.diag([1.0, 3.5, 3.5])
    # approaching at 1 with tangential speed 0.1: sticks (needs |P_T| = 0.1/3.5 <= mu)
    r = local.solve_3d(W, [-1.0, 0.1, 0.0], 0.5)
    np.testing.assert_allclose(r.P[0], [1.0, -0.1 / 3.5, 0.0], rtol=1e-6)
    assert r.path[0] == 1
    # fast tangential: slides, P_T = -mu P_n along the slip
    r = local.solve_3d(W, [-1.0, 10.0, 0.0], 0.5)
    np.testing.assert_allclose(r.P[0], [1.0, -0.5, 0.0], rtol=1e-6, atol=1e-7)
    assert r.path[0] in (2, 3)
    # separating
    r = local.solve_3d(W, [0.2, 10.0, 0.0], 0.5)
    np.testing.assert_array_equal(r.P[0], 0.0)
    assert r.path[0] == 0


def test_local_solver_rejects_bad_input():
    W = np.eye(3)[None]
    with pytest.raises(ValueError, match="mu"):
        local.solve_3d(W, np.zeros((1, 3)), -0.1)
    with pytest.raises(ValueError, match="u_free"):
        local.solve_3d(W, np.zeros((2, 3)), 0.1)
    with pytest.raises(ValueError, match="finite"):
        local.solve_3d(W, np.full((1, 3), np.nan), 0.1)


def test_fallback_bisection_hits_an_exact_zero():
    """Regression: a well-posed slender-body contact whose Newton fails and whose bracketed
    search evaluates g(phi) = 0 exactly at a midpoint (found by the 1e5 full check)."""
    from grainwarp import reference

    W = np.array([[927.0813936223715, 219.7709254353939, 623.2209899710562],
                  [219.77092543539376, 9386.40223268298, -1919.336920168337],
                  [623.220989971056, -1919.3369201683372, 941.4927663015527]])
    q = np.array([-0.5401459424519247, -1.3359273762038155, -0.42982790685495587])
    mu = 0.7556360752322897
    res = local.solve_3d(W, q, mu)
    ref = reference.enumerate_3d(W, q, mu)[0]
    assert len(ref) == 1 and not res.ill_posed[0]
    np.testing.assert_allclose(res.P[0], ref[0], rtol=1e-4)
    assert res.path[0] in (2, 3)


def test_grazing_wall_contact_is_solved():
    """A degenerate class found in sphere columns (issue 12, item 5; 246 unresolved solves
    in a 1,500-sphere CPU column): a sphere sliding past a wall at 6 cm/s whose approach
    velocity is 3e-16 m/s, 5e-15 of |q|. The solution is a slide with P_n ~ 1e-20, whose
    conics underflowed float32 (|x|^2 ~ 1e-41): Newton and the fallback found no root and
    the contact was counted unresolved. Now a grazing slide (friction moves the slip by
    less than 1e-8 of itself) is solved in closed form: the float64 answer to 1e-6."""
    W = np.array([[24446.19921875, 0.0, 0.0], [0.0, 85561.6171875, 0.010285163298249245],
                  [0.0, 0.010285163298249245, 85561.59375]])
    q = np.array([-3.151720922971586e-16, -0.006258190143853426, -0.06424518674612045])
    mu = 0.4
    res = local.solve_3d(W, q, np.array([mu]))
    assert res.path[0] == 2 and not res.ill_posed[0]  # a slide ("newton" path), well posed
    sols = reference.enumerate_3d(W, q, mu)[0]
    assert len(sols) == 1
    np.testing.assert_allclose(res.P[0], sols[0], rtol=1e-6)


@pytest.mark.parametrize("kind", ["spheres", "clumps"])
def test_the_local_solver_does_not_depend_on_the_velocity_scale(rng, kind):
    """The problem is homogeneous in q: scaled by 1e-20 .. 1e20, and made grazing (q_n a
    1e-3 .. 1e-18 share of |q|), every problem is solved (no unresolved path) to the
    float64 answer."""
    W, q, mu = reference.random_problems(rng, 60, kind)
    worst, n = 0.0, 0
    for scale in (1e-20, 1e-10, 1.0, 1e10, 1e20):
        for share in (None, 1e-3, 1e-9, 1e-18):
            qq = q.copy()
            if share is not None:  # approaching at a tiny share of the tangential speed
                qq[:, 0] = -share * np.linalg.norm(qq[:, 1:], axis=1)
            res = local.solve_3d(W, scale * qq, mu)
            assert not np.any((res.path == 4) & ~res.ill_posed), (scale, share)
            for k in range(len(W)):
                if res.ill_posed[k]:
                    continue
                sols = reference.enumerate_3d(W[k], qq[k], float(np.atleast_1d(mu)[k % np.size(mu)]))[0]
                if len(sols) == 1:
                    ref = sols[0] * scale
                    worst = max(worst, np.linalg.norm(res.P[k] - ref) / max(np.linalg.norm(ref), 1e-300))
                    n += 1
    assert n > 500 and worst < 1e-4


@pytest.mark.parametrize("kind", ["spheres", "clumps"])
def test_tangential_parts_whose_squares_underflow_give_finite_impulses(rng, kind):
    """A contact whose tangential velocity is 1e-23 of its normal one (its squares are below
    float32's smallest number, as the rolling moments of stop 25's NaN were): the cone
    projection and the stick test see |P_T| = 0 and never divide by it; the impulse is
    finite, inside the cone, and its normal part the float64 answer."""
    W, q, mu = reference.random_problems(rng, 40, kind)
    qq = np.zeros_like(q)
    qq[:, 0] = -np.abs(q[:, 0]) - 0.1
    qq[:, 1:] = 1e-23 * rng.uniform(-1.0, 1.0, (len(q), 2))
    res = local.solve_3d(W, qq, mu)
    assert np.all(np.isfinite(res.P)) and not np.any((res.path == 4) & ~res.ill_posed)
    m = np.broadcast_to(mu, (len(W),))
    assert np.all(np.hypot(res.P[:, 1], res.P[:, 2]) <= m * res.P[:, 0] * (1 + 1e-5) + 1e-30)
    for k in range(len(W)):
        if res.ill_posed[k]:
            continue
        sols = reference.enumerate_3d(W[k], qq[k], float(m[k]))[0]
        if len(sols) == 1:
            assert abs(res.P[k, 0] - sols[0][0]) <= 1e-5 * abs(sols[0][0])
