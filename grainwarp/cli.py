"""Command line: `grainwarp fclib FILE... [--method M] [--tol T] [--max-iter N]`."""

from __future__ import annotations

import argparse
import os
import sys


def _fclib(a):
    from . import fclib

    methods = ["gauss_seidel", "colored_gauss_seidel", "jacobi", "jacobi_scaled"] if a.method == "all" else [a.method]
    print(f"{'problem':42s} {'d':>1s} {'contacts':>8s} {'method':20s} {'sweeps':>6s} {'error':>9s} {'seconds':>8s}")
    status = 0
    for path in a.files:
        try:
            p = fclib.load(path)
        except (OSError, ValueError) as e:
            print(f"{os.path.basename(path)}: cannot read: {e}", file=sys.stderr)
            status = 1
            continue
        for m in methods:
            r = fclib.solve(p, method=m, tol=a.tol, max_iter=a.max_iter, relaxation=a.relaxation,
                            check_every=a.check_every, device=a.device)
            flag = "" if r.error <= a.tol else "  (tol not reached)"
            print(f"{os.path.basename(path):42s} {p.dim:1d} {p.n_contacts:8d} {m:20s} {r.iterations:6d} "
                  f"{r.error:9.2e} {r.seconds:8.3f}{flag}")
    return status


def main(argv=None):
    ap = argparse.ArgumentParser(prog="grainwarp")
    sub = ap.add_subparsers(dest="command", required=True)
    f = sub.add_parser("fclib", help="solve Siconos .dat / FCLIB .hdf5 frictional-contact problems")
    f.add_argument("files", nargs="+")
    f.add_argument("--method", default="all",
                   choices=["all", "gauss_seidel", "colored_gauss_seidel", "jacobi", "jacobi_scaled"])
    f.add_argument("--tol", type=float, default=1e-6)
    f.add_argument("--max-iter", type=int, default=2000)
    f.add_argument("--relaxation", type=float, default=1.0)
    f.add_argument("--check-every", type=int, default=10)
    f.add_argument("--device", default="cpu")
    a = ap.parse_args(argv)
    if a.command == "fclib":
        return _fclib(a)
    return 2


if __name__ == "__main__":
    sys.exit(main())
