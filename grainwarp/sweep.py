"""Sweeps of the main job on Dask: `grainwarp sweep SWEEP.toml`.

    pip install "grainwarp[sweep]"                       # dask + distributed
    grainwarp sweep --print-example > sweep.toml          # a complete, commented sweep file
    grainwarp sweep sweep.toml                            # a local cluster: a worker per CPU core (or GPU)
    grainwarp sweep sweep.toml --scheduler tcp://host:8786   # an existing Dask cluster

A sweep file names a scene (a `grainwarp collapse` scene file, optional), keys set for
every point (`[set]`), and the keys that vary: `[product]` (lists of values; every
combination is a point) and `[table]` (lists of one length; row k is a point), the two
combined when both are given. Keys are the scene file's `section.key`. Every point is one
`grainwarp collapse` run, a Dask task, with its folder `OUT/points/p-HASH/` (`run.h5`,
its XDMF sidecar and PNG, `log.txt`, `result.json`); HASH is that of the point's whole
command line, so a point keeps its folder when the sweep file gains values.

- Every point's options are checked (the main job's own rules) before any worker starts;
  an unreachable scheduler and an output folder holding something else are refused, and
  nothing there is removed without `--overwrite`.
- A killed sweep, run again with the same command, skips the points that finished
  (`result.json`) and resumes a point that was cut short from its own checkpoint.
- A point that fails (diverged, out of memory, a worker lost) is recorded with its error
  in `result.json` and the table; the others go on; `--retry-failed` runs it again.
- Results: `OUT/sweep.csv` and `OUT/sweep.h5` (a row per point: the swept keys, status,
  error, every scalar result), `OUT/sweep_summary.csv` (each combination of the swept keys
  other than `run.seed`: mean, standard deviation, standard error and count of each
  quantity, over seeds and over the replicas of a point) and `OUT/sweep.png` (`[plot]`).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import hashlib
import io
import itertools
import json
import math
import os
import shutil
import sys
import time
import traceback
from dataclasses import dataclass, field

import numpy as np

from .checks import InputError, Parser, cli_int

TOP_KEYS = ("scene", "out", "set", "product", "table", "plot")
PLOT_KEYS = ("x", "y", "group", "log_x", "log_y")
FORBIDDEN = {"output.out": "each point writes OUT/points/p-HASH/run.h5",
             "output.quiet": "points always run quietly (their progress is the sweep's)"}
DEFAULT_Y = ("runout", "H_inf_over_L0")
MANIFEST = "sweep.json"
KIND = "grainwarp sweep"
# a point's measures carried into the table (a run of replicas: each replica's value)
REPLICA_MEASURES = ("runout", "H_inf_over_L0", "H0_over_L0", "packing_fraction", "orientation_a_final",
                    "orientation_theta_star_final", "orientation_a_in_plane_final", "axes_out_of_plane_final",
                    "surface_angle_final")

EXAMPLE = '''# grainwarp sweep file: every point is one `grainwarp collapse` run
# scene = "scene.toml"        # a scene file (relative to this file); default: the main job's defaults
out = "results/sweep"         # the sweep's folder

[set]                         # keys of every point (a scene file's section.key)
"run.run_max" = 0.6
"run.settle_max" = 0.4

[product]                     # lists of values: every combination is a point
"grains.aspect" = [1.0, 3.0]
"run.seed" = [0, 1, 2]        # seeds: the summary's mean, spread and standard error

# [table]                     # or lists of one length: row k is a point (with [product]: each
# "column.L0" = [0.04, 0.06]  #   row combined with every product point)
# "column.column_aspect" = [1.0, 2.0]

[plot]
x = "grains.aspect"           # default: the first swept key other than run.seed
y = ["runout", "H_inf_over_L0"]   # result quantities (see a point's result.json)
# group = "column.column_aspect"  # one line per value of this key
log_x = false
log_y = false
'''


# ---------------------------------------------------------------------- the sweep file
@dataclass
class Point:
    values: dict  # swept key -> value
    argv: list  # the main job's options (no --out)
    key: str = ""  # hash of argv
    folder: str = ""
    result: dict = field(default_factory=dict)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, float) and not math.isfinite(v):
        return ("-inf" if v < 0 else "inf") if math.isinf(v) else "nan"
    return repr(v)


def _check_key(key, where):
    if not isinstance(key, str) or key.count(".") != 1:
        raise InputError(f"{where}: key {key!r} must be a scene file's section.key, e.g. grains.aspect")
    if key in FORBIDDEN:
        raise InputError(f"{where}: {key} cannot be set in a sweep ({FORBIDDEN[key]})")


def load(path: str) -> dict:
    """The sweep file, its structure checked (values are checked per point later)."""
    from .scenefile import load as load_toml

    spec = load_toml(path, "sweep file")
    bad = sorted(set(spec) - set(TOP_KEYS))
    if bad:
        raise InputError(f"{path}: unknown key(s) {', '.join(bad)}; a sweep file takes {', '.join(TOP_KEYS)}")
    for t in ("set", "product", "table", "plot"):
        if not isinstance(spec.setdefault(t, {}), dict):
            raise InputError(f"{path}: {t} must be a table ([{t}]), got {spec[t]!r:.40}")
    if "scene" in spec and not isinstance(spec["scene"], str):
        raise InputError(f"{path}: scene must be a file name, got {spec['scene']!r:.40}")
    if "out" in spec and not isinstance(spec["out"], str):
        raise InputError(f"{path}: out must be a folder name, got {spec['out']!r:.40}")
    for k, v in spec["set"].items():
        _check_key(k, f"{path} [set]")
        if isinstance(v, (list, dict)):
            raise InputError(f"{path} [set]: {k} must be a single value, got {v!r:.40} (lists go in [product] or [table])")
    lengths = set()
    for t in ("product", "table"):
        for k, v in spec[t].items():
            _check_key(k, f"{path} [{t}]")
            if not isinstance(v, list) or not v:
                raise InputError(f"{path} [{t}]: {k} must be a non-empty list of values, got {v!r:.40}")
            if any(isinstance(x, (list, dict)) for x in v):
                raise InputError(f"{path} [{t}]: {k} must list single values, got {v!r:.60}")
            if k in spec["set"]:
                raise InputError(f"{path}: {k} is both in [set] and in [{t}]")
            if t == "table":
                lengths.add(len(v))
    both = set(spec["product"]) & set(spec["table"])
    if both:
        raise InputError(f"{path}: {', '.join(sorted(both))} both in [product] and in [table]")
    if len(lengths) > 1:
        raise InputError(f"{path} [table]: the lists must have one length, got "
                         + ", ".join(f"{k}: {len(v)}" for k, v in spec["table"].items()))
    bad = sorted(set(spec["plot"]) - set(PLOT_KEYS))
    if bad:
        raise InputError(f"{path} [plot]: unknown key(s) {', '.join(bad)}; [plot] takes {', '.join(PLOT_KEYS)}")
    swept = list(spec["table"]) + list(spec["product"])
    for k in ("x", "group"):
        v = spec["plot"].get(k)
        if v is not None and v not in swept:
            raise InputError(f"{path} [plot]: {k} = {v!r} is not a swept key; the swept keys are {', '.join(swept)}")
    y = spec["plot"].get("y", list(DEFAULT_Y))
    if isinstance(y, str):
        y = [y]
    if not isinstance(y, list) or not y or not all(isinstance(q, str) for q in y):
        raise InputError(f"{path} [plot]: y must be a result name or a list of them, got {y!r:.40}")
    spec["plot"]["y"] = y
    for k in ("log_x", "log_y"):
        if not isinstance(spec["plot"].setdefault(k, False), bool):
            raise InputError(f"{path} [plot]: {k} must be true or false, got {spec['plot'][k]!r}")
    spec["_dir"] = os.path.dirname(os.path.abspath(path))
    return spec


def apply_sets(spec: dict, items: list):
    """--set SECTION.KEY=VALUE items into the file's [set] (later ones win); a swept key
    is refused (the lists decide it)."""
    from .scenefile import parse_set

    for text in items:
        ((section, kv),) = parse_set(text).items()
        ((key, value),) = kv.items()
        k = f"{section}.{key}"
        _check_key(k, "--set")
        if k in spec["product"] or k in spec["table"]:
            raise InputError(f"--set {text!r}: {k} is swept by the file ([product] or [table]); set it there")
        spec["set"][k] = value


def points(spec: dict) -> list:
    """The sweep's points in order: table rows (outer) x product combinations (inner)."""
    table = spec["table"]
    rows = [dict(zip(table, vals)) for vals in zip(*table.values())] if table else [{}]
    prod = spec["product"]
    combos = [dict(zip(prod, vals)) for vals in itertools.product(*prod.values())] if prod else [{}]
    scene = []
    if spec.get("scene"):
        scene = [os.path.normpath(os.path.join(spec["_dir"], spec["scene"]))]
    fixed = [x for k, v in spec["set"].items() for x in ("--set", f"{k}={_toml_value(v)}")]
    out = []
    for row in rows:
        for combo in combos:
            values = {**row, **combo}
            argv = scene + fixed + [x for k, v in values.items() for x in ("--set", f"{k}={_toml_value(v)}")]
            out.append(Point(values=values, argv=argv))
    return out


