"""The P(theta) fit of finished 3D runs of replicas again, from the flow plane's block of
the orientation tensor (`analysis.orientation_in_plane`) beside the projected angles' fit
that the runs recorded, for points run before the tensor's fit was in the tables.

    python docs/bench/orientation_in_plane.py results/shape_3d_a1/points/p-*/run.h5 [--csv OUT.csv]

Each replica's settled state is the first frame at which its phase is 1 (the frame written
right after the settling ended: the state that was measured), its final state the first
frame at phase 2; the grains' long axes are /frames/axis3, the glued floor's grains left
out. The projected fit is recomputed from the same axes and checked against the recorded
orientation_a_settled / _final, so a frame misread shows as a mismatch.
"""

import argparse
import csv
import sys

import h5py
import numpy as np

from grainwarp import analysis


def replicas_of(path):
    rows = []
    with h5py.File(path, "r") as f:
        phase = f["frames/replica_phase"][()]
        start = f["model/scene_body_start"][()]
        fixed = f["model/body_fixed"][()].astype(bool)
        rec = f["replicas"]
        args = {k: f.attrs[k] for k in ("shape", "aspect", "orientation") if k in f.attrs}
        for k in range(phase.shape[1]):
            ids = np.arange(start[k], start[k + 1])
            ids = ids[~fixed[ids]]
            row = {}
            for name, ph in (("settled", 1), ("final", 2)):
                at = np.flatnonzero(phase[:, k] >= ph)
                if not len(at):
                    continue
                axes = f["frames/axis3"][at[0]][ids]
                proj = analysis.fit_orientation(analysis.orientation_angles(axes))
                plane = analysis.orientation_in_plane(axes)
                recorded = float(rec[f"orientation_a_{name}"][k])
                if abs(proj["a"] - recorded) > 1e-5:
                    sys.exit(f"{path}: replica {k}'s {name} frame gives a = {proj['a']:.6f}, recorded {recorded:.6f}")
                row.update({f"a_{name}": proj["a"], f"a_in_plane_{name}": plane["a"],
                            f"out_of_plane_{name}": plane["out_of_plane"],
                            f"theta_star_in_plane_{name}": np.degrees(plane["theta_star"])})
            rows.append(row)
    return args, rows


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="+")
    p.add_argument("--csv", default=None)
    a = p.parse_args(argv)
    out = []
    print("| run | grains | aspect | start | a settled (projected / plane) | out of plane settled | "
          "a final (projected / plane) | out of plane final | theta* final (plane) |\n|---|---|---|---|---|---|---|---|---|")
    for path in a.runs:
        args, rows = replicas_of(path)
        if not rows or "a_final" not in rows[0]:
            continue

        def pm(q, f=".2f"):
            v = np.array([r[q] for r in rows])
            return f"{v.mean():{f}} +- {v.std(ddof=1):{f}}"

        desc = dict(run=path, shape=args.get("shape"), aspect=args.get("aspect"), orientation=args.get("orientation"))
        print(f"| {path.split('/')[-2]} | {desc['shape']} | {desc['aspect']} | {desc['orientation']} | "
              f"{pm('a_settled')} / {pm('a_in_plane_settled')} | {pm('out_of_plane_settled')} | "
              f"{pm('a_final')} / {pm('a_in_plane_final')} | {pm('out_of_plane_final')} | "
              f"{pm('theta_star_in_plane_final', '.0f')} |")
        for k, r in enumerate(rows):
            out.append(dict(desc, replica=k, **r))
    if a.csv:
        with open(a.csv, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(out[0]))
            w.writeheader()
            w.writerows(out)
        print(f"wrote {a.csv}")


if __name__ == "__main__":
    main()
