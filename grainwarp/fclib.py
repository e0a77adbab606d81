"""Frictional-contact problems from other codes: reading, the standard error, solving.

A problem, in local form, is: find r (reactions) and u = W r + q such that every contact a
satisfies Signorini and Coulomb with coefficient mu_a in its frame (n, t[, s]).
Global problems (M v = H r + f, u = H^T v + w) are condensed on reading to
W = H^T M^-1 H, q = H^T M^-1 f + w.

Formats (see ../shared/data/fclib/INDEX.md for the details this follows):
- Siconos text dumps (.dat): d, nc, a NumericsMatrix W (dense, sparse-block or CSparse),
  q, mu; the global form has M, H, q (= f), b (= w), mu.
- FCLIB HDF5: /fclib_local/{spacedim, W, vectors/q, vectors/mu} or
  /fclib_global/{spacedim, M, H, vectors/f, vectors/w, vectors/mu}; matrices as
  CSparse groups {m, n, nz, p, i, x} with nz = -1 CSC, -2 CSR, >= 0 triplet.
"""

from __future__ import annotations

import re

import numpy as np
import scipy.sparse as sp

from . import fclib_solvers
from .problems import Problem, SolveResult, error

__all__ = ["Problem", "SolveResult", "error", "load", "solve", "condense"]


# ------------------------------------------------------------------ Siconos .dat
class _Tokens:
    """Whitespace tokens of a Siconos dump, with access to whole lines for CSparse."""

    def __init__(self, text: str):
        self.lines = text.splitlines()
        self.li = 0
        self.buf: list[str] = []

    def next(self) -> str:
        while not self.buf:
            if self.li >= len(self.lines):
                raise ValueError("unexpected end of file")
            self.buf = self.lines[self.li].split()
            self.li += 1
        return self.buf.pop(0)

    def ints(self, n):
        return np.array([int(self.next()) for _ in range(n)], dtype=np.int64)

    def floats(self, n):
        return np.array([float(self.next()) for _ in range(n)], dtype=np.float64)

    def line(self) -> str:
        if self.buf:
            rest = " ".join(self.buf)
            self.buf = []
            return rest
        if self.li >= len(self.lines):
            raise ValueError("unexpected end of file")
        s = self.lines[self.li]
        self.li += 1
        return s


def _read_numerics_matrix(tok: _Tokens) -> sp.csr_matrix:
    storage = int(tok.next())
    n0, n1 = int(tok.next()), int(tok.next())
    if storage == 0:  # dense, column-major, sizes repeated
        m0, m1 = int(tok.next()), int(tok.next())
        if (m0, m1) != (n0, n1):
            raise ValueError(f"dense matrix sizes disagree: {n0}x{n1} then {m0}x{m1}")
        return sp.csr_matrix(tok.floats(n0 * n1).reshape(n1, n0).T)
    if storage == 1:  # sparse block matrix
        nblocks = int(tok.next())
        nbr, nbc = int(tok.next()), int(tok.next())
        row_end = tok.ints(nbr)
        col_end = tok.ints(nbc)
        filled1, filled2 = int(tok.next()), int(tok.next())
        index1 = tok.ints(filled1)
        index2 = tok.ints(filled2)
        row_start = np.concatenate([[0], row_end[:-1]])
        col_start = np.concatenate([[0], col_end[:-1]])
        rows, cols, vals = [], [], []
        for bi in range(nbr):
            for k in range(index1[bi], index1[bi + 1]):
                bj = index2[k]
                number = int(tok.next())
                if number != k:
                    raise ValueError(f"sparse block {k} is numbered {number}")
                h, w = row_end[bi] - row_start[bi], col_end[bj] - col_start[bj]
                blk = tok.floats(h * w).reshape(w, h).T
                r, c = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
                rows.append((row_start[bi] + r).ravel())
                cols.append((col_start[bj] + c).ravel())
                vals.append(blk.ravel())
        if sum(len(v) for v in vals) == 0 and nblocks:
            raise ValueError("sparse block matrix without blocks")
        return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n0, n1))
    if storage == 2:  # CSparse text
        origin = int(tok.next())
        tok.line()  # "CSparse Version ..."
        header = tok.line()
        mt = re.search(r"nnz:\s*(-?\d+)", header)
        nnz = int(mt.group(1)) if mt else None
        rows, cols, vals = [], [], []
        if origin == 1 or "triplet" in header:
            for _ in range(nnz):
                i, j, _c, x = tok.line().split()
                rows.append(int(i))
                cols.append(int(j))
                vals.append(float(x))
        else:
            # compressed: "col j : locations a to b" then "i : x" lines
            outer_is_col = origin != 3
            count = 0
            while count < nnz:
                s = tok.line().strip()
                m = re.match(r"(col|row)\s+(\d+)\s*:\s*locations\s+(\d+)\s+to\s+(-?\d+)", s)
                if not m:
                    raise ValueError(f"unexpected CSparse line {s!r}")
                j, a, b = int(m.group(2)), int(m.group(3)), int(m.group(4))
                for _ in range(b - a + 1):
                    i, _c, x = tok.line().split()
                    if outer_is_col:
                        rows.append(int(i))
                        cols.append(j)
                    else:
                        rows.append(j)
                        cols.append(int(i))
                    vals.append(float(x))
                    count += 1
        return sp.csr_matrix((vals, (rows, cols)), shape=(n0, n1))
    raise ValueError(f"unknown NumericsMatrix storage type {storage}")