def point_key(argv: list) -> str:
    """The hash of a point's command line (a scene file counted by its content)."""
    h = hashlib.sha256()
    for x in argv:
        if x.endswith(".toml") and os.path.isfile(x):
            with open(x, "rb") as f:
                h.update(b"scene:" + hashlib.sha256(f.read()).digest())
        else:
            h.update(x.encode())
        h.update(b"\0")
    return h.hexdigest()[:16]


def base_key(spec: dict) -> str:
    """What makes two sweep files one study: the scene file and [set] (not the lists)."""
    scene = []
    if spec.get("scene"):
        scene = [os.path.normpath(os.path.join(spec["_dir"], spec["scene"]))]
    return point_key(scene + [f"{k}={_toml_value(v)}" for k, v in sorted(spec["set"].items())])


def check_points(pts: list, local_device: bool = True) -> list:
    """Each point's options parsed by the main job's rules, before anything runs: an
    InputError naming the point and its values otherwise. local_device False (a remote
    scheduler): the device is checked on the worker instead. Returns the parsed options."""
    from . import collapse

    parsed = []
    for i, p in enumerate(pts):
        argv = list(p.argv) + ["--out", os.path.join("sweep-check", "run.h5"), "--overwrite"]
        if not local_device:  # the workers' devices are not this machine's: check the rest on the CPU
            argv = [x if not x.startswith("run.device=") else 'run.device="cpu"' for x in argv] + ["--device", "cpu"]
        err = io.StringIO()
        try:
            with contextlib.redirect_stderr(err):
                parsed.append(collapse.parse(argv))
        except SystemExit:
            what = ", ".join(f"{k}={v!r}" for k, v in p.values.items()) or "the base scene"
            msg = err.getvalue().strip().splitlines()[-1] if err.getvalue().strip() else "invalid options"
            msg = msg.split("error: ", 1)[-1]
            raise InputError(f"sweep point {i} ({what}): {msg}") from None
    return parsed


