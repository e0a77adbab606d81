"""Local-form frictional-contact problems u = W r + q, their standard error measure and
the result of a solve: shared by the readers (`fclib`), the solvers (`fclib_solvers`) and
the engine's own problems (`assemble`, `fclib_engine`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from .local import project_cone


@dataclass
class Problem:
    """A local-form frictional-contact problem u = W r + q (float64).

    dim: 2 or 3; W: (m, m) scipy CSR with m = dim * n_contacts; q: (m,); mu: (n_contacts,).
    The frame of contact a is rows dim*a .. dim*a + dim - 1, normal first."""

    dim: int
    W: sp.csr_matrix
    q: np.ndarray
    mu: np.ndarray
    name: str = ""
    form: str = "local"  # or "global" (condensed on reading)
    info: dict = field(default_factory=dict)

    @property
    def n_contacts(self) -> int:
        return len(self.mu)


def error(problem: Problem, r) -> float:
    """sqrt(sum_a |r_a - P_K(r_a - u_hat_a)|^2) / max(|q|, |r|, |u|), u = W r + q,
    u_hat_a = u_a + mu_a |u_T,a| e_n (the Siconos / FCLIB measure)."""
    d = problem.dim
    r = np.asarray(r, dtype=np.float64).ravel()
    u = problem.W @ r + problem.q
    R = r.reshape(-1, d)
    U = u.reshape(-1, d)
    Uh = U.copy()
    Uh[:, 0] += problem.mu * np.linalg.norm(U[:, 1:], axis=1)
    Z = R - Uh
    if d == 2:
        Z = np.concatenate([Z, np.zeros((len(Z), 1))], 1)
    proj = project_cone(Z, problem.mu)[:, :d]
    num = np.sqrt(np.sum((R - proj) ** 2))
    den = max(np.linalg.norm(problem.q), np.linalg.norm(r), np.linalg.norm(u), 1e-300)
    return float(num / den)


@dataclass
class SolveResult:
    """r, u: reactions and velocities; error: the measure above; iterations; seconds;
    history: (iteration, error, seconds) at each check; status: "converged" (error <= tol),
    "unconverged" (max_iter reached) or "diverged" (non-finite or growing without
    recovery); restarts: how often the safeguard went back to the best iterate with a
    smaller relaxation, which ended at `relaxation`."""

    r: np.ndarray
    u: np.ndarray
    error: float
    iterations: int
    seconds: float
    method: str
    history: list
    status: str = "converged"
    restarts: int = 0
    relaxation: float = 1.0
