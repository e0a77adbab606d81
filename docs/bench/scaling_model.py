"""The several-GPU cost model of docs/scaling.md, from measured inputs: the one-GPU stage
times of `grainwarp bench` (a JSON, the size nearest --rods), the halos of a slab
decomposition (`docs/bench/halo_cpu.py` or `grainwarp study million --halo-slabs`
JSON), and optionally the exchange costs of `docs/gpu/exchange_cost.py`. Prints the
predicted efficiency on 2, 4 and 8 GPUs for a range of link latencies and writes a chart.

    python docs/bench/scaling_model.py --bench docs/gpu/bench_h100_run2.json \\
        --halos docs/bench/halo_cpu.json --rods 1000000 --png docs/scaling_model.png
"""

import argparse
import json

import numpy as np

from grainwarp.decomposition import predicted_efficiency

NVLINK_H100 = 450e9  # B/s per direction, H100 SXM (NVLink 4, 18 links): the vendor's figure, not measured here


def inputs(bench_path, halos_path, rods, exchange_path=None):
    b = json.load(open(bench_path))
    size = min((s for s in b["sizes"] if not s["shuffled"]), key=lambda s: abs(s["n_grains"] - rods))
    st = size["stages"]
    t_iter = st["iteration_gather"]["seconds"]
    sweeps = size["sweeps_per_step"]
    t_step = 1.0 / size["settled"]["steps_per_second"]
    h = json.load(open(halos_path))
    if "sizes" in h:  # halo_cpu.py
        row = min(h["sizes"], key=lambda r: abs(r["rods"] - rods))
        slabs = {s["n_slabs"]: s for s in row["slabs"]}
    else:  # study million: the chunk with the largest halos
        slabs = {}
        for c in h["chunks"]:
            for s in c.get("halos", []):
                if s["n_slabs"] not in slabs or s["halo_max"] > slabs[s["n_slabs"]]["halo_max"]:
                    slabs[s["n_slabs"]] = s
    pack = None
    if exchange_path:
        e = json.load(open(exchange_path))
        big = max(e["pack"], key=lambda r: r["halo"])
        pack = big["bytes"] / max(big["pack_seconds"], big["unpack_seconds"])
    return dict(card=b.get("name"), date=b.get("date"), rods=size["n_grains"], t_iteration=t_iter, sweeps=sweeps,
                t_step=t_step, t_rest=t_step - sweeps * t_iter, slabs=slabs,
                pack_bandwidth=pack if pack else 0.5 * b["copy_bandwidth"], pack_measured=bool(pack))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--bench", required=True)
    p.add_argument("--halos", required=True)
    p.add_argument("--exchange", default=None)
    p.add_argument("--rods", type=float, default=1e6)
    p.add_argument("--latencies", default="5e-6,10e-6,20e-6,50e-6")
    p.add_argument("--gpus", default="2,4,8", help="GPU counts of one host")
    p.add_argument("--png", default=None)
    p.add_argument("--json", default=None)
    a = p.parse_args()
    x = inputs(a.bench, a.halos, a.rods, a.exchange)
    lat = [float(t) for t in a.latencies.split(",")]
    print(f"inputs: {x['card']} {x['date']}, {x['rods']} rods: step {x['t_step'] * 1e3:.1f} ms = {x['sweeps']} x "
          f"{x['t_iteration'] * 1e6:.0f} us (sweep + gather) + {x['t_rest'] * 1e3:.1f} ms; pack/unpack "
          f"{x['pack_bandwidth'] / 1e9:.0f} GB/s ({'measured' if x['pack_measured'] else 'half the copy bandwidth, assumed'})")
    rows = []
    gpus = [int(t) for t in a.gpus.split(",")]
    for P in sorted(k for k in x["slabs"] if k > 1 and k in gpus):
        s = x["slabs"][P]
        for L in lat:
            r = predicted_efficiency(P, x["t_iteration"], x["t_rest"], x["sweeps"], s["contacts_held_max_fraction"],
                                     s["bytes_per_sweep_max"], NVLINK_H100, L, x["pack_bandwidth"])
            r.update(latency=L, halo=s["halo_max"], halo_bytes=s["bytes_per_sweep_max"],
                     held=s["contacts_held_max_fraction"])
            rows.append(r)
            print(f"{P} GPUs, latency {L * 1e6:4.0f} us: halo {s['halo_max']} grains ({s['bytes_per_sweep_max'] / 1e6:.2f} MB "
                  f"per sweep), largest domain {s['contacts_held_max_fraction']:.4f} of the contacts: step "
                  f"{r['step_seconds'] * 1e3:.2f} ms (exchange {r['exchange_seconds'] * 1e3:.2f} ms), efficiency "
                  f"{r['efficiency']:.2f}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(dict(inputs={k: v for k, v in x.items() if k != "slabs"}, slabs=x["slabs"], rows=rows), f, indent=1)
    if a.png:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5.5, 3.6))
        for L in lat:
            pts = [(r["n_gpus"], r["efficiency"]) for r in rows if r["latency"] == L]
            ax.plot([1] + [p[0] for p in pts], [1.0] + [p[1] for p in pts], "o-", label=f"latency {L * 1e6:.0f} us")
        ax.set_xlabel("GPUs (slabs along x)")
        ax.set_ylabel("predicted parallel efficiency")
        ax.set_ylim(0, 1.05)
        ax.set_xticks([1] + gpus)
        ax.set_title(f"{x['rods']:.0e} rods, inputs {x['card']} ({x['date']})", fontsize=9)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(a.png, dpi=110)
        plt.close(fig)


if __name__ == "__main__":
    main()