# ---------------------------------------------------------------------- the output folder
def _write_json(path, obj):
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(obj, f, indent=1, default=_jsonable)
    os.replace(tmp, path)


def _jsonable(v):
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    return str(v)


def check_out(out: str, spec: dict, overwrite: bool) -> bool:
    """Refuse a folder holding something else (a file, another sweep, anything not a
    sweep) unless overwrite. Returns whether what is there must be cleared first."""
    if os.path.exists(out) and not os.path.isdir(out):
        raise InputError(f"--out {out!r} is a file; a sweep writes a folder")
    if not (os.path.isdir(out) and os.listdir(out)):
        probe = os.path.abspath(out)
        while not os.path.exists(probe):
            probe = os.path.dirname(probe)
        if not os.access(probe, os.W_OK | os.X_OK):
            raise InputError(f"--out {out!r}: the folder {probe!r} is not writable")
        return False
    old = None
    try:
        with open(os.path.join(out, MANIFEST)) as f:
            old = json.load(f)
    except (OSError, ValueError):
        pass
    ours = isinstance(old, dict) and old.get("kind") == KIND
    if ours and old.get("base") == base_key(spec):
        return False
    if not overwrite:
        what = "another sweep's results (another scene or [set])" if ours else "files that are not a sweep's"
        raise InputError(f"--out {out!r} holds {what}; give another --out, or --overwrite to replace them")
    return True


