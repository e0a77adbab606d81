"""Charts and tables of a `grainwarp bench` JSON: time per step against grains (with the
linear reference), ns per rod-step and each stage's share of the copy bandwidth.

    grainwarp study bench_plot results/gpu/bench_gpu.json docs/bench_scaling.png [--markdown]
"""

import argparse
import json

import numpy as np

from ..checks import Parser


def main(argv=None):
    p = Parser(prog="grainwarp study bench_plot", description=__doc__,
               formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("src", help="a JSON written by `grainwarp bench --out`")
    p.add_argument("dst", help="the PNG to write")
    p.add_argument("--markdown", action="store_true", help="also print the BENCHMARKS.md tables")
    a = p.parse_args(argv)
    plot(a.src, a.dst)
    if a.markdown:
        print(markdown(a.src))
    return dict(png=a.dst)


def plot(src, dst):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = json.load(open(src))
    rows = [s for s in r["sizes"] if not s["shuffled"]]
    n = np.array([s["n_grains"] for s in rows], float)
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.3))
    for phase, mk in (("settled", "o"), ("collapsing", "s")):
        t = np.array([1.0 / s[phase]["steps_per_second"] for s in rows])
        ax[0].loglog(n, 1e3 * t, mk + "-", label=f"{phase} ({rows[0]['sweeps_per_step']} sweeps/step)")
    t_last = 1e3 / rows[-1]["settled"]["steps_per_second"]
    ax[0].loglog(n, t_last * n / n[-1], "k:", lw=0.8, label="linear through the largest")
    ax[0].set_xlabel("rods (5 spheres each)")
    ax[0].set_ylabel("ms per step")
    ax[0].legend(fontsize=7)
    ax[0].grid(True, which="both", lw=0.3)
    per = np.array([1e9 / (s["settled"]["steps_per_second"] * s["n_grains"]) for s in rows])
    ax[1].semilogx(n, per, "o-")
    ax[1].set_xlabel("rods")
    ax[1].set_ylabel("ns per rod-step (settled)")
    ax[1].grid(True, which="both", lw=0.3)
    stages = [k for k, v in rows[-1]["stages"].items() if v.get("fraction_of_copy") is not None]
    for k in stages:
        ax[2].semilogx(n, [100 * s["stages"][k]["fraction_of_copy"] for s in rows], "o-", ms=3, label=k)
    ax[2].set_xlabel("rods")
    ax[2].set_ylabel("% of measured copy bandwidth (least bytes)")
    ax[2].legend(fontsize=7, ncol=2)
    ax[2].grid(True, which="both", lw=0.3)
    fig.suptitle(f"{r['name']}, copy bandwidth {r['copy_bandwidth'] / 1e9:.0f} GB/s, {r['date']}", fontsize=10)
    fig.tight_layout()
    fig.savefig(dst, dpi=90)
    plt.close(fig)
    print(f"wrote {dst}")


def markdown(src):
    """Tables for BENCHMARKS.md from a bench JSON."""
    r = json.load(open(src))
    bw = r["copy_bandwidth"]
    lines = [f"Card: {r['name']}, copy bandwidth {bw / 1e9:.0f} GB/s (read + write), {r['date']}.", "",
             "| rods | spheres | contacts | arrays GiB | settled steps/s | collapsing steps/s | ns per rod-step | "
             "contact-iterations/s | simulated s per wall s | first step s |", "|---|---|---|---|---|---|---|---|---|---|"]
    for s in r["sizes"]:
        mem = s.get("allocated_bytes", s["device_memory_bytes"])
        tag = " (shuffled)" if s["shuffled"] else ""
        lines.append(f"| {s['n_grains']:,}{tag} | {s['n_spheres']:,} | {s['contacts']:,} | "
                     f"{mem / 2**30 if mem and mem > 0 else float('nan'):.2f} | {s['settled']['steps_per_second']:.1f} | "
                     f"{s['collapsing']['steps_per_second']:.1f} | "
                     f"{1e9 / (s['settled']['steps_per_second'] * s['n_grains']):.0f} | "
                     f"{s['settled']['contact_iterations_per_second']:.3g} | {s['settled']['simulated_per_wall']:.4f} | "
                     f"{s['first_step_seconds']:.2f} |")
    big = [s for s in r["sizes"] if not s["shuffled"]][-1]
    lines += ["", f"Stages at {big['n_grains']:,} rods ({big['contacts']:,} contacts):", "",
              "| stage | us per call | items/s | least bytes (MB) | GB/s | % of copy |", "|---|---|---|---|---|---|"]
    for k, v in big["stages"].items():
        if v.get("bytes"):
            lines.append(f"| {k} | {1e6 * v['seconds']:.1f} | {v['items_per_second']:.3g} | {v['bytes'] / 1e6:.1f} | "
                         f"{v['bytes_per_second'] / 1e9:.0f} | {100 * v['fraction_of_copy']:.1f} |")
        else:
            lines.append(f"| {k} | {1e6 * v['seconds']:.1f} | | | | |")
    if "reproducibility" in r:
        lines.append("")
        for k, v in r["reproducibility"].items():
            lines.append(f"- {k}: reruns bit-identical {v['bit_identical']}, max position difference "
                         f"{v['max_position_difference']:.3g} m, {v['steps_per_second']:.1f} steps/s")
    return "\n".join(lines)
