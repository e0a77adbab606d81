"""Old against new reader and rod mass-property costs (docs/bench/readers_old_new.sh runs it)."""
import os, sys, time, numpy as np
sys.path.insert(0, os.environ['OLD'])
import old_fclib
from grainwarp import fclib
from grainwarp.shapes import revolution_mass_properties as new_rev
def make(nc, path):
    toks = ["3", str(nc), "1", str(3*nc), str(3*nc), str(nc), str(nc), str(nc)]
    toks += [str(3*(k+1)) for k in range(nc)] * 2
    toks += [str(nc+1), str(nc)] + [str(k) for k in range(nc+1)] + [str(k) for k in range(nc)]
    for k in range(nc):
        toks += [str(k), "2", "0.1", "0", "0.2", "1", "0", "0", "0", "1"]
    toks += ["-1"]*(3*nc) + ["0.5"]*nc
    open(path, 'w').write(" ".join(toks))
NEW_ONLY = "--new-only" in sys.argv
for nc in (20000, 40000, 80000):
    make(nc, os.path.join(os.environ['OLD'], 'p.dat'))
    ts = {"old": [], "new": []}
    for rep in range(2):
        for name, mod in ((("new", fclib),) if NEW_ONLY or nc > 40000 else (("old", old_fclib), ("new", fclib))):
            t = time.perf_counter(); p = mod.load(os.path.join(os.environ['OLD'], 'p.dat')); ts[name].append(time.perf_counter() - t)
    old = f"old {min(ts['old']):.2f} s, " if ts["old"] else "old not run (quadratic: minutes), "
    print(f"dat one line, {nc} contacts: {old}new {min(ts['new']):.3f} s")
# mass properties: the old all-pairs revolution integral against the new envelope
src = open(os.path.join(os.environ['OLD'], 'old_shapes.py')).read()
i = src.index('def revolution_mass_properties'); j = src.index('@dataclass')
ns = {"np": np}; exec(src[i:j], ns); old_rev = ns["revolution_mass_properties"]
for n in (300, 1000, 3000):
    x = np.linspace(-1, 1, n); r = np.full(n, 2.0 / (n - 1))
    t = time.perf_counter(); a = old_rev(x, r); to = time.perf_counter() - t
    t = time.perf_counter(); b = new_rev(x, r); tn = time.perf_counter() - t
    print(f"rod of {n} spheres (half-diameter overlap): old {to:.3f} s, new {tn:.4f} s, volume rel diff {abs(a[0]-b[0])/a[0]:.1e}, inertia {abs(a[2][1,1]-b[2][1,1])/a[2][1,1]:.1e}")
for n in (10000, 100000):  # the new one alone (the old one: minutes)
    import warnings
    from grainwarp.shapes import rod
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t = time.perf_counter(); rod(aspect_ratio=n / 2, diameter=0.005, n_spheres=n); tn = time.perf_counter() - t
    print(f"rod(n_spheres={n}) (new only): {tn:.3f} s")