def prepare_out(out: str, clear: bool):
    """The sweep's folders; clear: first remove only what a sweep writes there."""
    if clear:
        for name in ("points", MANIFEST, "sweep.csv", "sweep.h5", "sweep_summary.csv", "sweep.png"):
            p = os.path.join(out, name)
            if os.path.isdir(p):
                shutil.rmtree(p)
            elif os.path.exists(p):
                os.remove(p)
    os.makedirs(os.path.join(out, "points"), exist_ok=True)


def finished(p: Point, retry_failed: bool) -> bool:
    path = os.path.join(p.folder, "result.json")
    if not os.path.isfile(path):
        return False
    try:
        with open(path) as f:
            r = json.load(f)
    except (OSError, ValueError):
        return False
    if r.get("key") != p.key:
        return False
    if r.get("status") != "complete" and retry_failed:
        return False
    p.result = r
    return True


# ---------------------------------------------------------------------- one point (a task)
def _worker_device(argv: list) -> list:
    """A bare `cuda` device on a local cluster's worker k becomes cuda:k (one GPU each)."""
    devs = [x for x in argv if x.startswith("run.device=")]
    if not devs or json.loads(devs[-1].split("=", 1)[1]) != "cuda":
        return argv
    try:
        from distributed import get_worker

        name = get_worker().name
        k = int(name) if isinstance(name, int) or str(name).isdigit() else 0
    except (ImportError, ValueError):
        k = 0
    import warp as wp

    n = max(1, wp.get_cuda_device_count())
    return argv + ["--set", f"run.device=\"cuda:{k % n}\""]


def run_point(argv: list, folder: str, key: str) -> dict:
    """Run one point (its main job) in folder; returns and writes result.json. Never
    raises for a failed run: the error is the result."""
    from . import collapse

    os.makedirs(folder, exist_ok=True)
    out = os.path.join(folder, "run.h5")
    argv = _worker_device(list(argv)) + ["--out", out, "--quiet", "--overwrite"]  # the point's own file
    ckpt = collapse.checkpoint_path(out)
    resumed = os.path.isfile(ckpt)
    if resumed:
        argv.append("--resume")
    t0 = time.perf_counter()
    rec = dict(key=key, argv=argv, resumed=resumed, host=os.uname().nodename, pid=os.getpid())
    log = os.path.join(folder, "log.txt")
    with open(log, "a") as f, contextlib.redirect_stdout(f), contextlib.redirect_stderr(f):
        try:
            res = collapse.main(argv)
            status = res.get("status", "complete")
            rec.update(status=status, results={k: v for k, v in res.items() if np.isscalar(v)})
            if status != "complete":
                rec["error"] = f"the run ended {status} (see {log})"
            elif int(res.get("replicas", 1)) > 1:
                import h5py

                with h5py.File(out, "r") as h:
                    rec["replicas"] = {q: h["replicas"][q][()].tolist() for q in REPLICA_MEASURES
                                       if q in h["replicas"]}
        except SystemExit as e:  # the main job refused its options (checked before, so rare)
            rec.update(status="failed", error=f"the main job exited with status {e.code} (see {log})")
        except Exception as e:  # noqa: BLE001 - a failed point is a result, not the sweep's end
            traceback.print_exc(file=f)
            rec.update(status="failed", error=f"{type(e).__name__}: {e}")
    rec["wall_seconds"] = time.perf_counter() - t0
    _write_json(os.path.join(folder, "result.json"), rec)
    return rec


# ---------------------------------------------------------------------- the cluster
def _client(scheduler: str | None, workers: int | None, gpu: bool):
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise InputError("grainwarp sweep needs Dask: pip install 'grainwarp[sweep]' (dask, distributed)") from None
    if scheduler:
        try:
            return Client(scheduler, timeout="5s"), None
        except (OSError, TimeoutError, ValueError) as e:
            raise InputError(f"--scheduler {scheduler!r}: cannot reach it ({type(e).__name__}: {e})") from None
    if workers is None:
        if gpu:
            import warp as wp

            workers = max(1, wp.get_cuda_device_count())
        else:
            workers = os.cpu_count() or 1
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                           silence_logs=40)
    return Client(cluster), cluster


# ---------------------------------------------------------------------- results
def _scalar(v):
    if isinstance(v, bool):
        return int(v)
    if isinstance(v, (int, float, np.integer, np.floating)):
        return float(v)
    return None


