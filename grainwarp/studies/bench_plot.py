"""Charts and tables of `grainwarp bench` JSONs: time per step against grains (with the
linear reference), ns per rod-step (whole steps, and the step summed from its stages:
the stages once each plus sweeps x one iteration, which no host work between batches
enters) and each stage's share of the copy bandwidth. JSONs of one card and date are drawn as
one series (one bench call a size is how the large sizes are run); each series has its colour.

    grainwarp study bench_plot results/gpu/bench_gpu.json [more.json ...] docs/bench_scaling.png [--markdown]
"""

import argparse
import json

import numpy as np

from ..checks import Parser


def main(argv=None):
    p = Parser(prog="grainwarp study bench_plot", description=__doc__,
               formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("paths", nargs="+", metavar="SRC... DST",
                   help="JSONs written by `grainwarp bench --out`, then the PNG to write")
    p.add_argument("--markdown", action="store_true", help="also print the BENCHMARKS.md tables")
    a = p.parse_args(argv)
    if len(a.paths) < 2:
        p.error(f"give at least one bench JSON and the PNG to write, got {len(a.paths)} path")
    srcs, dst = a.paths[:-1], a.paths[-1]
    plot(srcs, dst)
    if a.markdown:
        for src in srcs:
            print(markdown(src))
    return dict(png=dst)


def stage_step_seconds(size: dict) -> float:
    """A step summed from the bench's stages (`bench.step_from_stages`): what the step
    costs on the device without the host's work between batches."""
    from ..bench import step_from_stages

    return step_from_stages(size["stages"], size["sweeps_per_step"])


def series(srcs):
    """The JSONs grouped by (date, card), in the order first seen: [(date, card, copy bandwidths,
    rows sorted by rods)]. A size given twice in a group keeps its later run; shuffled runs
    are left out."""
    groups = {}
    for src in srcs:
        r = json.load(open(src))
        g = groups.setdefault((r["date"], r["name"]), dict(bw=[], rows={}))
        g["bw"].append(r["copy_bandwidth"])
        for s in r["sizes"]:
            if not s["shuffled"]:
                g["rows"][s["n_grains"]] = s
    return [(date, name, g["bw"], [g["rows"][k] for k in sorted(g["rows"])]) for (date, name), g in groups.items()]


def plot(srcs, dst):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if isinstance(srcs, str):
        srcs = [srcs]
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.3))
    titles = []
    for i, (date, name, bws, rows) in enumerate(series(srcs)):
        n = np.array([s["n_grains"] for s in rows], float)
        c, tag = f"C{i}", f"{date} {name.split()[1] if len(name.split()) > 1 else name}"
        for phase, mk in (("settled", "o"), ("collapsing", "s")):
            t = np.array([1.0 / s[phase]["steps_per_second"] for s in rows])
            ax[0].loglog(n, 1e3 * t, mk + "-", color=c, label=f"{tag} {phase} ({rows[0]['sweeps_per_step']} sweeps/step)")
        t_st = np.array([stage_step_seconds(s) for s in rows])
        ax[0].loglog(n, 1e3 * t_st, "^--", color=c, label=f"{tag} from the stages")
        ax[1].loglog(n, [1e9 / (s["settled"]["steps_per_second"] * s["n_grains"]) for s in rows], "o-", color=c,
                     label=f"{tag} whole steps (settled)")
        ax[1].loglog(n, 1e9 * t_st / n, "^--", color=c, label=f"{tag} from the stages")
        stages = [k for k, v in rows[-1]["stages"].items() if v.get("fraction_of_copy") is not None]
        for j, k in enumerate(stages):
            ax[2].semilogx(n, [100 * s["stages"][k]["fraction_of_copy"] for s in rows], ("o-", "^:", "s--")[i % 3],
                           ms=3, color=f"C{j}", label=k if i == 0 else None)
        bw = f"{min(bws) / 1e9:.0f}" if round(min(bws) / 1e9) == round(max(bws) / 1e9) else \
            f"{min(bws) / 1e9:.0f}-{max(bws) / 1e9:.0f}"
        titles.append(f"{date}: {name}, copy {bw} GB/s ({('o-', '^:', 's--')[i % 3]} in the right panel)")
    big = max(max(s["n_grains"] for s in json.load(open(src))["sizes"]) for src in srcs)
    lo, hi = ax[0].get_xlim()
    x = np.array([lo, hi])
    ref = min(stage_step_seconds(s) / s["n_grains"] for src in srcs for s in json.load(open(src))["sizes"]
              if s["n_grains"] == big and not s["shuffled"])
    ax[0].loglog(x, 1e3 * ref * x, "k:", lw=0.8, label="linear through the largest (stages)")
    ax[0].set_xlabel("rods (5 spheres each)")
    ax[0].set_ylabel("ms per step")
    ax[0].legend(fontsize=6)
    ax[0].grid(True, which="both", lw=0.3)
    ax[1].set_xlabel("rods")
    ax[1].set_ylabel("ns per rod-step")
    ax[1].legend(fontsize=6)
    ax[1].grid(True, which="both", lw=0.3)
    ax[2].set_xlabel("rods")
    ax[2].set_ylabel("% of measured copy bandwidth (least bytes)")
    ax[2].legend(fontsize=7, ncol=2)
    ax[2].grid(True, which="both", lw=0.3)
    fig.suptitle(" | ".join(titles), fontsize=9)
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
