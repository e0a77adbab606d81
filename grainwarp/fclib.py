"""Frictional-contact problems from other codes: reading, the standard error, solving.

A problem, in local form, is: find r (reactions) and u = W r + q such that every contact a
satisfies Signorini and Coulomb with coefficient mu_a in its frame (n, t[, s]).
Global problems (M v = H r + f, u = H^T v + w) are condensed on reading to
W = H^T M^-1 H, q = H^T M^-1 f + w.

Formats (the eight problems in tests/data/fclib are examples of each):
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
    """Whitespace tokens of a Siconos dump, with access to whole lines for CSparse.
    Linear in the file size however long its lines (a read position in the current
    line's tokens, not a list popped from the front)."""

    def __init__(self, text: str, path: str = ""):
        self.lines = text.splitlines()
        self.li = 0
        self.buf: list[str] = []
        self.bi = 0
        self.path = path
        self.total = len(text.split())  # every token the file holds: a bound on declared sizes

    def _refill(self):
        while self.bi >= len(self.buf):
            if self.li >= len(self.lines):
                raise ValueError(f"{self.path}: unexpected end of file")
            self.buf = self.lines[self.li].split()
            self.bi = 0
            self.li += 1

    def next(self) -> str:
        self._refill()
        self.bi += 1
        return self.buf[self.bi - 1]

    def take(self, n: int) -> list:
        """The next n tokens (a size the file declared: checked against what it holds)."""
        if n < 0 or n > self.total:
            raise ValueError(f"{self.path}: the file declares {n} values but holds only {self.total} tokens")
        out = []
        while len(out) < n:
            self._refill()
            k = min(n - len(out), len(self.buf) - self.bi)
            out.extend(self.buf[self.bi:self.bi + k])
            self.bi += k
        return out

    def size(self, what: str) -> int:
        """A declared count: an integer >= 0 that the file can hold."""
        t = self.next()
        try:
            n = int(t)
        except ValueError:
            raise ValueError(f"{self.path}: {what} must be an integer, got {t!r}") from None
        if n < 0 or n > self.total:
            raise ValueError(f"{self.path}: {what} = {n} is outside [0, {self.total}] (the tokens the file holds)")
        return n

    def ints(self, n):
        return np.array(self.take(n), dtype=np.int64)

    def floats(self, n):
        t = self.take(n)
        try:
            return np.array(t, dtype=np.float64)
        except ValueError as e:
            raise ValueError(f"{self.path}: {e}") from None

    def line(self) -> str:
        if self.bi < len(self.buf):
            rest = " ".join(self.buf[self.bi:])
            self.buf, self.bi = [], 0
            return rest
        if self.li >= len(self.lines):
            raise ValueError(f"{self.path}: unexpected end of file")
        s = self.lines[self.li]
        self.li += 1
        return s


def _read_numerics_matrix(tok: _Tokens) -> sp.csr_matrix:
    storage = int(tok.next())
    n0, n1 = tok.size("matrix rows"), tok.size("matrix columns")
    if storage == 0:  # dense, column-major, sizes repeated
        m0, m1 = tok.size("matrix rows"), tok.size("matrix columns")
        if (m0, m1) != (n0, n1):
            raise ValueError(f"dense matrix sizes disagree: {n0}x{n1} then {m0}x{m1}")
        return sp.csr_matrix(tok.floats(n0 * n1).reshape(n1, n0).T)
    if storage == 1:  # sparse block matrix
        nblocks = tok.size("blocks")
        nbr, nbc = tok.size("block rows"), tok.size("block columns")
        row_end = tok.ints(nbr)
        col_end = tok.ints(nbc)
        filled1, filled2 = tok.size("filled1"), tok.size("filled2")
        if np.any(np.diff(np.concatenate([[0], row_end])) < 0) or np.any(np.diff(np.concatenate([[0], col_end])) < 0) \
                or (nbr and row_end[-1] != n0) or (nbc and col_end[-1] != n1):
            raise ValueError(f"{tok.path}: block row/column ends do not add up to the matrix size {n0}x{n1}")
        index1 = tok.ints(filled1)
        index2 = tok.ints(filled2)
        row_start = np.concatenate([[0], row_end[:-1]])
        col_start = np.concatenate([[0], col_end[:-1]])
        if len(index1) != nbr + 1 and len(index1) != nbr:
            raise ValueError(f"{tok.path}: {len(index1)} block-row pointers for {nbr} block rows")
        if np.any(index2 < 0) or np.any(index2 >= max(nbc, 1)) or np.any(np.diff(index1) < 0) \
                or (len(index1) and index1[-1] > len(index2)):
            raise ValueError(f"{tok.path}: block indices out of range")
        # every block at once: block k (in block row bi, column bj) is its number, then h x w
        # values in column-major order
        nrows = min(nbr, len(index1) - 1)
        bi = np.repeat(np.arange(nrows), np.diff(index1)[:nrows])
        first = index1[0] if len(index1) else 0
        bj = index2[first:first + len(bi)]
        h, w = (row_end - row_start)[bi], (col_end - col_start)[bj]
        sizes = h * w
        data = tok.floats(int(np.sum(sizes + 1)))
        at = np.concatenate([[0], np.cumsum(sizes + 1)[:-1]]).astype(np.int64)
        numbers = data[at] if len(at) else np.zeros(0)
        bad = np.flatnonzero(numbers != first + np.arange(len(bi)))
        if len(bad):
            raise ValueError(f"{tok.path}: sparse block {first + bad[0]} is numbered {numbers[bad[0]]:g}")
        if not len(bi) and nblocks:
            raise ValueError(f"{tok.path}: sparse block matrix without blocks")
        blk = np.repeat(np.arange(len(bi)), sizes)  # the block of each value
        local = np.arange(int(sizes.sum())) - np.repeat(np.concatenate([[0], np.cumsum(sizes)[:-1]]), sizes)
        vals = data[np.repeat(at + 1, sizes) + local]
        rows = row_start[bi][blk] + local % h[blk]
        cols = col_start[bj][blk] + local // h[blk]
        return _coo(tok.path, vals, rows, cols, n0, n1)
    if storage == 2:  # CSparse text
        origin = int(tok.next())
        tok.line()  # "CSparse Version ..."
        header = tok.line()
        mt = re.search(r"nnz:\s*(-?\d+)", header)
        nnz = int(mt.group(1)) if mt else None
        if nnz is None or not 0 <= nnz <= tok.total:
            raise ValueError(f"{tok.path}: CSparse header {header!r}: nnz missing or more than the file holds")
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
        return _coo(tok.path, vals, rows, cols, n0, n1)
    raise ValueError(f"{tok.path}: unknown NumericsMatrix storage type {storage} (0 dense, 1 sparse-block, 2 CSparse)")


def _coo(path, vals, rows, cols, n0, n1) -> sp.csr_matrix:
    """A CSR matrix from triplets whose indices are checked against its shape."""
    rows, cols = np.asarray(rows, np.int64), np.asarray(cols, np.int64)
    if len(rows) and (rows.min() < 0 or rows.max() >= n0 or cols.min() < 0 or cols.max() >= n1):
        raise ValueError(f"{path}: matrix indices out of range for a {n0}x{n1} matrix "
                         f"(rows {rows.min()}..{rows.max()}, columns {cols.min()}..{cols.max()})")
    return sp.csr_matrix((np.asarray(vals, np.float64), (rows, cols)), shape=(n0, n1))


def _load_dat(path: str, text: str) -> Problem:
    tok = _Tokens(text, path)
    try:
        d = int(tok.next())
    except ValueError:
        raise ValueError(f"{path}: not a Siconos problem dump (the first token is not the dimension)") from None
    if d not in (2, 3):
        raise ValueError(f"{path}: space dimension {d}: frictional-contact problems are 2D or 3D")
    nc = tok.size("contacts")
    if nc < 1 or d * nc > tok.total:
        raise ValueError(f"{path}: {nc} contacts in {d}D need {d * nc} values of q; the file holds {tok.total} tokens")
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
    _check_global(path, M, H, f, w)
    W, q = condense(M, H, f, w)
    return Problem(d, W, q, mu, name=path, form="global", info={"ndof": n, "M": M, "H": H, "f": f, "w": w})


# ------------------------------------------------------------------ FCLIB HDF5
def _h5(g, name):
    """Dataset `name` of group g, or a ValueError naming the missing path."""
    if name not in g:
        raise ValueError(f"{g.file.filename}: dataset {g.name.rstrip('/')}/{name} is missing")
    return g[name]


def _h5_matrix(g) -> sp.csr_matrix:
    path = g.file.filename
    m, n, nz = (int(_h5(g, k)[0]) for k in ("m", "n", "nz"))
    pd, idd, xd = _h5(g, "p"), _h5(g, "i"), _h5(g, "x")
    if m < 0 or n < 0:
        raise ValueError(f"{path}: {g.name} has shape {m}x{n}")
    # declared sizes against what the datasets hold, before anything is allocated
    if nz == -1 and pd.shape[0] != n + 1 or nz == -2 and pd.shape[0] != m + 1:
        raise ValueError(f"{path}: {g.name}/p has {pd.shape[0]} entries for a {m}x{n} "
                         f"{'CSC' if nz == -1 else 'CSR'} matrix")
    if nz >= 0 and (nz > min(pd.shape[0], idd.shape[0], xd.shape[0])):
        raise ValueError(f"{path}: {g.name} declares {nz} triplets but holds {min(pd.shape[0], idd.shape[0], xd.shape[0])}")
    if nz < -2:
        raise ValueError(f"{path}: {g.name}/nz = {nz} (-1 CSC, -2 CSR, >= 0 triplets)")
    p, i, x = pd[()].astype(np.int64), idd[()].astype(np.int64), xd[()].astype(np.float64)
    if nz >= 0:
        return _coo(path, x[:nz], i[:nz], p[:nz], m, n)
    outer, inner = (n, m) if nz == -1 else (m, n)
    if p[0] != 0 or np.any(np.diff(p) < 0) or p[-1] > min(len(i), len(x)) or \
            (p[-1] and (i[:p[-1]].min() < 0 or i[:p[-1]].max() >= inner)):
        raise ValueError(f"{path}: {g.name}: compressed indices out of range")
    cls = sp.csc_matrix if nz == -1 else sp.csr_matrix
    return cls((x[:p[-1]], i[:p[-1]], p), shape=(m, n)).tocsr()


def _load_h5(path: str) -> Problem:
    import h5py

    with h5py.File(path, "r") as f:
        if "fclib_local" in f:
            g = f["fclib_local"]
            d = int(_h5(g, "spacedim")[0])
            _check_dim(path, d)
            W = _h5_matrix(_h5(g, "W"))
            q = _h5(g, "vectors/q")[()]
            mu = _h5(g, "vectors/mu")[()]
            return Problem(d, W, q, mu, name=path, form="local")
        if "fclib_global" in f:
            g = f["fclib_global"]
            d = int(_h5(g, "spacedim")[0])
            _check_dim(path, d)
            M, H = _h5_matrix(_h5(g, "M")), _h5_matrix(_h5(g, "H"))
            fv, wv, mu = (_h5(g, f"vectors/{k}")[()] for k in ("f", "w", "mu"))
            _check_global(path, M, H, fv, wv)
            W, q = condense(M, H, fv, wv)
            return Problem(d, W, q, mu, name=path, form="global", info={"ndof": M.shape[0], "M": M, "H": H, "f": fv, "w": wv})
    raise ValueError(f"{path}: no /fclib_local or /fclib_global group")


def _check_dim(path, d):
    if d not in (2, 3):
        raise ValueError(f"{path}: space dimension {d}: frictional-contact problems are 2D or 3D")


def _check_global(path, M, H, f, w):
    n = M.shape[0]
    if M.shape != (n, n) or H.shape[0] != n or f.shape != (n,) or w.shape != (H.shape[1],):
        raise ValueError(f"{path}: global problem sizes disagree: M {M.shape}, H {H.shape}, f {f.shape}, w {w.shape}")
    for name, a in (("M", M.data), ("H", H.data), ("f", f), ("w", w)):
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{path}: {name} has non-finite entries")


def condense(M, H, f, w):
    """W = H^T M^-1 H, q = H^T M^-1 f + w, all sparse: one factorisation of M solves for
    [H f] at once as a sparse right-hand side (no dense n x m array: memory follows
    nnz(M^-1 H), which for the usual block-diagonal M is nnz(H))."""
    from scipy.sparse.linalg import spsolve

    f = np.asarray(f, dtype=np.float64).reshape(-1, 1)
    rhs = sp.hstack([sp.csc_matrix(H), sp.csc_matrix(f)], format="csc")
    try:
        X = sp.csc_matrix(spsolve(sp.csc_matrix(M), rhs))
    except RuntimeError as e:  # SuperLU: "Factor is exactly singular"
        raise ValueError(f"the global problem's M is singular ({e})") from None
    MiH, Mif = X[:, :-1], X[:, -1].toarray().ravel()
    W = sp.csr_matrix(H.T @ MiH)
    W.eliminate_zeros()
    q = H.T @ Mif + w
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
    if p.W.shape != (m, m) or p.q.shape != (m,) or p.mu.shape != (p.n_contacts,):
        raise ValueError(f"{path}: W {p.W.shape} / q {p.q.shape} / mu {p.mu.shape} do not match {p.n_contacts} "
                         f"contacts in {p.dim}D")
    for name, a in (("W", p.W.data), ("q", p.q), ("mu", p.mu)):
        if not np.all(np.isfinite(a)):
            k = int(np.argmax(~np.isfinite(a)))
            raise ValueError(f"{path}: {name} has non-finite entries (the first: {a[k]} at stored entry {k})")
    if np.any(p.mu < 0):
        raise ValueError(f"{path}: mu must be >= 0, got {p.mu.min()}")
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

