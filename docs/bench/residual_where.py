"""Where a collapse step's law residual lies after the sweeps, and whether it is local
(issue 12's 20,000-rod target: every method measured stops short of 1e-3 g dt within its
cap once the gate opens; this asks which contacts keep the step from converging, and how
many sweeps each method needs to get there).

    python docs/bench/residual_where.py --grains 1200 --L0 0.1 --at 0.01,0.05,0.1 \
        --sweeps 200,1000 --history 20000 --json docs/bench/residual_where_1200.json

The column is built, rained and settled as the main job does (its solver, its rest test),
the gate opened, and the collapse run with the main job's solver; at each time of --at the
step problem that would start from that state is assembled (`assemble`, float64) with the
engine's warm start. From that warm start the engine's sweeps (Warp's float32 kernels,
`fclib_solvers.solve`) run each count of --sweeps: Jacobi and Nesterov with the mass-split
blocks. For each result, per contact, the law residual the engine stops on,
W_nn |r - P_K(r - u_hat / W_nn)| in units of g dt, and:

- its quantiles, and the share of contacts above the default tolerance (1e-3 g dt) and
  above 1e-2 of the flow reference (v_ref = g dt + the grains' mean speed);
- the contacts above 1e-3 g dt by kind: new this step (no warm impulse) or carried,
  wall or grain-grain, open, sticking or sliding at the result, sharing their two bodies
  with other contacts (a rod along a rod) or not, and their height in the column
  (fraction of the highest contact's height);
- how many connected clusters they form (contacts that share a body are neighbours);
- a local repair (Nesterov results, --rings): the contacts above the tolerance and k rings
  of their neighbours solved again as a sub-problem with every other impulse held
  (Nesterov, up to 5,000 sweeps), and the largest residual over all contacts afterwards. If
  a few rings bring the step within the tolerance, the error is local and a local pass
  could finish the step; if not, it is spread through the force network.

--history: each method's largest residual, 99th percentile and count above the tolerance
every 500 sweeps (or at --history-at), Gauss-Seidel included (sequential with the true
blocks on the CPU, coloured on CUDA), and the first count that meets the tolerance.
--tail: what 10,000 Gauss-Seidel sweeps leave above the tolerance, and a float64 fixed
point on it (`tail`). Used by docs/gpu/residual_where_20k.sh on the 20,000-rod column.
"""

import argparse
import json
import time
import warnings

import numpy as np
import scipy.sparse as sp

from grainwarp import collapse, fclib_solvers
from grainwarp.assemble import assemble, diag_blocks
from grainwarp.local import project_cone
from grainwarp.mainjob import free_masses, open_gate, rest_energy
from grainwarp.problems import Problem

TOL = 1e-3  # the engine's default, in g dt
FLOW_TOL = 1e-2  # the flow reference's setting that met the target on 300 rods


def residuals(prob: Problem, r: np.ndarray) -> np.ndarray:
    """(n,) the engine's law residual per contact, W_nn |r - P_K(r - u_hat / W_nn)|."""
    d, n = prob.dim, prob.n_contacts
    R = np.asarray(r, dtype=np.float64).reshape(n, d)
    U = (prob.W @ R.ravel() + prob.q).reshape(n, d)
    Uh = U.copy()
    Uh[:, 0] += prob.mu * np.linalg.norm(U[:, 1:], axis=1)
    wnn = prob.W.diagonal()[::d]
    Z = R - Uh / wnn[:, None]
    if d == 2:
        Z = np.concatenate([Z, np.zeros((n, 1))], 1)
    P = project_cone(Z, prob.mu)[:, :d]
    return wnn * np.linalg.norm(R - P, axis=1)


DEVICE = "cpu"


def sweeps(prob, D, r0, count, method):
    """`count` sweeps from r0 on DEVICE: the engine's Jacobi or Nesterov (mass-split blocks
    D; the momentum restarted whenever the error checked every 10 sweeps rose), or
    Gauss-Seidel (true blocks, relaxation 1; sequential on the CPU, coloured on CUDA)."""
    check = 10 if method == "nesterov" else count
    blocks = None if method == "gauss_seidel" else D
    if method == "gauss_seidel" and DEVICE != "cpu":
        method = "colored_gauss_seidel"
    res = fclib_solvers.solve(prob, method, 0.0, count, 1.0, check, DEVICE, r0, blocks, safeguard=False)
    return np.asarray(res.r, dtype=np.float64).ravel()


