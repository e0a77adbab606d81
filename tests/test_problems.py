"""Assembled frictional-contact problems u = W r + q: other people's problems (Siconos
dumps, FCLIB HDF5) read and solved with the engine's local solvers, the error measure,
the engine's own step assembled (blocks against H M^-1 H^T) and solved by its stages, and
global 2D problems turned back into bodies and contacts."""

import os

import numpy as np
import pytest
import scipy.sparse as sp
from conftest import DIMS, FCLIB, settling_pile

import grainwarp as gw
from grainwarp import assemble, fclib, stages

DATA = FCLIB
ROVER = os.path.join(FCLIB, "Rover4396.dat")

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


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_every_shared_problem_loads(name):
    d, nc, form, err0 = EXPECTED[name]
    p = fclib.load(os.path.join(DATA, name))
    assert (p.dim, p.n_contacts, p.form) == (d, nc, form)
    assert np.isclose(fclib.error(p, np.zeros_like(p.q)), err0, rtol=5e-3)
    assert np.all(p.W.diagonal() > 0)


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


def test_scaled_jacobi_converges_where_plain_jacobi_diverges():
    p = fclib.load(os.path.join(DATA, "Capsules-i101-404.dat"))
    plain = fclib.solve(p, method="jacobi", tol=1e-4, max_iter=1000, check_every=10, safeguard=False)
    scaled = fclib.solve(p, method="jacobi_scaled", tol=1e-4, max_iter=1000, check_every=10)
    assert not np.isfinite(plain.error) or plain.error > 1e-2
    assert plain.status == "diverged" and scaled.status == "converged"
    assert scaled.error <= 1e-4


@pytest.mark.parametrize("name", sorted(set(EXPECTED) - {"Rover4396.dat"}))
def test_nesterov_reaches_1e4_in_fewer_sweeps_than_scaled_jacobi(name):
    """The accelerated Jacobi (same scaled blocks) on every shared problem but the
    two-contact rover (10 sweeps either way): measured 2 to 14 times fewer sweeps to 1e-4,
    with no safeguard restart."""
    p = fclib.load(os.path.join(DATA, name))
    fast = fclib.solve(p, method="nesterov", tol=1e-4, max_iter=6000, check_every=10)
    slow = fclib.solve(p, method="jacobi_scaled", tol=1e-4, max_iter=6000, check_every=10)
    assert fast.status == slow.status == "converged" and fast.error <= 1e-4
    assert fast.iterations < slow.iterations
    R = fast.r.reshape(-1, p.dim)  # the iterate x, in the cones
    assert np.all(np.linalg.norm(R[:, 1:], axis=1) <= p.mu * R[:, 0] * (1 + 1e-5) + 1e-12)


def test_safeguard_never_ends_worse_than_it_passed_through():
    """Plain Jacobi at relaxation 1 diverges on this problem; with the safeguard it backs
    off, and whatever it reaches, it returns the best iterate of its history."""
    p = fclib.load(os.path.join(DATA, "Capsules-i101-404.dat"))
    res = fclib.solve(p, method="jacobi", tol=1e-4, max_iter=1000, check_every=10)
    assert res.restarts >= 1 and res.relaxation < 1.0
    assert np.isfinite(res.error) and res.error == min(e for _, e, _ in res.history)
    assert np.isclose(fclib.error(p, res.r), res.error)
    assert res.error < res.history[0][1]  # better than the start, unlike the plain sweep


def test_safeguarded_and_plain_solves_agree_when_the_sweep_converges():
    p = fclib.load(ROVER)
    a = fclib.solve(p, method="gauss_seidel", tol=1e-6, max_iter=200)
    b = fclib.solve(p, method="gauss_seidel", tol=1e-6, max_iter=200, safeguard=False)
    assert a.restarts == 0 and a.status == b.status == "converged"
    np.testing.assert_array_equal(a.r, b.r)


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
    with pytest.raises(ValueError, match="declares 36 values but holds only 10"):
        fclib.load(str(bad))
    bad.write_text("7\n2\n")
    with pytest.raises(ValueError, match="dimension"):
        fclib.load(str(bad))
    with pytest.raises(ValueError, match="method"):
        fclib.solve(fclib.Problem(3, sp.identity(3, format="csr"), np.zeros(3), np.array([0.1])), method="sor")


def dense_dat(W, q, mu, d=3):
    """A local Siconos dump with a dense W (column-major)."""
    m = len(q)
    vals = " ".join(repr(float(x)) for x in np.asarray(W, float).T.ravel())
    return (f"{d}\n{len(mu)}\n0\n{m}\n{m}\n{m} {m}\n{vals}\n" + " ".join(map(repr, map(float, q))) + "\n"
            + " ".join(map(repr, map(float, mu))) + "\n")


