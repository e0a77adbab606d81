"""Slab domain decomposition: the measured inputs of the several-GPU plan (docs/scaling.md).

The plan cuts the scene into P slabs along the flow (x), each holding the same number of
grains (edges at the quantiles of the grains' x, moved as the front advances). A domain
owns its grains and the contacts between them; a contact whose two grains lie in two
domains is held by both, and each solves it from the same inputs (so both get the same
impulse, bit for bit, and nothing but velocities crosses). Every Jacobi sweep then needs,
in each domain, the velocities of its halo: the grains of other domains that share a
contact with one of its own. Those are the bytes a sweep exchanges.

Functions (host, NumPy, on a snapshot: positions and the contact list):
    slab_edges(x, n_slabs)                      -> (n_slabs - 1,) edges, equal counts
    slab_halos(x, body_a, body_b, n_slabs, ...) -> per-domain owned grains, contacts,
                                                   halo grains and bytes per sweep
    predicted_efficiency(...)                   -> the cost model's parallel efficiency
"""

from __future__ import annotations

import numpy as np

__all__ = ["slab_edges", "slab_of", "slab_halos", "predicted_efficiency"]


def slab_edges(x: np.ndarray, n_slabs: int) -> np.ndarray:
    """The n_slabs - 1 cut positions along x that give every slab the same number of
    grains (to one grain): the quantiles of x."""
    x = np.sort(np.asarray(x, dtype=np.float64))
    if n_slabs < 1:
        raise ValueError(f"n_slabs must be >= 1, got {n_slabs}")
    k = (np.arange(1, n_slabs) * x.shape[0]) // n_slabs
    return x[k]


def slab_of(x: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Each grain's slab: slab p holds edges[p - 1] <= x < edges[p]."""
    return np.searchsorted(edges, np.asarray(x, dtype=np.float64), side="right")


def slab_halos(x: np.ndarray, body_a: np.ndarray, body_b: np.ndarray, n_slabs: int,
               bytes_per_grain: int = 24) -> dict:
    """The decomposition of grains at x ((n,) positions along the cut axis) into n_slabs
    slabs of equal counts, measured on the contacts (body_a, body_b; body_b < 0: a wall):
    per domain, the grains it owns, the contacts it holds (its own and those it shares),
    the halo (grains of other domains in a contact with one of its own) and the bytes it
    receives per sweep (bytes_per_grain per halo grain: a velocity and an angular velocity,
    24 B in 3D, 12 B in 2D). Also the contacts that join non-neighbouring slabs (0 for
    slabs wider than a grain: the plan exchanges with the two neighbours only)."""
    x = np.asarray(x, dtype=np.float64)
    a = np.asarray(body_a, dtype=np.int64)
    b = np.asarray(body_b, dtype=np.int64)
    edges = slab_edges(x, n_slabs)
    slab = slab_of(x, edges)
    grain = b >= 0
    sa = slab[a]
    sb = np.where(grain, slab[np.maximum(b, 0)], sa)
    cross = grain & (sa != sb)
    owned = np.bincount(slab, minlength=n_slabs)
    held = np.bincount(sa, minlength=n_slabs) + np.bincount(sb[cross], minlength=n_slabs)
    halo = np.zeros(n_slabs, dtype=np.int64)
    for p in range(n_slabs):  # grains of other slabs touching slab p's grains
        ins = cross & (sa == p)
        outs = cross & (sb == p)
        halo[p] = np.unique(np.concatenate([b[ins], a[outs]])).shape[0]
    return dict(n_slabs=n_slabs, edges=edges.tolist(), owned=owned.tolist(), contacts_held=held.tolist(),
                cross_contacts=int(cross.sum()), halo=halo.tolist(), halo_max=int(halo.max()) if n_slabs > 1 else 0,
                bytes_per_sweep=(halo * bytes_per_grain).tolist(),
                bytes_per_sweep_max=int(halo.max() * bytes_per_grain) if n_slabs > 1 else 0,
                far_contacts=int((grain & (np.abs(sa - sb) > 1)).sum()),
                contacts_held_max_fraction=float(held.max() / max(1, a.shape[0])))


def predicted_efficiency(n_gpus: int, t_iteration: float, t_rest: float, sweeps: int, held_fraction: float,
                         halo_bytes: float, link_bandwidth: float, latency: float, pack_bandwidth: float) -> dict:
    """The cost model of docs/scaling.md for one step on n_gpus GPUs of one host.

    t_iteration: one sweep + gather of the whole scene on one GPU (s); t_rest: the rest of
    the step on one GPU (detection, assembly, integration; s); sweeps per step; held_fraction:
    the largest domain's share of the contacts (1 / n_gpus plus its shared ones); halo_bytes:
    the largest domain's bytes received per sweep; link_bandwidth (B/s, one direction) and
    latency (s) of one exchange with a neighbour; pack_bandwidth: the one-GPU rate of
    packing the halo into a send buffer and unpacking it (B/s, read + write). Each sweep
    pays its share of the work plus packing, two neighbour exchanges in parallel (one
    latency, the larger message over the link) and unpacking; the rest of the step scales
    with the largest domain's share. Returns per-step times and the efficiency
    t_1 / (n_gpus t_n)."""
    t1 = sweeps * t_iteration + t_rest
    if n_gpus == 1:
        return dict(n_gpus=1, step_seconds=t1, exchange_seconds=0.0, efficiency=1.0)
    exchange = latency + halo_bytes / link_bandwidth + 2.0 * 2.0 * halo_bytes / pack_bandwidth
    tn = sweeps * (held_fraction * t_iteration + exchange) + held_fraction * t_rest
    return dict(n_gpus=n_gpus, step_seconds=tn, exchange_seconds=sweeps * exchange, efficiency=t1 / (n_gpus * tn))
