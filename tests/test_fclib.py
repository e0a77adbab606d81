"""Real frictional-contact problems from other codes (../shared/data/fclib)."""

import os

import numpy as np
import pytest
import scipy.sparse as sp

from grainwarp import fclib

DATA = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data", "fclib")
# file: (dim, contacts, form, error at r = 0 from INDEX.md)
EXPECTED = {
    "Rover4396.dat": (3, 2, "local", 2.28e-01),
    "OneObject-i1028-138.hdf5.dat": (3, 23, "local", 5.55e-03),
    "Capsules-i101-404.dat": (3, 225, "local", 6.13e-03),
    "Capsules-i125-1213.hdf5": (3, 286, "local", 1.58e-02),
    "FrictionContactProblem00071.dat": (2, 89, "local", 4.29e-01),
    "fc2d_granularflowonwall_02020_00213.dat": (2, 2020, "local", 4.10e-01),
    "Box_Stacks-i0122-82-5.hdf5": (3, 82, "global", 9.45e-01),
    "gfc2d_granularflowonwall_00069_00350.dat": (2, 69, "global", 7.67e-01),
}
have_data = pytest.mark.skipif(not os.path.isdir(DATA), reason="../shared/data/fclib not present")


@have_data
@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_every_shared_problem_loads(name):
    d, nc, form, err0 = EXPECTED[name]
    p = fclib.load(os.path.join(DATA, name))
    assert (p.dim, p.n_contacts, p.form) == (d, nc, form)
    assert np.isclose(fclib.error(p, np.zeros_like(p.q)), err0, rtol=5e-3)
    assert np.all(p.W.diagonal() > 0)


@have_data
@pytest.mark.parametrize("name", ["Rover4396.dat", "FrictionContactProblem00071.dat", "Box_Stacks-i0122-82-5.hdf5",
                                  "gfc2d_granularflowonwall_00069_00350.dat", "Capsules-i101-404.dat"])
def test_gauss_seidel_reaches_1e6(name):
    p = fclib.load(os.path.join(DATA, name))
    res = fclib.solve(p, method="gauss_seidel", tol=1e-6, max_iter=2000, check_every=5)
    assert res.error <= 1e-6
    assert np.isclose(fclib.error(p, res.r), res.error)
    # a solution satisfies the law contact by contact: r in the cone, u_n >= 0 to round-off
    R = res.r.reshape(-1, p.dim)
    assert np.all(np.linalg.norm(R[:, 1:], axis=1) <= p.mu * R[:, 0] * (1 + 1e-5) + 1e-12)


@have_data
def test_scaled_jacobi_converges_where_plain_jacobi_diverges():
    p = fclib.load(os.path.join(DATA, "Capsules-i101-404.dat"))
    plain = fclib.solve(p, method="jacobi", tol=1e-4, max_iter=1000, check_every=10)
    scaled = fclib.solve(p, method="jacobi_scaled", tol=1e-4, max_iter=1000, check_every=10)
    assert not np.isfinite(plain.error) or plain.error > 1e-2
    assert scaled.error <= 1e-4


def test_error_is_zero_at_a_solution_and_condense():
    # one sphere on the ground: r solves u = W r + q exactly with stick
    W = sp.csr_matrix(np.diag([1.0, 3.5, 3.5]))
    q = np.array([-1.0, 0.1, 0.0])
    p = fclib.Problem(3, W, q, np.array([0.5]))
    r = np.array([1.0, -0.1 / 3.5, 0.0])
    assert fclib.error(p, r) < 1e-15
    assert fclib.error(p, np.zeros(3)) > 0.1
    # global form: W = H^T M^-1 H, q = H^T M^-1 f + w
    rng = np.random.default_rng(0)
    M = sp.csr_matrix(np.diag(rng.uniform(1, 2, 6)))
    H = sp.csr_matrix(rng.normal(size=(6, 3)))
    f, w = rng.normal(size=6), rng.normal(size=3)
    Wc, qc = fclib.condense(M, H, f, w)
    Minv = np.linalg.inv(M.toarray())
    np.testing.assert_allclose(Wc.toarray(), H.toarray().T @ Minv @ H.toarray(), rtol=1e-12)
    np.testing.assert_allclose(qc, H.toarray().T @ Minv @ f + w, rtol=1e-12)


def test_bad_problem_files(tmp_path):
    bad = tmp_path / "bad.dat"
    bad.write_text("3\n2\n0\n6\n6\n6 6\n1 2 3\n")
    with pytest.raises(ValueError, match="end of file"):
        fclib.load(str(bad))
    bad.write_text("7\n2\n")
    with pytest.raises(ValueError, match="dimension"):
        fclib.load(str(bad))
    with pytest.raises(ValueError, match="method"):
        fclib.solve(fclib.Problem(3, sp.identity(3, format="csr"), np.zeros(3), np.array([0.1])), method="sor")


@have_data
def test_cli_prints_a_row_per_problem_and_method(capsys):
    from grainwarp.cli import main

    status = main(["fclib", os.path.join(DATA, "Rover4396.dat"), "--max-iter", "100"])
    out = capsys.readouterr().out
    assert status == 0
    rows = [line for line in out.splitlines() if line.startswith("Rover4396.dat")]
    assert len(rows) == 4 and all("e-0" in r for r in rows)
    assert main(["fclib", os.path.join(DATA, "INDEX.md")]) == 1  # not a problem file: reported, not a crash


@have_data
def test_colored_gauss_seidel_matches_sequential():
    from grainwarp.fclib_solvers import block_csr, greedy_colors

    p = fclib.load(os.path.join(DATA, "Capsules-i101-404.dat"))
    row_ptr, col, _, _ = block_csr(p.W, p.dim)
    color = greedy_colors(row_ptr, col)
    for a in range(p.n_contacts):  # no two contacts of a colour share a block
        nb = col[row_ptr[a]:row_ptr[a + 1]]
        assert np.sum(color[nb] == color[a]) == 1
    seq = fclib.solve(p, method="gauss_seidel", tol=1e-6, max_iter=2000, check_every=10)
    par = fclib.solve(p, method="colored_gauss_seidel", tol=1e-6, max_iter=2000, check_every=10)
    assert par.error <= 1e-6 and par.iterations <= 2 * seq.iterations
