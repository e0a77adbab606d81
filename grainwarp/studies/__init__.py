"""Studies: the measurements behind BENCHMARKS.md and docs/, one module each.

    grainwarp study --help          # the list
    grainwarp study NAME [options]  # run one (NAME --help: its options)

Each module has `main(argv=None)`, which parses its options, runs, prints its tables and
returns its figures as a dictionary; tests/test_studies.py runs every one at a small size.
"""

from __future__ import annotations

import importlib

# name -> what it measures (the module grainwarp.studies.NAME holds it)
STUDIES = {
    "bench_compare": "two `grainwarp bench` JSONs side by side: per-stage and whole-step ratios",
    "bench_plot": "charts and BENCHMARKS.md tables of a `grainwarp bench` JSON",
    "column_solvers": "global solvers (Jacobi variants, Gauss-Seidel) on a settled column's assembled problem",
    "dim_compare": "a 2D column collapse against a one-grain-thick 3D slab of the same rods",
    "ensemble": "n column collapses of other seeds in one model: runout and H_inf/L0 with their spread, throughput",
    "ensemble_throughput": "grain-steps per second of n replicas in one model against one column alone",
    "failure_cases": "each solver method over restitution, mass ratio, tower height and Painleve-prone contacts",
    "failure_map": "each solver method over time step and friction: converged, unconverged, overlap, energy, diverged",
    "fclib_bench": "Gauss-Seidel and Jacobi variants on the fclib problems of other codes",
    "grid_cells": "hash-grid cell width against detection time, 2D and 3D",
    "jacobi_variants": "plain relaxed Jacobi against mass-split Jacobi while a column settles",
    "local_solvers": "local-solver paths, Newton iterations and worst error against float64 enumeration",
    "migflow_compare": "grainwarp against MigFlow's Gauss-Seidel NSCD on towers and a lattice column (needs migflow)",
    "million": "a million rods collapsing on one GPU: time per step, memory, front",
    "profile_stages": "share of a CPU step spent in each kernel",
    "rotation": "a free asymmetric clump: angular momentum, energy and its intermediate-axis flip against float64",
    "shape_cost": "cost per grain-step of columns of shaped grains against spheres",
    "shape_fit": "shape error against sphere count: families, mesh and polygon fits, SH sets",
    "soak": "a settled pile for 10^5 steps: energy, overlaps, drift through walls, host and device memory",
    "speed_accuracy": "solver settings: wall time per step against the FCLIB error of the steps' own problems",
    "sweeps_to_error": "sweeps and time each engine method needs to bring a step's FCLIB error to 1e-4 and 1e-6",
    "towers": "towers of touching spheres against k m g dt: impulse error and sweeps per stopping setting",
    "union_accuracy": "accuracy and speed of the union-of-spheres mass properties",
}


def load(name: str):
    """The study module NAME (a ValueError naming the valid ones otherwise)."""
    if name not in STUDIES:
        raise ValueError(f"no study {name!r}; the studies are: {', '.join(STUDIES)}")
    return importlib.import_module(f"{__name__}.{name}")


def run(name: str, argv=None):
    """Run study NAME with command-line options argv; returns its figures."""
    return load(name).main(list(argv or []))


def listing() -> str:
    w = max(map(len, STUDIES))
    return "\n".join(f"  {k:{w}s}  {v}" for k, v in STUDIES.items())