def rows(pts: list) -> tuple[list, list]:
    """(column names, one dict per point): point, the swept keys, status, error, results."""
    swept = list(pts[0].values) if pts else []
    res_keys = []
    for p in pts:
        for k, v in p.result.get("results", {}).items():
            if k not in res_keys and _scalar(v) is not None:
                res_keys.append(k)
    res_keys = [k for k in res_keys if k not in ("point", "status", "error", "point_wall_seconds", *swept)]
    cols = ["point", *swept, "status", "error", "point_wall_seconds", *res_keys]
    out = []
    for p in pts:
        r = {"point": p.key, **p.values, "status": p.result.get("status", "not run"),
             "error": p.result.get("error", ""),
             "point_wall_seconds": p.result.get("wall_seconds", float("nan"))}
        for k in res_keys:
            v = _scalar(p.result.get("results", {}).get(k))
            r[k] = float("nan") if v is None else v
        out.append(r)
    return cols, out


def samples(p: Point, q: str) -> list:
    """A point's values of quantity q: each replica's, or the run's one."""
    if p.result.get("status") != "complete":
        return []
    rep = p.result.get("replicas", {})
    if q in rep:
        return [float(x) for x in rep[q]]
    v = _scalar(p.result.get("results", {}).get(q))
    return [] if v is None else [v]


def summary(pts: list, quantities) -> tuple[list, list]:
    """Each combination of the swept keys other than run.seed, with the mean, standard
    deviation, standard error and count of every quantity over its seeds and replicas."""
    from .ensemble import spread

    keys = [k for k in (pts[0].values if pts else {}) if k != "run.seed"]
    groups = {}
    for p in pts:
        groups.setdefault(tuple(p.values[k] for k in keys), []).append(p)
    cols = list(keys) + ["points", "failed"]
    for q in quantities:
        cols += [f"{q}_mean", f"{q}_std", f"{q}_sem", f"{q}_n"]
    out = []
    for g, members in groups.items():
        r = dict(zip(keys, g))
        r["points"] = len(members)
        r["failed"] = sum(m.result.get("status") not in ("complete", None) for m in members)
        for q in quantities:
            vals = [x for m in members for x in samples(m, q)]
            s = spread(vals) if vals else dict(mean=float("nan"), std=float("nan"), sem=float("nan"), n=0)
            r.update({f"{q}_mean": s["mean"], f"{q}_std": s["std"], f"{q}_sem": s["sem"], f"{q}_n": s["n"]})
        out.append(r)
    return cols, out


def _write_csv(path, cols, data):
    tmp = path + ".tmp"
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for r in data:
            w.writerow(r)
    os.replace(tmp, path)


def _write_h5(path, cols, data, scols, sdata, attrs):
    import h5py

    tmp = path + ".tmp"
    with h5py.File(tmp, "w") as f:
        for name, (cs, ds) in (("points", (cols, data)), ("summary", (scols, sdata))):
            g = f.create_group(name)
            for c in cs:
                vals = [r.get(c) for r in ds]
                if all(isinstance(v, (int, float, bool, np.number)) and not isinstance(v, str) for v in vals):
                    g[c] = np.asarray(vals, dtype=np.float64)
                else:
                    g[c] = np.asarray(["" if v is None else str(v) for v in vals], dtype=h5py.string_dtype())
        for k, v in attrs.items():
            f.attrs[k] = v
    os.replace(tmp, path)


