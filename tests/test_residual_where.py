"""docs/bench/residual_where.py, the diagnostic behind BENCHMARKS.md "Where a collapse step's
residual lies": its per-contact law residual must be the engine's own stopping measure, and
its grouping of contacts by the bodies they share must count what it says."""

import warnings

import numpy as np
import pytest

from conftest import doc_script
from grainwarp.assemble import assemble
from grainwarp.simulation import SolverSettings
from grainwarp.studies import towers

rw = doc_script("docs/bench/residual_where.py")


@pytest.mark.parametrize("dim", [3, 2])
@pytest.mark.parametrize("tol,max_iter", [(1e9, 200), (1e-3, 200), (0.0, 7)])
def test_the_diagnostics_residual_is_the_engines_stopping_measure(dim, tol, max_iter):
    """On a 12-sphere tower, the largest of `residuals` over the step problem assembled
    before a step, at the impulses the step ended with, equals the step's reported law
    residual times its v_ref (float32 against float64: 1e-4 relative). At zero impulses the
    contacts of a vertical tower have no tangential free velocity, and the measure is then
    each contact's approach speed, max(0, -q_n)."""
    warnings.simplefilter("ignore")
    sim = towers.tower(dim, 12, SolverSettings(tol=tol, max_iter=max_iter), dt=1e-4, r=0.005)
    sim.step(5)
    prob = assemble(sim)
    n, d = prob.n_contacts, prob.dim
    sim.step(1)
    r = sim.contacts.P.numpy()[:n, :d].astype(np.float64).ravel()
    engine = float(sim.stats.law_residual[-1] * sim.stats.v_ref[-1])
    assert engine > 0
    assert rw.residuals(prob, r).max() == pytest.approx(engine, rel=1e-4)
    q_n = prob.q.reshape(n, d)[:, 0]
    assert (q_n < 0).any()
    np.testing.assert_allclose(rw.residuals(prob, np.zeros_like(r)), np.maximum(0.0, -q_n), rtol=1e-12, atol=1e-15)


def test_pairs_and_neighbours_count_shared_bodies():
    """Contacts 0-2 join bodies 0 and 1 (a rod along a rod), 3 joins 1 and 2, 4 and 5 put
    body 2 on wall 7 and wall 8: pair sizes 3, 3, 3, 1, 1, 1; contacts sharing a body are
    neighbours, walls are not bodies."""
    c = dict(body_a=np.array([0, 0, 0, 1, 2, 2]), body_b=np.array([1, 1, 1, 2, -1, -1]),
             partner=np.array([5, 6, 7, 9, 107, 108]))
    assert list(rw.pair_sizes(c)) == [3, 3, 3, 1, 1, 1]
    adj = rw.neighbours(c["body_a"], c["body_b"], 3).toarray()
    assert adj[0, 3] and adj[3, 4] and adj[4, 5] and not adj[0, 4]
    mask = np.array([True, False, False, False, True, True])
    assert rw.clusters(adj, mask) == (2, 2)  # {0} and {4, 5}: 3 (the link) is not in the mask
