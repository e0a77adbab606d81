"""Command line:

    grainwarp collapse [options]           the main job: a column of grains collapsing
    grainwarp sweep SWEEP.toml [options]   main-job runs over lists of scene keys, as Dask tasks
    grainwarp study NAME [options]         a study (grainwarp study --help lists them)
    grainwarp bench [--device D] [--sizes 1e3,1e4] [--out results/bench.json]
    grainwarp fclib FILE... [--method M] [--tol T] [--max-iter N]
    grainwarp xdmf FILE.h5 [--out FILE.xmf]  the ParaView sidecar of a run
    grainwarp recover FILE.partial           a killed run's frames as a clean file (and sidecar)
"""

from __future__ import annotations

import argparse
import os
import sys

from .io import check_output
from .checks import InputError, Parser, cli_device, cli_int, cli_int_list, cli_real
from .kernels.enums import Method


def _fclib(a):
    from . import fclib

    methods = list(Method.names()) if a.method == "all" else [a.method]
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


def _study(a):
    from . import studies

    if a.name is None:
        print("usage: grainwarp study NAME [options]\n\nstudies:\n" + studies.listing())
        return 0
    studies.run(a.name, a.args)
    return 0


def main(argv=None):
    """Run a command; returns its exit status. Bad input: one line on stderr, status 2, no
    traceback, before any work; a run that fails (diverged, out of memory): one line,
    status 1; SIGINT / SIGTERM: 130 / 143 (the main job first closes its output)."""
    try:
        return _main(argv)
    except InputError as e:
        print(f"grainwarp: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("grainwarp: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # a run that failed (diverged, out of memory, a bad file): one line
        if os.environ.get("GRAINWARP_TRACEBACK"):
            raise
        print(f"grainwarp: {type(e).__name__}: {e} (GRAINWARP_TRACEBACK=1 shows where)", file=sys.stderr)
        return 1


def _main(argv=None):
    from . import studies

    argv = sys.argv[1:] if argv is None else list(argv)
    ap = Parser(prog="grainwarp")
    sub = ap.add_subparsers(dest="command", required=True)
    sub.add_parser("collapse", help="the main job: a column of grains rained, settled, released (grainwarp collapse "
                                    "--help)", add_help=False)
    sub.add_parser("sweep", help="main-job runs over lists of scene keys on Dask (grainwarp sweep --help)",
                   add_help=False)
    st = sub.add_parser("study", help="run a study (grainwarp study --help lists them)",
                        description="Run one study; its own options follow its name (grainwarp study NAME --help).",
                        epilog="studies:\n" + studies.listing(), formatter_class=argparse.RawDescriptionHelpFormatter)
    st.add_argument("name", nargs="?", choices=list(studies.STUDIES), metavar="NAME")
    st.add_argument("args", nargs=argparse.REMAINDER, help="the study's options")
    f = sub.add_parser("fclib", help="solve Siconos .dat / FCLIB .hdf5 frictional-contact problems")
    f.add_argument("files", nargs="+")
    f.add_argument("--method", default="all", choices=["all", *Method.names()])
    f.add_argument("--tol", type=cli_real(0.0), default=1e-6)
    f.add_argument("--max-iter", type=cli_int(1, 10**8), default=2000)
    f.add_argument("--relaxation", type=cli_real(0.0, 1.0, lo_open=True), default=1.0)
    f.add_argument("--check-every", type=cli_int(1), default=10)
    f.add_argument("--device", type=cli_device, default="cpu")
    bn = sub.add_parser("bench", help="per-stage and whole-step benchmarks of packed rod columns (grainwarp.bench)")
    bn.add_argument("--device", type=cli_device, default="cpu")
    bn.add_argument("--sizes", type=cli_int_list(1), default="1e3,1e4", help="comma-separated grain counts")
    bn.add_argument("--sweeps", type=cli_int(1), default=50, help="Jacobi sweeps per step (fixed)")
    bn.add_argument("--steps", type=cli_int(1), default=20, help="timed whole steps per phase")
    bn.add_argument("--reps", type=cli_int(1), default=10, help="repeats per stage timing (median)")
    bn.add_argument("--shuffle-at", type=lambda t: cli_int_list(1)(t) if t.strip() else [], default="", help="sizes also run with grains numbered in random order")
    bn.add_argument("--repro", type=cli_int(0), default=0, help="grains of the gather-vs-atomic rerun comparison (0: skip)")
    bn.add_argument("--kernel-cache", default=None,
                    help="Warp kernel cache folder for this run (an empty one measures cold compilation)")
    bn.add_argument("--out", default="results/bench.json")
    xd = sub.add_parser("xdmf", help="write the XDMF sidecar of a run's HDF5 file, for ParaView (grainwarp.xdmf)")
    xd.add_argument("file")
    xd.add_argument("--out", default=None, help="the sidecar's path (default: FILE with .xmf)")
    rc = sub.add_parser("recover", help="a killed run's partial file as a cleanly closed copy with its XDMF sidecar")
    rc.add_argument("file")
    rc.add_argument("--out", default=None, help="default: NAME.recovered.h5")
    if argv[:1] == ["collapse"]:  # the main job parses its own options
        from . import collapse

        res = collapse.main(argv[1:])
        return int(res.get("exit_code", 0))
    if argv[:1] == ["sweep"]:
        from . import sweep

        return int(sweep.main(argv[1:]).get("exit_code", 0))
    a = ap.parse_args(argv)
    if a.command == "bench":
        check_output(a.out)
    if a.command == "fclib":
        return _fclib(a)
    if a.command == "xdmf":
        from . import xdmf

        if not os.path.isfile(a.file):
            raise InputError(f"xdmf: no file {a.file!r}")
        print(f"wrote {xdmf.write(a.file, a.out)}")
        return 0
    if a.command == "recover":
        from .io import recover

        if not os.path.isfile(a.file):
            raise InputError(f"recover: no file {a.file!r}")
        print(f"wrote {recover(a.file, a.out)}")
        return 0
    if a.command == "study":
        return _study(a)
    if a.command == "bench":
        if a.kernel_cache:
            import warp as wp

            wp.config.kernel_cache_dir = a.kernel_cache  # before Warp initialises
        from . import bench

        os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
        bench.main(a.device, a.sizes, a.sweeps, a.steps, a.reps, a.out, a.shuffle_at, repro_n=a.repro)
        print(f"wrote {a.out}")
        return 0
    return 2


if __name__ == "__main__":
    sys.exit(main())