def plot(path, spec, pts, scols, sdata):
    """One panel per quantity: mean against x with standard-deviation bars, a line per group."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = [k for k in (pts[0].values if pts else {}) if k != "run.seed"]
    if not keys:
        return None
    pl = spec["plot"]
    x = pl.get("x") if pl.get("x") in keys else keys[0]
    group = pl.get("group") if pl.get("group") in keys and pl.get("group") != x else None
    ys = pl["y"]
    fig, axes = plt.subplots(1, len(ys), figsize=(4.2 * len(ys), 3.4), squeeze=False)
    values = list(dict.fromkeys(r[x] for r in sdata))
    numeric = all(_scalar(v) is not None for v in values)

    def at(v):  # a categorical x (shapes, methods): its place in the list
        return float(v) if numeric else float(values.index(v))

    for ax, q in zip(axes[0], ys):
        by = {}
        for r in sdata:
            by.setdefault(r[group] if group else None, []).append(r)
        for g, members in by.items():
            members = [m for m in members if m.get(f"{q}_n", 0)]
            members.sort(key=lambda m: at(m[x]))
            if not members:
                continue
            ax.errorbar([at(m[x]) for m in members], [m[f"{q}_mean"] for m in members],
                        yerr=[m[f"{q}_std"] for m in members], marker="o", capsize=3,
                        label=None if g is None else f"{group} = {g}")
        if not numeric:
            ax.set_xticks(range(len(values)), [str(v) for v in values])
        ax.set_xlabel(x)
        ax.set_ylabel(q)
        if pl.get("log_x"):
            ax.set_xscale("log")
        if pl.get("log_y"):
            ax.set_yscale("log")
        if group:
            ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.suptitle("sweep: mean +- standard deviation over seeds and replicas", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def gather(out: str, spec: dict, pts: list) -> dict:
    """Write the tables and the chart of what has finished; returns their paths."""
    cols, data = rows(pts)
    quantities = list(dict.fromkeys(list(spec["plot"]["y"]) + [q for q in REPLICA_MEASURES if q in cols]))
    scols, sdata = summary(pts, quantities)
    paths = dict(csv=os.path.join(out, "sweep.csv"), summary=os.path.join(out, "sweep_summary.csv"),
                 h5=os.path.join(out, "sweep.h5"), png=os.path.join(out, "sweep.png"))
    _write_csv(paths["csv"], cols, data)
    _write_csv(paths["summary"], scols, sdata)
    _write_h5(paths["h5"], cols, data, scols, sdata, {"kind": KIND, "points": len(pts)})
    done = [p for p in pts if p.result.get("status") == "complete"]
    paths["png"] = plot(paths["png"], spec, pts, scols, sdata) if done else None
    return paths


# ---------------------------------------------------------------------- command line
def parser() -> Parser:
    p = Parser(prog="grainwarp sweep", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("file", nargs="?", help="the sweep file (TOML)")
    p.add_argument("--out", default=None, help="the sweep's folder (default: the file's out, else results/sweep)")
    p.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler (default: a local cluster)")
    p.add_argument("--workers", type=cli_int(1, 4096), default=None,
                   help="local cluster's workers (default: one per CPU core; with CUDA points one per GPU)")
    p.add_argument("--set", metavar="SECTION.KEY=VALUE", action="append", default=[],
                   help="a scene key for every point, over the file's [set] (repeatable; not a swept key)")
    p.add_argument("--retry-failed", action="store_true", help="run the failed points again")
    p.add_argument("--overwrite", action="store_true", help="replace what --out holds if it is not this sweep's")
    p.add_argument("--dry-run", action="store_true", help="check the points and list them; run nothing")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no line per point")
    p.add_argument("--print-example", action="store_true", help="print a commented sweep file and exit")
    return p


def main(argv=None) -> dict:
    p = parser()
    a = p.parse_args(argv)
    if a.print_example:
        print(EXAMPLE)
        return {"status": "complete", "exit_code": 0}
    if a.file is None:
        p.error("the sweep file is missing: grainwarp sweep SWEEP.toml (--print-example writes one)")
    spec = load(a.file)
    apply_sets(spec, a.set)
    out = a.out or spec.get("out") or os.path.join("results", "sweep")
    pts = points(spec)
    parsed = check_points(pts, local_device=a.scheduler is None)
    for pt in pts:
        pt.key = point_key(pt.argv)
        pt.folder = os.path.join(out, "points", f"p-{pt.key}")
    if len({pt.key for pt in pts}) < len(pts):
        raise InputError(f"{a.file}: two points have the same options (a list repeats a value)")
    if a.dry_run:
        for i, pt in enumerate(pts):
            print(f"{i:4d} p-{pt.key} " + " ".join(f"{k}={v!r}" for k, v in pt.values.items()))
        print(f"{len(pts)} points; nothing run (--dry-run)")
        return {"status": "complete", "exit_code": 0, "points": len(pts)}
    gpu = any(str(x.device).startswith("cuda") for x in parsed)
    clear = check_out(out, spec, a.overwrite)
    todo = [pt for pt in pts if clear or not finished(pt, a.retry_failed)]
    skipped = len(pts) - len(todo)
    client = cluster = None
    if todo:  # the cluster before anything is written: an unreachable scheduler leaves no trace
        client, cluster = _client(a.scheduler, a.workers, gpu)
    prepare_out(out, clear)
    _write_json(os.path.join(out, MANIFEST), dict(kind=KIND, base=base_key(spec), file=os.path.abspath(a.file),
                                                  points=[dict(key=pt.key, values=pt.values, argv=pt.argv)
                                                          for pt in pts]))
    status = "complete"
    t0 = time.perf_counter()
    if todo:
        try:
            status = _run(client, todo, a, skipped, len(pts), own=cluster is not None)
        finally:
            with contextlib.suppress(Exception):
                client.close()
            if cluster is not None:
                with contextlib.suppress(Exception):
                    cluster.close()
    paths = gather(out, spec, pts)
    failed = [pt for pt in pts if pt.result.get("status") not in (None, "complete")]
    missing = [pt for pt in pts if not pt.result]
    print(f"sweep: {len(pts)} points, {skipped} done before, {len(pts) - skipped - len(missing)} run now "
          f"({len(failed)} failed) in {time.perf_counter() - t0:.1f} s; wrote {paths['csv']}, {paths['summary']}, "
          f"{paths['h5']}" + (f", {paths['png']}" if paths["png"] else ""))
    for pt in failed:
        print(f"  failed: p-{pt.key} {pt.values}: {pt.result.get('error')}")
    if status == "interrupted":
        print(f"grainwarp sweep: interrupted; {len(missing)} points not finished: run the same command again "
              f"to go on", file=sys.stderr)
        return {"status": "interrupted", "exit_code": 130, "paths": paths}
    return {"status": "complete", "exit_code": 1 if failed else 0, "paths": paths, "failed": len(failed),
            "points": len(pts)}


def _run(client, todo, a, skipped, total, own: bool) -> str:
    """Submit the points and collect them as they finish. SIGINT / SIGTERM stop the wait:
    the points not started are cancelled; on our own local cluster the running ones are
    killed at once (their last checkpoints stay for the next run, which resumes them); an
    existing cluster's running tasks cannot be stopped from here and finish on their own."""
    from distributed import wait

    from .signals import Interrupts

    futures = {}
    for pt in todo:
        f = client.submit(run_point, pt.argv, os.path.abspath(pt.folder), pt.key, key=f"point-{pt.key}", pure=False)
        futures[f] = pt
    try:
        from tqdm import tqdm

        bar = tqdm(total=total, initial=skipped, unit="point", disable=a.quiet, desc="sweep")
    except ImportError:  # pragma: no cover
        bar = None
    pending = set(futures)
    with Interrupts() as stop:
        try:
            while pending:
                stop.check()
                try:
                    done, pending = wait(pending, timeout=0.5, return_when="FIRST_COMPLETED")
                except TimeoutError:
                    continue
                for f in done:
                    _collect(futures[f], f, bar, a.quiet)
        except KeyboardInterrupt:
            for f in pending:
                f.cancel()
            if own:
                _kill_workers(client)
            return "interrupted"
        finally:
            if bar is not None:
                bar.close()
    return "complete"


def _kill_workers(client):
    import signal

    with contextlib.suppress(Exception):
        for pid in client.run(os.getpid, nanny=False).values():
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)


def _collect(pt, f, bar, quiet):
    try:
        pt.result = f.result()
    except Exception as e:  # noqa: BLE001 - a worker lost (killed, out of memory): record it
        pt.result = dict(key=pt.key, status="failed", error=f"{type(e).__name__}: {e}")
        os.makedirs(pt.folder, exist_ok=True)
        _write_json(os.path.join(pt.folder, "result.json"), pt.result)
    if bar is not None:
        bar.update(1)
        if not quiet:
            r = pt.result.get("results", {})
            what = (f"runout {r['runout']:.3f}" if "runout" in r else
                    f"runout {r['runout_mean']:.3f} +- {r['runout_std']:.3f}" if "runout_mean" in r else
                    pt.result.get("error", ""))
            bar.write(f"p-{pt.key} {pt.values}: {pt.result.get('status')} {what}")
