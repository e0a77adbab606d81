"""Power-law fits of the runout r* = (L_inf - L0) / L0 and of H_inf / L0 against the
settled aspect ratio a = H0 / L0, with bootstrap confidence intervals, from runs of
replicas (`grainwarp collapse --replicas`, or the points of a `grainwarp sweep` of them).

    python docs/bench/runout_fit.py results/sweep/points/p-*/run.h5 --split 1.5 \
        --json fit.json --out fit.png

Each replica is one (a, r*) pair, a its own settled column's. Below --split (in the
nominal a of the run, its replicas' mean) the fit is r* = c1 a^b1, above it r* = c2 a^b2
(least squares in log-log over the replicas), H_inf / L0 likewise; the crossover is where
the two fitted laws meet. 95 % intervals: 2,000 bootstrap resamples of the replicas within
each run. The published laws of ../shared/data/collapse_laws.md are drawn on the chart
(Balmforth & Kerswell's as slopes only: their prefactors depend on the material).

Run files given together are one dataset; each file of docs/gpu/gather_points.py is a
dataset of its own (several on one chart, each fitted apart, --label naming them):

    python docs/bench/runout_fit.py points_3d.h5 points_2d.h5 --label "3D channel" \
        --label "2D" --json fit.json --out fit.png
"""

import argparse
import json

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def read(paths):
    """One record per run: a run file of replicas, or each point of a file that
    docs/gpu/gather_points.py wrote (group /points/p-HASH)."""
    runs = []
    for path in paths:
        with h5py.File(path, "r") as f:
            groups = [(f"{path}:{k}", g) for k, g in f["points"].items()] if "points" in f else [(path, f)]
            for name, g in groups:
                if "replicas" not in g:
                    continue
                t = g["replicas"]
                runs.append(dict(a=t["H0_over_L0"][()], r=t["runout"][()], h=t["H_inf_over_L0"][()],
                                 rest=t["at_rest"][()], path=name, dim=int(g.attrs["dim"]),
                                 mu_r=float(g.attrs["mu_r"])))
    runs.sort(key=lambda x: x["a"].mean())
    return runs


def power_fit(a, y):
    """(c, b) of y = c a^b, least squares in log-log."""
    b, logc = np.polyfit(np.log(a), np.log(y), 1)
    return float(np.exp(logc)), float(b)


def fits(runs, split, rng=None):
    out = {}
    lo = [r for r in runs if r["a"].mean() < split]
    hi = [r for r in runs if r["a"].mean() >= split]
    for q in ("r", "h"):
        for name, group in (("low", lo), ("high", hi)):
            if len(group) < 2:
                continue
            a = np.concatenate([g["a"] for g in group])
            y = np.concatenate([g[q] for g in group])
            ok = y > 0
            out[f"{q}_{name}"] = power_fit(a[ok], y[ok])
        if f"{q}_low" in out and f"{q}_high" in out:
            (c1, b1), (c2, b2) = out[f"{q}_low"], out[f"{q}_high"]
            out[f"{q}_crossover"] = float((c1 / c2) ** (1.0 / (b2 - b1))) if b2 != b1 else float("nan")
    return out


def bootstrap(runs, split, n=2000, seed=0):
    rng = np.random.default_rng(seed)
    draws = []
    for _ in range(n):
        res = []
        for r in runs:
            k = rng.integers(0, len(r["a"]), len(r["a"]))
            res.append({**r, "a": r["a"][k], "r": r["r"][k], "h": r["h"][k]})
        draws.append(fits(res, split))
    return draws


def interval(draws, key, i=None):
    v = np.array([d[key] if i is None else d[key][i] for d in draws if key in d], dtype=float)
    v = v[np.isfinite(v)]
    return [float(np.percentile(v, 2.5)), float(np.percentile(v, 97.5))] if len(v) else [float("nan")] * 2


def summarize(runs, split):
    """The dataset's table: its runs, the fits and their 95 % bootstrap intervals."""
    best, draws = fits(runs, split), bootstrap(runs, split)
    table = {"runs": [dict(path=r["path"], replicas=len(r["a"]), a_mean=float(r["a"].mean()),
                           a_std=float(r["a"].std(ddof=1)), runout_mean=float(r["r"].mean()),
                           runout_std=float(r["r"].std(ddof=1)), runout_sem=float(r["r"].std(ddof=1) / np.sqrt(len(r["r"]))),
                           H_inf_mean=float(r["h"].mean()), H_inf_std=float(r["h"].std(ddof=1)),
                           at_rest=int(r["rest"].sum())) for r in runs],
             "dim": runs[0]["dim"], "mu_r": runs[0]["mu_r"], "split": split, "fits": {}}
    names = {"r": "runout", "h": "H_inf_over_L0"}
    for key, val in best.items():
        q, part = key.split("_", 1)
        if part == "crossover":
            entry = dict(value=val, ci95=interval(draws, key))
        else:
            entry = dict(prefactor=val[0], prefactor_ci95=interval(draws, key, 0), exponent=val[1],
                         exponent_ci95=interval(draws, key, 1))
        table["fits"][f"{names[q]}_{part}"] = entry
    return best, table