def test_bad_problem_files_are_refused_by_name(tmp_path, capsys):
    """Non-finite W, q or mu, indices out of range, a dimension of 5, sizes the file cannot
    hold (checked before allocating), missing datasets: each a ValueError naming it; the
    command line reports it and exits 1."""
    import h5py

    from grainwarp.cli import main

    f = tmp_path / "p.dat"
    W = np.eye(6)
    cases = {
        "W has non-finite": dense_dat(np.where(W == 1, np.nan, 0), -np.ones(6), [0.5, 0.5]),
        "q has non-finite": dense_dat(W, [-1, 0, 0, np.inf, 0, 0], [0.5, 0.5]),
        "mu has non-finite": dense_dat(W, -np.ones(6), [0.5, np.nan]),
        "mu must be >= 0": dense_dat(W, -np.ones(6), [0.5, -0.1]),
        "space dimension 5": "5\n2\n",
        "outside \\[0, ": "3\n1000000000\n1 3 3 1000000000 1 1\n",  # 10^9 declared in a tiny file
    }
    for match, text in cases.items():
        f.write_text(text)
        with pytest.raises(ValueError, match=match):
            fclib.load(str(f))
    assert os.path.getsize(f) < 100
    # CSparse triplets with a row index past the matrix
    f.write_text("2\n1\n2 2 2 1\nCSparse Version 1\n2-by-2, nzmax: 1 nnz: 1\n5 0 : 1.0\n-1 0\n0.5\n")
    with pytest.raises(ValueError, match="indices out of range"):
        fclib.load(str(f))
    h = tmp_path / "p.hdf5"
    with h5py.File(h, "w") as g:
        g["fclib_local/spacedim"] = [3]
        g["fclib_local/vectors/q"] = np.zeros(3)
        g["fclib_local/vectors/mu"] = [0.5]
    with pytest.raises(ValueError, match="fclib_local/W is missing"):
        fclib.load(str(h))
    with h5py.File(h, "a") as g:
        for k, v in dict(m=[3], n=[3], nz=[-2], p=[0, 1, 2, 3], i=[0, 1, 7], x=[1.0, 1, 1]).items():
            g[f"fclib_local/W/{k}"] = v
    with pytest.raises(ValueError, match="compressed indices out of range"):
        fclib.load(str(h))
    f.write_text(cases["W has non-finite"])
    assert main(["fclib", str(f), "--method", "jacobi"]) == 1
    err = capsys.readouterr().err
    assert "non-finite" in err and "Traceback" not in err


def test_a_long_line_dump_reads_right(tmp_path):
    """A dump with every token on one line (20,000 sparse blocks), the case the reader was
    quadratic on: its blocks land where they belong (the timings, old against new, are a
    benchmark: docs/bench/readers_old_new.sh, BENCHMARKS.md)."""
    nc = 20000
    toks = ["3", str(nc), "1", str(3 * nc), str(3 * nc), str(nc), str(nc), str(nc)]
    toks += [str(3 * (k + 1)) for k in range(nc)] * 2
    toks += [str(nc + 1), str(nc)] + [str(k) for k in range(nc + 1)] + [str(k) for k in range(nc)]
    for k in range(nc):
        toks += [str(k), "2", "0.1", "0", "0.2", "1", "0", "0", "0", "1"]
    toks += ["-1"] * (3 * nc) + ["0.5"] * nc
    f = tmp_path / "long.dat"
    f.write_text(" ".join(toks))
    p = fclib.load(str(f))
    np.testing.assert_array_equal(p.W[3:6, 3:6].toarray(), [[2, 0.2, 0], [0.1, 1, 0], [0, 0, 1]])
    assert p.W.nnz == 9 * nc and p.n_contacts == nc  # zeros stored as written


def test_condensation_keeps_W_sparse():
    """W = H^T M^-1 H of a block-diagonal M is as sparse as the contacts' couplings, and
    equals the dense product."""
    rng = np.random.default_rng(0)
    nb, nc = 400, 300
    M = sp.block_diag([sp.diags(rng.uniform(1, 2, 6)) for _ in range(nb)], format="csc")
    rows, cols, vals = [], [], []
    for c in range(nc):
        for b in rng.choice(nb, 2, replace=False):
            for k in range(3):
                rows += list(6 * b + np.arange(6))
                cols += [3 * c + k] * 6
                vals += list(rng.normal(size=6))
    H = sp.csr_matrix((vals, (rows, cols)), shape=(6 * nb, 3 * nc))
    W, q = fclib.condense(M, H, rng.normal(size=6 * nb), rng.normal(size=3 * nc))
    assert sp.issparse(W) and W.nnz < 0.05 * W.shape[0] ** 2
    dense = H.T.toarray() @ np.linalg.solve(M.toarray(), H.toarray())
    np.testing.assert_allclose(W.toarray(), dense, rtol=1e-10, atol=1e-12)