def history(prob, D, r0, gdt, marks):
    """Per method, (sweeps, max, p99, contacts above TOL) of the law residual (g dt) at each
    cumulative sweep count of `marks`, and the first mark at which the max met TOL."""
    out = {}
    for method in ("jacobi", "nesterov", "gauss_seidel"):
        r, line, met, done = r0.copy(), [], None, 0
        for k in marks:
            r = sweeps(prob, D, r, k - done, method)
            done = k
            res = residuals(prob, r) / gdt
            line.append((k, float(res.max()), float(np.quantile(res, 0.99)), int((res > TOL).sum())))
            if met is None and res.max() <= TOL:
                met = k
                break
        out[method] = dict(sweeps_to_tol=met, history=line)
    return out


def neighbours(body_a, body_b, n_bodies):
    """Contact-contact adjacency (sparse bool): two contacts sharing a free body."""
    n = len(body_a)
    rows, cols = [], []
    for b in (body_a, body_b):
        keep = b >= 0
        rows.append(np.nonzero(keep)[0])
        cols.append(b[keep])
    B = sp.csr_matrix((np.ones(sum(len(r) for r in rows)), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(n, n_bodies))
    return (B @ B.T).tocsr().astype(bool)


def clusters(adj, mask):
    sub = adj[mask][:, mask]
    if sub.shape[0] == 0:
        return 0, 0
    k, labels = sp.csgraph.connected_components(sub, directed=False)
    return int(k), int(np.bincount(labels).max())


def sub_problem(prob, r, bad, adj, rings):
    """The contacts of `bad` and `rings` rings of their neighbours, as a problem of its own
    with every other impulse held at r: (contacts, their rows, Problem)."""
    d = prob.dim
    S = bad.copy()
    for _ in range(rings):
        S = S | (adj @ S.astype(float) > 0)
    idx = np.nonzero(S)[0]
    rows = (d * idx[:, None] + np.arange(d)).ravel()
    keep = np.ones(prob.W.shape[0], bool)
    keep[rows] = False
    q_S = prob.q[rows] + prob.W[rows][:, keep] @ r[keep]
    return idx, rows, Problem(d, prob.W[rows][:, rows].tocsr(), q_S, prob.mu[idx])


def local_repair(prob, D, r, bad, adj, rings, cap=5000):
    """Solve the sub-problem of `bad` and `rings` rings of its neighbours again, every other
    impulse held; return (contacts solved, max residual over all contacts after, in the
    problem's velocity units)."""
    idx, rows, sub = sub_problem(prob, r, bad, adj, rings)
    r_new = r.copy()
    res = fclib_solvers.solve(sub, "nesterov", 1e-9, cap, 1.0, 10, DEVICE, r[rows], D[idx], safeguard=False)
    r_new[rows] = np.asarray(res.r, dtype=np.float64).ravel()
    return len(idx), float(residuals(prob, r_new).max())


def pair_sizes(c) -> np.ndarray:
    """(n,) how many contacts the contact's two bodies (or body and wall) share: a rod of
    overlapping spheres lying along another touches it at up to five sphere pairs."""
    other = np.where(c["body_b"] >= 0, c["body_b"], -1 - c["partner"])
    _, inv, counts = np.unique(np.stack([c["body_a"], other], 1), axis=0, return_inverse=True, return_counts=True)
    return counts[inv.ravel()]


def fixed_point64(W, q, mu, r, iters, d=3, step=0.1):
    """float64 projected fixed point r <- P_K(r - step (W r + q)^ / W_nn) (u_hat: De Saxce's
    shift); a slow, plain check of what the float32 sweeps leave on a small sub-problem."""
    n = len(mu)
    rho = step / W.diagonal()[::d]
    R = r.reshape(n, d).copy()
    for _ in range(iters):
        U = (W @ R.ravel() + q).reshape(n, d)
        U[:, 0] += mu * np.linalg.norm(U[:, 1:], axis=1)
        Z = R - rho[:, None] * U
        if d == 2:
            R = project_cone(np.concatenate([Z, np.zeros((n, 1))], 1), mu)[:, :d]
        else:
            R = project_cone(Z, mu)
    return R.ravel()


def tail(prob, D, warm, gdt, adj, pairs, sweeps_gs=10000, iters=50000):
    """The contacts still above TOL after `sweeps_gs` Gauss-Seidel sweeps: how many contacts
    their bodies share, and a float64 fixed point on them (and on them with one ring of
    neighbours), every other impulse held: the largest residual inside and outside after."""
    r = sweeps(prob, D, warm, sweeps_gs, "gauss_seidel")
    res = residuals(prob, r) / gdt
    bad = res > TOL
    out = dict(sweeps=sweeps_gs, max=float(res.max()), above_tol=int(bad.sum()),
               pair_sizes=sorted(int(x) for x in pairs[bad]))
    for rings in (0, 1):
        if not bad.any():
            break
        idx, rows, sub = sub_problem(prob, r, bad, adj, rings)
        r_new = r.copy()
        r_new[rows] = fixed_point64(sub.W, sub.q, sub.mu, r[rows], iters, prob.dim)
        res2 = residuals(prob, r_new) / gdt
        out[f"float64_rings_{rings}"] = dict(contacts=len(idx), iterations=iters, max_inside=float(res2[idx].max()),
                                             max_outside=float(np.delete(res2, idx).max()))
    return out


def describe(prob, sim, r, warm, gdt, v_ref, adj, heights, pairs):
    d, n = prob.dim, prob.n_contacts
    res = residuals(prob, r) / gdt
    R = r.reshape(n, d)
    U = (prob.W @ r + prob.q).reshape(n, d)
    open_ = R[:, 0] <= 0
    slide = ~open_ & (np.linalg.norm(R[:, 1:], axis=1) >= (1 - 1e-3) * prob.mu * R[:, 0])
    new = np.all(warm.reshape(n, d) == 0, axis=1)
    wall = sim.contact_arrays(("body_b",))["body_b"] < 0
    bad = res > TOL
    flow_bad = res > FLOW_TOL * v_ref / gdt
    q = np.quantile(res, [0.5, 0.9, 0.99, 0.999])
    k, largest = clusters(adj, bad)
    out = dict(median=q[0], p90=q[1], p99=q[2], p999=q[3], max=float(res.max()),
               above_tol=int(bad.sum()), above_tol_share=float(bad.mean()), above_flow_tol=int(flow_bad.sum()),
               max_over_flow_tol=float(res.max() / (FLOW_TOL * v_ref / gdt)),
               above_10tol=int((res > 10 * TOL).sum()), above_1gdt=int((res > 1).sum()),
               clusters=k, largest_cluster=largest)
    if bad.any():
        b = bad
        out["above_tol_kinds"] = dict(new=int((b & new).sum()), carried=int((b & ~new).sum()),
                                      wall=int((b & wall).sum()), grain=int((b & ~wall).sum()),
                                      open=int((b & open_).sum()), sliding=int((b & slide).sum()),
                                      sticking=int((b & ~open_ & ~slide).sum()),
                                      shared_pair=int((b & (pairs > 1)).sum()),
                                      height_quartiles=[float(x) for x in np.quantile(heights[b], [0.25, 0.5, 0.75])],
                                      normal_speed_median=float(np.median(np.abs(U[b, 0])) / gdt))
        worst = np.argsort(res)[::-1][: max(1, n // 1000)]
        out["worst_0.1%_kinds"] = dict(new=int(new[worst].sum()), wall=int(wall[worst].sum()),
                                      shared_pair=int((pairs[worst] > 1).sum()),
                                      open=int(open_[worst].sum()), sliding=int(slide[worst].sum()),
                                      height_median=float(np.median(heights[worst])))
        out["share_of_squared_residual_in_worst_1%"] = float(
            np.sort(res ** 2)[::-1][: max(1, n // 100)].sum() / (res ** 2).sum())
    out["all_kinds"] = dict(new=int(new.sum()), wall=int(wall.sum()), open=int(open_.sum()), sliding=int(slide.sum()),
                            shared_pair=int((pairs > 1).sum()))
    return out, bad


def snapshots(a, times):
    sim, walls = collapse.build(a)
    rest = rest_energy(a.rest, free_masses(sim.model), a.diameter)
    sim.step(2500)
    while sim.kinetic_energy() > rest and sim.steps_done < 10000:
        sim.step(500)
    t_gate = sim.time
    print(f"settled {sim.model.n_bodies} grains at t = {t_gate:.2f} s", flush=True)
    open_gate(a, sim, walls)
    done = 0
    for t in times:
        n = int(round(t / a.dt)) - done
        sim.step(n)
        done += n
        yield t, sim


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--grains", type=int, default=1200)
    p.add_argument("--L0", type=float, default=0.1)
    p.add_argument("--width", type=float, default=None, help="channel width (m; default the main job's)")
    p.add_argument("--at", default="0.01,0.05,0.1", help="times after the gate opened (s)")
    p.add_argument("--sweeps", default="200,1000")
    p.add_argument("--rings", default="0,1,2,4", help="the local repair's ring counts ('': no repair)")
    p.add_argument("--history", type=int, default=0, help="also each method's residual every 500 sweeps up to "
                   "this many (sweeps to reach the tolerance; 0: none)")
    p.add_argument("--history-at", default=None, help="the history's sweep counts instead (comma-separated)")
    p.add_argument("--tail", action="store_true", help="also `tail`: what 10,000 Gauss-Seidel sweeps leave, and a "
                   "float64 fixed point on it")
    p.add_argument("--json", default=None)
    p.add_argument("--device", default="cpu")
    q = p.parse_args(argv)
    warnings.simplefilter("ignore")
    global DEVICE
    DEVICE = q.device
    width = [] if q.width is None else ["--width", str(q.width)]
    a = collapse.parse(["--out", "/tmp/residual_where_unused.h5", "--overwrite", "--quiet", "--grains", str(q.grains),
                        "--L0", str(q.L0), "--device", q.device] + width)
    gdt = 9.81 * a.dt
    rows = []
    for t, sim in snapshots(a, [float(x) for x in q.at.split(",")]):
        t0 = time.perf_counter()
        prob, D = assemble(sim), diag_blocks(sim)
        n, d = prob.n_contacts, prob.dim
        warm = sim.contacts.P.numpy()[:n, :d].astype(np.float64).ravel()
        v = sim.state.body_v.numpy()
        free = ~sim.model.body_fixed
        v_ref = gdt + float(np.mean(np.linalg.norm(v[free], axis=1)))
        c = sim.contact_arrays(("body_a", "body_b", "partner", "point"))
        pairs = pair_sizes(c)
        z = c["point"][:, d - 1]
        heights = z / max(float(z.max()), 1e-12)
        adj = neighbours(c["body_a"], c["body_b"], sim.model.n_bodies)
        row = dict(t_after_gate=t, contacts=n, v_ref_over_gdt=v_ref / gdt,
                   warm=describe(prob, sim, warm, warm, gdt, v_ref, adj, heights, pairs)[0])
        for method in ("jacobi", "nesterov"):
            for k in (int(x) for x in q.sweeps.split(",")):
                r = sweeps(prob, D, warm, k, method)
                out, bad = describe(prob, sim, r, warm, gdt, v_ref, adj, heights, pairs)
                if method == "nesterov" and bad.any() and q.rings:
                    rep = {}
                    for rings in (int(x) for x in q.rings.split(",")):
                        size, mx = local_repair(prob, D, r, bad, adj, rings)
                        rep[str(rings)] = dict(contacts=size, share=size / n, max_after=mx / gdt)
                    out["local_repair"] = rep
                row[f"{method}_{k}"] = out
        if q.history or q.history_at:
            marks = ([int(x) for x in q.history_at.split(",")] if q.history_at
                     else list(range(500, q.history + 1, 500)))
            row["history"] = history(prob, D, warm, gdt, marks)
        if q.tail:
            row["tail"] = tail(prob, D, warm, gdt, adj, pairs)
        row["seconds"] = time.perf_counter() - t0
        rows.append(row)
        print(json.dumps(row), flush=True)
        if q.json:  # after each time, so that a call cut short keeps what it measured
            with open(q.json, "w") as f:
                json.dump(dict(grains=q.grains, L0=q.L0, width=a.width, device=str(sim.model.device), dt=a.dt,
                               tol_gdt=TOL, flow_tol=FLOW_TOL, rows=rows), f, indent=1)


if __name__ == "__main__":
    main()