def _load_dat(path: str, text: str) -> Problem:
    tok = _Tokens(text)
    d = int(tok.next())
    nc = int(tok.next())
    if d not in (2, 3) or nc < 1:
        raise ValueError(f"{path}: dimension {d} / {nc} contacts is not a frictional-contact problem")
    first = _read_numerics_matrix(tok)
    m = d * nc
    if first.shape == (m, m):
        q = tok.floats(m)
        mu = tok.floats(nc)
        return Problem(d, first.tocsr(), q, mu, name=path, form="local")
    # global form: M (n x n), H (n x m), f (n), w (m), mu
    M = first
    H = _read_numerics_matrix(tok)
    n = M.shape[0]
    if H.shape != (n, m):
        raise ValueError(f"{path}: H has shape {H.shape}, expected ({n}, {m})")
    f = tok.floats(n)
    w = tok.floats(m)
    mu = tok.floats(nc)
    W, q = condense(M, H, f, w)
    return Problem(d, W, q, mu, name=path, form="global", info={"ndof": n, "M": M, "H": H, "f": f, "w": w})


# ------------------------------------------------------------------ FCLIB HDF5
def _h5_matrix(g) -> sp.csr_matrix:
    m, n, nz = int(g["m"][0]), int(g["n"][0]), int(g["nz"][0])
    p, i, x = g["p"][:].astype(np.int64), g["i"][:].astype(np.int64), g["x"][:]
    if nz == -1:
        return sp.csc_matrix((x, i, p), shape=(m, n)).tocsr()
    if nz == -2:
        return sp.csr_matrix((x, i, p), shape=(m, n))
    return sp.csr_matrix((x[:nz], (i[:nz], p[:nz])), shape=(m, n))


def _load_h5(path: str) -> Problem:
    import h5py

    with h5py.File(path, "r") as f:
        if "fclib_local" in f:
            g = f["fclib_local"]
            d = int(g["spacedim"][0])
            W = _h5_matrix(g["W"])
            q = g["vectors/q"][:]
            mu = g["vectors/mu"][:]
            return Problem(d, W, q, mu, name=path, form="local")
        if "fclib_global" in f:
            g = f["fclib_global"]
            d = int(g["spacedim"][0])
            M, H = _h5_matrix(g["M"]), _h5_matrix(g["H"])
            fv, wv, mu = g["vectors/f"][:], g["vectors/w"][:], g["vectors/mu"][:]
            W, q = condense(M, H, fv, wv)
            return Problem(d, W, q, mu, name=path, form="global", info={"ndof": M.shape[0], "M": M, "H": H, "f": fv, "w": wv})
    raise ValueError(f"{path}: no /fclib_local or /fclib_global group")


def condense(M, H, f, w):
    """W = H^T M^-1 H, q = H^T M^-1 f + w (M sparse, factorised once)."""
    from scipy.sparse.linalg import splu

    lu = splu(sp.csc_matrix(M))
    MiH = lu.solve(H.toarray())
    W = sp.csr_matrix(H.T @ MiH)
    q = H.T @ lu.solve(np.asarray(f, dtype=np.float64)) + w
    return W, np.asarray(q).ravel()


def load(path: str) -> Problem:
    """Read a Siconos .dat dump or an FCLIB HDF5 file (local or global, 2D or 3D)."""
    with open(path, "rb") as fh:
        head = fh.read(8)
    if head.startswith(b"\x89HDF"):
        p = _load_h5(path)
    else:
        with open(path) as fh:
            p = _load_dat(path, fh.read())
    m = p.dim * p.n_contacts
    if p.W.shape != (m, m) or p.q.shape != (m,):
        raise ValueError(f"{path}: W {p.W.shape} / q {p.q.shape} do not match {p.n_contacts} contacts in {p.dim}D")
    if np.any(p.mu < 0) or not np.all(np.isfinite(p.q)):
        raise ValueError(f"{path}: mu must be >= 0 and q finite")
    return p


def solve(problem: Problem, method: str = "gauss_seidel", tol: float = 1e-6, max_iter: int = 1000,
          relaxation: float = 1.0, check_every: int = 1, device="cpu", r0=None, diag_blocks=None,
          safeguard: bool = True) -> SolveResult:
    """Solve with the engine's local solvers on Warp kernels.

    method: "jacobi" (all contacts in parallel against the previous iterate, relaxed,
    the engine's sweep), "jacobi_scaled" (the same with each contact's block scaled by the
    number of blocks in its row: the algebraic analogue of mass splitting), "nesterov" (the
    Jacobi sweep from an extrapolated point, y = x^k + beta_k (x^k - x^{k-1}), beta_k from
    Nesterov's sequence; the momentum is dropped whenever the error rose since the last
    check; returns the iterate x), "gauss_seidel" (contacts in order, each against the latest reactions; the reference)
    or "colored_gauss_seidel" (contacts greedily coloured so that no two of a colour share
    a block of W; colours in turn, the contacts of a colour in parallel).
    diag_blocks: (n, d, d) blocks for "jacobi" to solve each contact with instead of W_aa.
    Stops when error(problem, r) <= tol, checked every `check_every` sweeps.
    safeguard (default on): the solve keeps the best iterate it passed through and returns
    it, so it never ends with a larger error than it reached; when the error has not
    improved for `fclib_solvers.PATIENCE` checks, or turns non-finite, it goes back to the
    best iterate and continues with the relaxation times `fclib_solvers.BACKOFF` (at most
    `MAX_RESTARTS` times). safeguard=False runs the plain sweeps (and may cycle or diverge:
    `status` says so)."""
    return fclib_solvers.solve(problem, method, tol, max_iter, relaxation, check_every, device, r0, diag_blocks,
                               safeguard)