def test_cli_prints_a_row_per_problem_and_method(capsys):
    from grainwarp.cli import main

    status = main(["fclib", os.path.join(DATA, "Rover4396.dat"), "--max-iter", "100"])
    out = capsys.readouterr().out
    assert status == 0
    rows = [line for line in out.splitlines() if line.startswith("Rover4396.dat")]
    assert len(rows) == 5 and all("e-0" in r for r in rows)
    assert main(["fclib", os.path.join(DATA, "..", "README.md")]) == 1  # not a problem file: reported, not a crash


def test_cli_table_carries_no_warp_banner():
    """A fresh process: Warp's start-up banner and module-load lines stay out of the table."""
    import subprocess
    import sys

    p = subprocess.run([sys.executable, "-m", "grainwarp.cli", "fclib", os.path.join(DATA, "Rover4396.dat"),
                        "--method", "jacobi", "--max-iter", "50"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and "Rover4396.dat" in p.stdout
    assert "initialized" not in p.stdout and "Module " not in p.stdout and len(p.stdout.strip().splitlines()) == 2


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


def test_the_repository_copy_of_rover_solves_without_shared_data():
    p = fclib.load(ROVER)
    assert (p.dim, p.n_contacts, p.form) == (3, 2, "local")
    assert np.isclose(fclib.error(p, np.zeros_like(p.q)), 2.28e-01, rtol=5e-3)  # INDEX.md's error at r = 0
    res = fclib.solve(p, method="gauss_seidel", tol=1e-6, max_iter=200)
    assert res.error <= 1e-6 and np.isclose(fclib.error(p, res.r), res.error)


# ---------------------------------------------------------------------- the engine's own problem
@DIMS
def test_delassus_blocks_match_the_assembled_h_m_h(dim, rng):
    """The engine's blocks (with their coupling terms) equal the diagonal blocks of
    H M^-1 H^T, and its sweep solves the assembled problem of the step."""
    sim = settling_pile(dim, rng)
    sim.step(300)
    p = assemble.assemble(sim)
    d = dim
    Wd = p.W.toarray()
    blocks = np.stack([Wd[d * c: d * c + d, d * c: d * c + d] for c in range(p.n_contacts)])
    W = sim.contacts.blocks("W")[: p.n_contacts].astype(np.float64)
    np.testing.assert_allclose(W, blocks, rtol=1e-4, atol=1e-6 * np.abs(blocks).max())
    assert np.abs(blocks[:, 0, 1:]).max() > 1e-3 * np.abs(blocks[:, 0, 0]).max()
    # the engine's sweep solves this problem: its impulses from the step are near a solution
    # of the assembled problem once the step converged tightly
    sim.solver.tol = 1e-7
    sim.solver.max_iter = 3000
    stages.solve(*sim.stage_args)
    P = sim.contacts.P.numpy()[: p.n_contacts].astype(np.float64).ravel()
    assert fclib.error(p, P) < 1e-5


# ---------------------------------------------------------------------- 2D problems through the engine
def test_global_2d_fclib_problem_through_the_engine_stages():
    from grainwarp import fclib, fclib_engine

    p = fclib.load(os.path.join(DATA, "gfc2d_granularflowonwall_00069_00350.dat"))
    res = fclib_engine.solve_global_2d(p, gw.SolverSettings(stop="change", tol=1e-7, max_iter=5000, warm_start=False))
    assert res["reconstruction_error"] < 1e-12  # the file's H is exactly a rigid-body one
    assert res["error"] < 1e-6, res["error"]
    assert res["paths"][3:].sum() == 0
    # INDEX.md's reference solution has 19 separated, 47 sticking, 3 sliding contacts
    assert tuple(res["paths"][:3]) == (19, 47, 3)
    # the engine's reactions agree with Gauss-Seidel on the condensed problem
    gs = fclib.solve(p, method="gauss_seidel", tol=1e-7, max_iter=2000, check_every=5)
    np.testing.assert_allclose(res["r"], gs.r, atol=1e-4 * np.abs(gs.r).max())
    # the plain relaxed sweep (no mass splitting) through the same stages
    relaxed = fclib_engine.solve_global_2d(p, gw.SolverSettings(tol=1e-7, max_iter=5000, warm_start=False, stop="change",
                                                                mass_split=False, relaxation=0.5))
    assert relaxed["error"] < 1e-6 and relaxed["iterations"] < 5000


@pytest.mark.parametrize("name", ["FrictionContactProblem00071.dat", "fc2d_granularflowonwall_02020_00213.dat"])
def test_local_2d_fclib_problems_with_the_engine_local_solver(name):
    """Local problems carry no bodies: they go through the assembled Jacobi sweep, which
    calls the engine's own 2D closed-form solver (`solve_local`)."""
    from grainwarp import fclib

    p = fclib.load(os.path.join(DATA, name))
    res = fclib.solve(p, method="jacobi_scaled", tol=1e-4, max_iter=6000, check_every=10)  # 4350 sweeps on the 2020 one
    assert res.error <= 1e-4, res.error
