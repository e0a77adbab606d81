"""The million-rod collapse's scene on the host, without running it: the grain count, the
packed start's contacts, the build and detection times and the peak resident memory, for
`docs/gpu/session20.sh`'s `bigcollapse` scene (BENCHMARKS.md, "The million-rod collapse:
a run that fits").

    python docs/bench/bigcollapse_build.py [--json OUT.json] [-- collapse options ...]

Options after `--` replace the defaults below (the scene of `bigcollapse`).
"""

import argparse
import json
import resource
import sys
import time
import warnings

SCENE = ["--aspect", "3", "--spheres", "3", "--diameter", "0.005", "--orientation", "across", "--rain", "packed",
         "--L0", "0.24", "--width", "11.76", "--column-aspect", "0.5"]


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    extra = argv[argv.index("--") + 1:] if "--" in argv else SCENE
    own = argv[: argv.index("--")] if "--" in argv else argv
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--json", default=None)
    a = p.parse_args(own)
    warnings.simplefilter("ignore")
    from grainwarp import collapse

    t0 = time.perf_counter()
    args = collapse.parse(extra + ["--out", "/tmp/bigcollapse_build_unused.h5", "--overwrite", "--quiet"])
    sim, _ = collapse.build(args)
    t1 = time.perf_counter()
    contacts = len(sim.detect()["body_a"])
    t2 = time.perf_counter()
    top = float(sim.state.numpy()["x"][:, -1].max())
    out = dict(scene=extra, bodies=int(sim.model.n_bodies), spheres=int(sim.model.n_spheres), contacts=contacts,
               contacts_per_body=contacts / sim.model.n_bodies, highest_centre_m=top, build_s=t1 - t0,
               detect_s=t2 - t1, peak_resident_GB=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6)
    print(json.dumps(out, indent=1))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
