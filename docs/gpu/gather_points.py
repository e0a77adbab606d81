"""Gathers a sweep's per-point results into one small HDF5 file (no frames): for each
point folder OUT/points/p-HASH/, its run.h5's root attributes and /replicas table and its
result.json's argv and status, as group /points/p-HASH; the engine's warnings from the
point's log.txt (attribute "warnings"); and where the run's grains have an axis, each
replica's theta of its free grains' axes settled and deposited (datasets
orientation/settled/K and orientation/final/K, as docs/bench/orientation_compare.py reads
them from a run file). `docs/bench/runout_fit.py`, `points_table.py --gathered` and
`orientation_compare.py` read the gathered file like the run files themselves.

    python docs/gpu/gather_points.py results/validation_3d gathered_3d.h5
    python docs/gpu/gather_points.py results/a results/b gathered.h5     # several sweeps into one file
"""

import argparse
import json
import sys
from pathlib import Path

import h5py
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))


def warnings_of(log: Path, most: int = 40) -> str:
    """The lines of a point's log that carry a warning (at most `most` of them)."""
    if not log.exists():
        return ""
    lines = [x for x in log.read_text(errors="replace").splitlines() if "Warning" in x or "warning:" in x]
    return "\n".join(lines[:most])


def orientations(run: Path, grp) -> None:
    """Each replica's settled and deposited axis angles (orientation_compare.read) into grp."""
    from orientation_compare import read

    try:
        r = read(str(run))
    except (KeyError, ValueError, IndexError):  # spheres without an axis, or a run without frames
        return
    o = grp.create_group("orientation")
    o.attrs["grain"], o.attrs["start"] = r["grain"], r["orientation"]
    for name in ("settled", "final"):
        g = o.create_group(name)
        for k, th in enumerate(r[name]):
            g[str(k)] = np.asarray(th, np.float32)


def gather(sweep_dirs, dest: Path) -> int:
    """Every finished point of the sweep folders sweep_dirs (a Path or a list of them) into
    dest; returns how many."""
    dirs = [sweep_dirs] if isinstance(sweep_dirs, Path) else list(sweep_dirs)
    n = 0
    with h5py.File(dest, "w") as out:
        grp = out.create_group("points")
        for point in sorted(p for d in dirs for p in (d / "points").glob("p-*")):
            run, res = point / "run.h5", point / "result.json"
            if not run.exists() or not res.exists():
                continue
            rec = json.loads(res.read_text())
            g = grp.create_group(point.name)
            g.attrs["argv"] = json.dumps(rec.get("argv", []))
            g.attrs["status"] = rec.get("status", "")
            g.attrs["warnings"] = warnings_of(point / "log.txt")
            with h5py.File(run, "r") as f:
                for k, v in f.attrs.items():
                    g.attrs[k] = v
                if "replicas" in f:  # the per-replica scalars (not the finished scenes' grain states)
                    t = g.create_group("replicas")
                    for k, v in f["replicas"].items():
                        if isinstance(v, h5py.Dataset) and v.ndim <= 1:
                            t[k] = v[()]
            orientations(run, g)
            n += 1
    return n


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("sweep_dir", type=Path, nargs="+", help="one or more sweep folders")
    p.add_argument("dest", type=Path)
    a = p.parse_args()
    print(f"{gather(a.sweep_dir, a.dest)} points gathered into {a.dest}")