def datasets(files, labels):
    """Each gathered sweep file is a dataset of its own; plain run files together make one."""
    plain = [f for f in files if not _gathered(f)]
    sets = [(f, read([f])) for f in files if _gathered(f)]
    if plain:
        sets.insert(0, (plain[0] if len(plain) == 1 else "runs", read(plain)))
    if labels and len(labels) != len(sets):
        raise SystemExit(f"--label: {len(labels)} labels for {len(sets)} datasets")
    out = []
    for k, (name, runs) in enumerate(sets):
        label = labels[k] if labels else f"{runs[0]['dim']}D, mu_r = {runs[0]['mu_r']:g}"
        out.append((label, runs))
    return out


def _gathered(path):
    with h5py.File(path, "r") as f:
        return "points" in f


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("files", nargs="+")
    p.add_argument("--split", type=float, default=1.5, help="nominal a between the two regimes' fits")
    p.add_argument("--label", action="append", default=[], help="a dataset's legend (one per dataset, in order)")
    p.add_argument("--json", default=None)
    p.add_argument("--out", default="runout_fit.png")
    a = p.parse_args(argv)
    sets = datasets(a.files, a.label)
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.4))
    tables = []
    for k, (label, runs) in enumerate(sets):
        best, table = summarize(runs, a.split)
        table["label"] = label
        tables.append(table)
        print(f"# {label}")
        for key, v in table["fits"].items():
            print(key, json.dumps(v))
        colour = f"C{k}"
        for r in runs:
            ax[0].plot(r["a"], r["r"], ".", color=colour, alpha=0.3)
            ax[1].plot(r["a"], r["h"], ".", color=colour, alpha=0.3)
        am = np.array([r["a"].mean() for r in runs])
        for axis, q in ((ax[0], "r"), (ax[1], "h")):
            m = np.array([r[q].mean() for r in runs])
            e = np.array([r[q].std(ddof=1) for r in runs])
            axis.errorbar(am, m, yerr=e, fmt="o", color=colour, capsize=3,
                          label=f"{label}: mean +- sd ({len(runs[0]['a'])} replicas)")
            for part in ("low", "high"):
                if f"{q}_{part}" in best:
                    c, b = best[f"{q}_{part}"]
                    sel = am < a.split if part == "low" else am >= a.split
                    xs = np.linspace(am[sel].min() * 0.8, am[sel].max() * 1.2, 50)
                    axis.plot(xs, c * xs ** b, "-", color=colour, lw=1, label=f"fit {part}: {c:.2f} a^{b:.2f}")
    out = tables[0] if len(tables) == 1 else {"datasets": tables, "split": a.split}
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)
    x = np.logspace(np.log10(0.3), np.log10(14), 100)
    ax[0].plot(x, np.minimum(1.2 * x, 1.9 * x ** (2 / 3)), "k--", lw=1, label="Lube et al. 2005: 1.2 a, 1.9 a^2/3")
    ax[0].plot(x, np.minimum(1.8 * x, 2.3 * x ** (2 / 3)), "k:", lw=1, label="Lajeunesse et al. 2005: ~1.8 a, ~2.3 a^2/3")
    xb = np.logspace(np.log10(2), np.log10(14), 20)  # Balmforth & Kerswell: exponents only (prefactors by material)
    for b, ls in ((0.65, (0, (1, 3))), (0.9, (0, (5, 3)))):
        ax[0].plot(xb, 3.0 * (xb / 2.0) ** b, color="0.5", ls=ls, lw=1,
                   label=f"Balmforth & Kerswell 2005: slope a^{b:g} ({'narrow' if b < 0.8 else 'wide'})")
    ax[1].plot(x, np.where(x <= 0.7, x, 0.7 ** (2 / 3) * x ** (1 / 3)), "k:", lw=1,
               label="Lajeunesse et al. 2005: a, then ~a^1/3")
    ax[0].set(xscale="log", yscale="log", xlabel="a = H0 / L0 (settled)", ylabel="runout (L_inf - L0) / L0")
    ax[1].set(xscale="log", yscale="log", xlabel="a = H0 / L0 (settled)", ylabel="H_inf / L0")
    for axis in ax:
        axis.legend(fontsize=6)
        axis.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(a.out, dpi=120)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
