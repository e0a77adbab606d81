"""Collapse of a column of elongated grains (the main job).

Rods are rained into a channel box of length L0 behind a gate, settle into a column of
height H0, the gate is removed and the grains run out until rest. Writes an HDF5 file
(frames, final state, per-step statistics, parameters) and prints the runout
(L_inf - L0) / L0, the final height H_inf / L0 and the fit of the orientation
distribution P(theta) = (1/2pi)(1 + a cos 2(theta - theta*)) in the x-z plane.

    grainwarp collapse                            # small CPU run (about 2 min)
    grainwarp collapse scene.toml --set grains.aspect=6   # a scene file (grainwarp.scenefile)
    grainwarp collapse --print-defaults           # a complete scene file of the defaults
    grainwarp collapse --dim 2                    # the planar column (2D rods of disks)
    grainwarp collapse --shape sh --spheres 10    # random spherical-harmonic grains
    grainwarp collapse --device cuda:0 --grains 20000

`main(argv)` runs it from Python and returns the results dictionary.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

from . import analysis
from .checks import InputError, Parser, cli_device, cli_int, cli_real
from .io import RunWriter, check_output
from .signals import Interrupts
from .scenes import ColumnSetup, column_collapse
from .mainjob import (REST_QUANTILE, aspect_note, checkpoint_path, close_stopped, column_setup,  # noqa: F401
                      deposit_rest, describe, free_grains, free_masses, lift_step, open_gate, packing_fraction,
                      phase_end, rest_energy, rest_test, resume, save_checkpoint, simulation)


def option_defaults(a) -> dict:
    """The default of each option of the parsed arguments a, by its name."""
    p = parser()
    return {k: p.get_default(k) for k in vars(a)}


def parser() -> Parser:
    """The main job's command line (every option, also the keys of a scene file)."""
    p = Parser(prog="grainwarp collapse", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dim", type=int, default=3, choices=(2, 3), help="3: rods of spheres in a channel; 2: planar rods of disks")
    p.add_argument("--grains", type=cli_int(1, 10**9), default=300, help="number of grains (default 300)")
    p.add_argument("--shape", default="rod", choices=("rod", "spheroid", "sh"),
                   help="rod: spheres in a row; spheroid: ellipsoid-like clump (2D: ellipse); sh: a set of random "
                        "spherical-harmonic grains (3D) fitted with --spheres spheres each, equivalent diameter "
                        "that of the rod")
    p.add_argument("--sh-set", type=cli_int(1, 1000), default=8, help="distinct grains in the sh set (used in turn)")
    p.add_argument("--aspect", type=cli_real(1.0, 100.0), default=3.0, help="rod aspect ratio length/diameter (1: spheres)")
    p.add_argument("--spheres", type=cli_int(1, 200), default=3, help="spheres (2D: disks) per grain")
    p.add_argument("--orientation", choices=("lying", "flow", "across", "standing", "isotropic", "given"), default=None,
                   help="how rods rain: lying (random azimuth; 3D default), along the flow, across it (3D), "
                        "standing, or isotropic (2D default), within 5 degrees; or given: axes in the flow plane "
                        "at angles from P(theta) = (1 + A cos 2(theta - T)) / pi (--orientation-a, --orientation-theta)")
    p.add_argument("--orientation-a", type=cli_real(0.0, 1.0), default=None,
                   help="A of --orientation given's P(theta), in [0, 1] (0: uniform in the plane; default 0)")
    p.add_argument("--orientation-theta", type=cli_real(0.0, 180.0, hi_open=True), default=None,
                   help="T of --orientation given's P(theta): the preferred angle from the flow direction, degrees (default 0)")
    p.add_argument("--diameter", type=cli_real(0.0, lo_open=True), default=0.005, help="rod diameter, m")
    p.add_argument("--size-spread", type=cli_real(0.0, 0.5), default=0.0,
                   help="grain sizes uniform in [1 - w, 1 + w] x --diameter (length too, same aspect; --shape rod or spheroid)")
    p.add_argument("--size-classes", type=cli_int(1, 64), default=8, help="size classes of --size-spread (a template each)")
    p.add_argument("--L0", type=cli_real(0.0, lo_open=True), default=None, help="column length behind the gate, m (default 0.05; 2D: 0.12)")
    p.add_argument("--width", type=cli_real(0.0, lo_open=True), default=0.032,
                   help="channel width, m (narrower than a rod's length with --orientation given: a slab one rod thick, "
                        "the rods' centres on its mid-plane)")
    p.add_argument("--column-aspect", type=cli_real(0.0, 1000.0, lo_open=True), default=None,
                   help="column aspect ratio a = H0 / L0 to aim at: sets --grains from L0, the width and --packing "
                        "(the settled a is measured and reported)")
    p.add_argument("--packing", type=cli_real(0.05, 0.95), default=None,
                   help="packing fraction --column-aspect assumes (default 0.58; 2D: 0.80)")
    p.add_argument("--column-from", default=None, metavar="RUN.h5",
                   help="start from the settled column of an earlier run's file (a finished grainwarp collapse "
                        "output of the same grains and walls: the grain and column options of the run that wrote it): its grains at the "
                        "gate's opening, placed at rest; no rain, no settling, the gate opens at t = 0. One packing "
                        "under other collapse settings (friction, medium, solver; grainwarp/prepared.py)")
    p.add_argument("--floor", choices=("smooth", "glued"), default="smooth",
                   help="smooth: the floor plane; glued: a rough bed of fixed spheres (disks) of --floor-grain "
                        "glued on it (heights measured from its top)")
    p.add_argument("--floor-grain", type=cli_real(0.0, lo_open=True), default=None,
                   help="diameter of the glued floor's spheres, m (default: --diameter)")
    p.add_argument("--floor-length", type=cli_real(0.0, lo_open=True), default=None,
                   help="length of the glued floor from the back wall, m (default: 12 L0); the results say "
                        "whether the front stayed on it")
    p.add_argument("--gate", choices=("instant", "lift"), default="instant",
                   help="instant: the gate plane vanishes; lift: a plate of fixed spheres rises at --gate-speed "
                        "(grains leave under its edge, rub on its face) and stops once it has cleared the column")
    p.add_argument("--rain", choices=("lattice", "random", "packed"), default="lattice",
                   help="how the grains start: lattice, a cell as wide as a grain's longest extent each (long rods "
                        "in 3D rain from many times the column's height); random, the same orientations placed one "
                        "by one at random, none touching, in a box sized for --rain-fraction; packed, already "
                        "packed on a lattice of the grains' own boxes with gaps of 0.02 diameters (rods exactly "
                        "along the flow, across it or standing: --orientation flow, across or standing; spheres; "
                        "no fall, a short settling: for large columns)")
    p.add_argument("--rain-fraction", type=cli_real(0.0, 0.5, lo_open=True), default=0.25,
                   help="--rain random: the solid fraction the rain's box is first sized for (it grows where the "
                        "grains find no room)")
    p.add_argument("--gate-speed", type=cli_real(0.0, lo_open=True), default=None,
                   help="lifting speed of --gate lift, m/s (default 1)")
    p.add_argument("--mu", type=cli_real(0.0, 10.0), default=0.4, help="grain-grain friction")
    p.add_argument("--mu-wall", type=cli_real(0.0, 10.0), default=0.4, help="grain-wall friction: the side walls, the back wall, the gate and a smooth floor (0 lets grains slide on a smooth floor for ever)")
    p.add_argument("--prepare-mu", type=cli_real(0.0, 10.0), default=None,
                   help="grain-grain friction while the column rains and settles, --mu from the gate's opening on "
                        "(default: --mu); low packs the column dense, high packs it loose (docs/immersed.md)")
    p.add_argument("--mu-r", type=cli_real(0.0, 10.0), default=0.0,
                   help="grain-grain rolling resistance (0: none)")
    p.add_argument("--mu-r-wall", type=cli_real(0.0, 10.0), default=None,
                   help="grain-wall rolling resistance (default: --mu-r)")
    p.add_argument("--law", choices=("quasi_inelastic", "restitution"), default="quasi_inelastic",
                   help="normal contact law: quasi_inelastic (max(d, 0)/dt + U_n >= 0: grains come to rest on "
                        "impact) or restitution (U+_n + e U-_n >= 0 for closing contacts, e = --restitution)")
    p.add_argument("--restitution", type=cli_real(0.0, 1.0), default=None,
                   help="normal restitution coefficient e of --law restitution (default 0; the quasi-inelastic law "
                        "takes none)")
    p.add_argument("--dt", type=cli_real(0.0, lo_open=True), default=2e-4, help="time step, s")
    p.add_argument("--alert", type=cli_real(0.0), default=None,
                   help="gap, m, within which a pair of spheres becomes a contact of the step (default 0.1 of the "
                        "smallest sphere radius); no grain may move further in one step ((|v| + |w| R) dt <= alert), "
                        "and a run that breaks the rule says which dt or alert it asks for. A larger alert costs "
                        "contacts and its early contacts may stop fast-turning grains that would pass each other "
                        "(rods of aspect 6 in docs/validation.md); a smaller dt costs steps")
    p.add_argument("--tol", type=cli_real(0.0), default=1e-3,
                   help="solver tolerance: relative impulse change (--stop change) or law residual in g dt (--stop law)")
    p.add_argument("--stop", choices=("change", "law"), default="change",
                   help="stopping test (SolverSettings.stop); the main job keeps the quick change test by default")
    p.add_argument("--method", choices=("jacobi", "nesterov", "gauss_seidel"), default="jacobi", help="SolverSettings.method")
    p.add_argument("--order", choices=("color", "symmetric"), default="color",
                   help="--method gauss_seidel's sweep order (SolverSettings.order; symmetric: the CPU only)")
    p.add_argument("--reference", choices=("gravity", "flow"), default="gravity",
                   help="unit of the law residual (SolverSettings.reference): |g| dt, or |g| dt plus the grains' mean speed")
    p.add_argument("--max-iter", type=cli_int(1, 10**7), default=100, help="Jacobi sweeps per step at most")
    p.add_argument("--relaxation", type=cli_real(0.0, 1.0, lo_open=True), default=1.0, help="Jacobi relaxation in (0, 1]")
    p.add_argument("--no-mass-split", action="store_true", help="plain Jacobi blocks W instead of mass-split ones")
    p.add_argument("--settle-max", type=cli_real(0.0, lo_open=True), default=0.8, help="longest settling time, s")
    p.add_argument("--run-max", type=cli_real(0.0, lo_open=True), default=1.2, help="longest run after the gate opens, s")
    p.add_argument("--rest", type=cli_real(0.0), default=1e-4, help="rest: mean kinetic energy per grain below rest * m g d")
    p.add_argument("--rest-speed", type=cli_real(0.0), default=0.02,
                   help="immersed columns only: at rest also needs the 99th percentile of the grains' speeds below "
                        "this fraction of a mean grain's terminal settling speed in the liquid (a viscous flow creeps "
                        "below the rest energy; 0: the energy test alone)")
    p.add_argument("--frame-every", type=cli_real(0.0, lo_open=True), default=0.02, help="simulated seconds between frames")
    p.add_argument("--settle-only", action="store_true", help="stop once the column has settled (no collapse)")
    p.add_argument("--device", type=cli_device, default="cpu", help="warp device, e.g. cpu or cuda:0")
    p.add_argument("--seed", type=cli_int(0, 2**32 - 1), default=0, help="seed of the rain (grain positions, orientations)")
    p.add_argument("--replicas", type=cli_int(1, 100000), default=1,
                   help="columns of seeds seed, seed + 1, ... stepped together as one ensemble; results per replica "
                        "and their mean, spread and standard error (grainwarp/replicas.py)")
    p.add_argument("--out", default="results/column_collapse.h5", help="HDF5 output file")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--no-network", action="store_true",
                   help="skip the per-frame contact-network measures (reduced on the device, a few numbers per grain "
                        "copied each frame)")
    p.add_argument("--reorder-every", type=cli_int(0), default=0,
                   help="frames between re-sorts of the grains by cell (Simulation.reorder: a long mixed flow "
                        "then reads memory as a freshly built column does; outputs keep the build numbering); 0: never")
    p.add_argument("--checkpoint-every", type=cli_int(0), default=10,
                   help="frames between checkpoints (OUT.ckpt.h5; 0: only when interrupted)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace --out if it exists (a finished run's file is kept otherwise)")
    p.add_argument("--resume", action="store_true",
                   help="go on with the interrupted or killed run at --out from its checkpoint (the same options)")
    p.add_argument("--fluid-density", type=cli_real(0.0), default=0.0,
                   help="immerse the column in a fluid of this density, kg/m^3 (0: dry; 3D only; docs/immersed.md)")
    p.add_argument("--fluid-viscosity", type=cli_real(0.0, lo_open=True), default=1e-3,
                   help="the fluid's dynamic viscosity, Pa s (default water's 1e-3)")
    p.add_argument("--fluid-cell", type=cli_real(2.0, 100.0), default=3.0,
                   help="the fluid's cell width in grain diameters (volume-equivalent; at least 2)")
    p.add_argument("--fluid-length", type=cli_real(0.0, lo_open=True), default=None,
                   help="the fluid box's length along the flow from the back wall, m (default 6 L0): grains must "
                        "stay inside it")
    p.add_argument("--fluid-height", type=cli_real(0.0, lo_open=True), default=None,
                   help="the fluid box's height, m (default 1.25 times the rained column's top)")
    p.add_argument("--fluid-top", choices=("open", "wall"), default="open", help="the fluid box's top: open (p = 0) or a lid")
    p.add_argument("--fluid-drag", choices=("di_felice", "gidaspow", "stokes", "holzer_sommerfeld"),
                   default="di_felice",
                   help="the drag law (Fluid.drag)")
    p.add_argument("--fluid-coupling", choices=("mixture", "set_i"), default="mixture",
                   help="the grains' coupling to the fluid (Fluid.coupling; set_i diverges in packed beds once dt "
                        "passes the grains' drag response time)")
    p.add_argument("--fluid-walls", choices=("on", "off"), default="on",
                   help="on: the scene's walls inside the fluid's box are fluid boundaries too (the gate holds the "
                        "liquid until it opens; Fluid.walls); off: the fluid passes through them")
    p.add_argument("--fluid-every", type=cli_int(1, 1000), default=1,
                   help="grain steps per fluid step (the fluid's time step: this times --dt)")
    p.add_argument("--set", metavar="SECTION.KEY=VALUE", action="append",
                   help="set one key of the scene (after the scene file and the options; repeatable)")
    p.add_argument("--print-defaults", action="store_true", help="print a complete scene file of the defaults and exit")
    return p


def parse(argv=None):
    p = parser()
    argv = expand_scene(p, list(sys.argv[1:] if argv is None else argv))
    a = p.parse_args(argv)
    del a.set, a.print_defaults
    try:
        check_output(a.out)
    except InputError as e:
        p.error(str(e))
    if os.path.exists(a.out) and not (a.overwrite or a.resume):
        p.error(f"argument --out: {a.out!r} exists; give --overwrite to replace it, or another --out")
    if a.frame_every < a.dt:
        p.error(f"argument --frame-every: must be >= --dt = {a.dt:g}, got {a.frame_every:g}")
    if a.L0 is None:
        a.L0 = 0.05 if a.dim == 3 else 0.12
    if a.shape == "sh" and a.dim == 2:
        p.error("--shape sh is 3D only (2D grains from outlines: grainwarp.fitting.from_polygon)")
    if a.dim == 2 and a.orientation == "across":
        p.error("argument --orientation: 'across' needs a channel (3D); 2D takes lying, flow, standing, isotropic, given")
    if a.orientation != "given" and (a.orientation_a is not None or a.orientation_theta is not None):
        p.error("arguments --orientation-a / --orientation-theta: they shape the given P(theta); add --orientation given")
    if a.packing is None:
        a.packing = 0.58 if a.dim == 3 else 0.80
    if a.floor == "smooth" and (a.floor_grain is not None or a.floor_length is not None):
        p.error("arguments --floor-grain / --floor-length: they shape a glued floor; add --floor glued")
    if a.floor == "glued" and a.floor_length is not None and a.floor_length < a.L0:
        p.error(f"argument --floor-length: {a.floor_length:g} m is shorter than the column (L0 = {a.L0:g} m)")
    if a.floor == "glued" and a.dim == 3 and (a.floor_grain or a.diameter) > a.width:
        p.error(f"argument --floor-grain: {a.floor_grain or a.diameter:g} m is wider than the channel ({a.width:g} m)")
    if a.gate_speed is not None and a.gate != "lift":
        p.error(f"argument --gate-speed: {a.gate_speed:g} m/s lifts a gate; add --gate lift")
    if a.gate == "lift" and a.gate_speed is None:
        a.gate_speed = 1.0
    if a.restitution is not None and a.law != "restitution":
        p.error(f"argument --restitution: {a.restitution:g} needs --law restitution (the {a.law} law takes no "
                f"restitution coefficient)")
    if a.law == "restitution" and a.restitution is None:
        a.restitution = 0.0
    if a.order != "color" and a.method != "gauss_seidel":
        p.error(f"argument --order: {a.order} is a Gauss-Seidel sweep order; add --method gauss_seidel")
    if a.order == "symmetric" and a.device.startswith("cuda"):
        p.error(f"argument --order: symmetric sweeps the contacts one after another, the CPU only (--device {a.device})")
    if a.size_spread > 0 and a.shape == "sh":
        p.error(f"argument --size-spread: sizes spread the rod family (--shape rod, spheres with --aspect 1) and "
                f"spheroids (--shape spheroid), got --shape {a.shape} (a set of shapes has its own sizes)")
    if a.fluid_density > 0:
        if a.dim != 3:
            p.error("argument --fluid-density: immersed columns are 3D only (add --dim 3)")
        if a.replicas > 1:
            p.error("argument --fluid-density: immersed columns run one replica at a time (--replicas 1)")
    if a.fluid_density == 0 and a.fluid_every != 1:
        p.error(f"argument --fluid-every: {a.fluid_every} steps a fluid, but the column is dry (--fluid-density 0)")
    if a.prepare_mu is not None and a.replicas > 1:
        p.error("argument --prepare-mu: replicas open their gates one by one and share one friction; run a "
                "prepared column one replica at a time (--replicas 1)")
    if a.column_from is not None:
        for bad, why in ((a.settle_only, "--settle-only"), (a.replicas > 1, f"--replicas {a.replicas}"),
                         (a.prepare_mu is not None, f"--prepare-mu {a.prepare_mu}")):
            if bad:
                p.error(f"argument --column-from: the column comes settled from {a.column_from!r}; {why} shapes a "
                        f"column's own settling (leave it out)")
        from . import prepared

        try:
            prepared.check_finished(a.column_from)
        except InputError as e:
            p.error(str(e))
    if a.column_aspect is not None:
        a.grains = grains_for_aspect(a)
        if a.grains > 10**9:
            p.error(f"argument --column-aspect: {a.column_aspect:g} asks for {a.grains} grains (at most 10^9)")
    check_room(p, a)
    return a


# bytes a run holds per sphere (device arrays of bodies, spheres and contacts, measured: 435,200
# rods of 3 spheres held 2.9 GB on the GPU, BENCHMARKS "ensemble throughput"), with a margin
BYTES_PER_SPHERE = 4000


def check_room(p, a):
    """Refuse, before any work, a column whose grains cannot stand in it (L0, or the
    channel's width in 3D, shorter than one grain on the rain lattice) or whose spheres
    would not fit the device's memory."""
    if a.shape != "sh":  # (a set of fitted shapes is not built just to check its size)
        setup = column_setup(a)
        length, room = setup.grain_length(), setup.lattice_room()
        if a.L0 < room:
            p.error(f"argument --L0: {a.L0:g} m holds no grain of length {length:.4g} m on the rain lattice "
                    f"(at least {room:.4g} m)")
        wroom = setup.width_room()
        if a.dim == 3 and a.width < wroom:
            across = "" if wroom == room else " lying in the flow plane (--orientation given)"
            p.error(f"argument --width: {a.width:g} m holds no grain of length {length:.4g} m{across} on the rain "
                    f"lattice (at least {wroom:.4g} m)")
        if a.rain == "packed":  # its orientations and room, checked on one grain
            from dataclasses import replace

            from .scenes import packed_positions

            try:
                packed_positions(replace(setup, n_grains=1), np.random.default_rng(0))
            except ValueError as e:
                p.error(f"argument --rain: {e}")
    spheres = a.grains * a.spheres * a.replicas
    need = spheres * BYTES_PER_SPHERE
    have = device_memory(a.device)
    if have and need > have:
        p.error(f"argument --grains: {a.grains} grains x {a.spheres} spheres x {a.replicas} replicas need about "
                f"{need / 1e9:.3g} GB; {a.device} has {have / 1e9:.3g} GB")


def device_memory(device: str) -> int:
    """Total memory of the Warp device (the host's RAM for the CPU), bytes; 0 if unknown."""
    try:
        if device.startswith("cuda"):
            import warp as wp

            return int(wp.get_device(device).total_memory)
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 0


def grain_size(a) -> float:
    """Volume (2D: area) of one grain of the run's shape: the mean over the size classes
    (drawn with equal chances); the sh family: its equivalent rod's."""
    from . import shapes, shapes2d

    if a.shape == "sh":
        return float(shapes.rod(a.aspect, a.diameter, n_spheres=3).volume)
    given = None
    if a.shape == "spheroid":
        given = shapes.spheroid(a.aspect, a.diameter, a.spheres) if a.dim == 3 else shapes2d.ellipse_2d(a.aspect, a.diameter, a.spheres)
    shs = ColumnSetup(n_grains=1, aspect_ratio=a.aspect, diameter=a.diameter, n_spheres=a.spheres, dim=a.dim,
                      shape=given, size_spread=a.size_spread, size_classes=a.size_classes).grain_shapes()
    return float(np.mean([x.volume if a.dim == 3 else x.area for x in shs]))


def grains_for_aspect(a) -> int:
    """Grains that fill L0 x width x (a L0) (2D: L0 x a L0) at the packing fraction."""
    box = a.L0 * a.column_aspect * a.L0 * (a.width if a.dim == 3 else 1.0)
    return max(1, int(round(a.packing * box / grain_size(a))))


def expand_scene(p, argv: list) -> list:
    """The command line with a leading scene file (SCENE.toml) and the --set items turned
    into options: scene file, then the other options, then --set (later ones win);
    --print-defaults prints the complete file and exits."""
    from . import scenefile

    if "--print-defaults" in argv:
        print(scenefile.defaults_toml(p))
        sys.exit(0)
    scene, rest, sets = [], [], []
    try:
        if argv and argv[0].endswith(".toml") and not argv[0].startswith("-"):
            scene = scenefile.argv_from(p, scenefile.load(argv[0]), argv[0])
            argv = argv[1:]
        i = 0
        while i < len(argv):
            x = argv[i]
            if x == "--set" or x.startswith("--set="):
                if x == "--set":
                    if i + 1 >= len(argv):
                        raise InputError("--set needs SECTION.KEY=VALUE")
                    i += 1
                    x = argv[i]
                else:
                    x = x[len("--set="):]
                sets += scenefile.argv_from(p, scenefile.parse_set(x), "--set")
            else:
                rest.append(x)
            i += 1
    except InputError as e:
        p.error(str(e))
    return scene + rest + sets


def sphere_world(model, st):
    return model.sphere_world(st["x"], st["q"])


def orientation(grains: dict):
    """P(theta) fit of the free grains' long axes (`free_grains`: fixed grains left out)."""
    return analysis.fit_orientation(analysis.orientation_angles(grains["axes"]))


def plot_summary(path, model, st0, st, a, H0, ext, orient0, orient):
    """Side view of the settled column and of the deposit, and P(theta) with its fit."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = model.sphere_radius.numpy()
    fig, ax = plt.subplots(1, 3, figsize=(14, 3.6), gridspec_kw={"width_ratios": [1, 2.2, 1]})
    for k, (state, title) in enumerate(((st0, "settled column"), (st, "deposit"))):
        sx = sphere_world(model, state)
        up = sx[:, -1]
        free = ~model.sphere_fixed  # the view's extent: the free grains' (a glued floor runs on)
        xmax = max(1.05, (sx[free, 0] + r[free]).max() / a.L0 * 1.05)
        zmax = (up[free] + r[free]).max() / a.L0 * 1.1
        ax[k].set_xlim(0, xmax)
        ax[k].set_ylim(0, zmax)
        ax[k].set_aspect("equal")
        # marker area in points^2 from the sphere radius in data units
        fig.canvas.draw()
        bbox = ax[k].get_window_extent()
        pts_per_unit = min(bbox.width / xmax, bbox.height / zmax) * 72.0 / fig.dpi
        # colour: depth y in 3D; in 2D the grain's starting x, a tracer of the mixing
        colour = sx[:, 1] if model.dim == 3 else model.x0[model.sphere_body.numpy(), 0]
        ax[k].scatter(sx[:, 0] / a.L0, up / a.L0, s=(2 * r / a.L0 * pts_per_unit) ** 2, c=colour,
                      cmap="viridis", lw=0, alpha=0.8)
        ax[k].set_xlabel("x / L0")
        ax[k].set_ylabel(("z" if model.dim == 3 else "y") + " / L0")
        ax[k].set_title(title, fontsize=9)
        ax[k].axvline(1.0, color="0.5", ls=":", lw=0.8)
    ax[1].axvline(ext["front"] / a.L0, color="r", lw=0.8, label=f"front: runout {(ext['front'] - a.L0) / a.L0:.2f}")
    ax[1].axhline(ext["height"] / a.L0, color="b", lw=0.8, label=f"H_inf / L0 = {ext['height'] / a.L0:.2f}")
    ax[1].legend(fontsize=7, loc="upper right")
    th = np.linspace(0, np.pi, 200)
    for state, fit, color, label in ((st0, orient0, "0.5", "settled"), (st, orient, "C0", "final")):
        theta = analysis.orientation_angles(free_grains(model, state)["axes"])
        ax[2].hist(np.degrees(theta), bins=18, range=(0, 180), density=True, histtype="step", color=color)
        # P(theta) on [0, pi): 1/pi (1 + a cos 2(theta - theta*)), per degree
        p = (1 + fit["a"] * np.cos(2 * (th - fit["theta_star"]))) / np.pi * np.pi / 180
        ax[2].plot(np.degrees(th), p, color=color, label=f"{label}: a = {fit['a']:.2f}, "
                   f"theta* = {np.degrees(fit['theta_star']):.0f} deg")
    ax[2].set_xlabel("theta (deg, " + ("x-z" if model.dim == 3 else "x-y") + " plane)")
    ax[2].set_ylabel("P(theta) per degree")
    ax[2].legend(fontsize=7)
    fig.suptitle(f"{int((~model.body_fixed).sum())} {'' if model.dim == 3 else '2D '}{describe(a)}, H0/L0 = {H0 / a.L0:.2f}",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def immerse(builder, a):
    """--fluid-density > 0: the column's fluid, a box from the back wall (x = 0), the floor
    and the channel's sides, --fluid-length long and --fluid-height high, cells
    --fluid-cell grain diameters wide (rounded so that the box holds whole cells)."""
    x = builder.grain_positions
    reach = 0.5 * a.aspect * a.diameter
    d_eq = a.diameter * (1.5 * a.aspect - 0.5) ** (1 / 3) if a.aspect > 1 else a.diameter  # volume-equivalent
    h0 = a.fluid_cell * d_eq
    ny = max(1, int(np.floor(a.width / h0)))
    h = a.width / ny
    if abs(h / h0 - 1.0) > 0.05:  # say so: a user asking for finer cells may get the same grid
        import warnings

        warnings.warn(f"--fluid-cell {a.fluid_cell:g} asks for cells {h0 * 1e3:.3g} mm wide; the channel's width "
                      f"{a.width * 1e3:.3g} mm holds {ny} whole cell{'s' if ny > 1 else ''}, so they are {h * 1e3:.3g} mm "
                      f"({h / d_eq:.3g} grain diameters)", RuntimeWarning, stacklevel=2)
    length = a.fluid_length or 6 * a.L0
    height = a.fluid_height or 1.25 * (float(x[:, 2].max()) + reach)
    nx, nz = max(1, int(np.ceil(length / h))), max(1, int(np.ceil(height / h)))
    sides = {"z_hi": a.fluid_top, "x_hi": "wall"}
    builder.add_fluid(a.fluid_density, a.fluid_viscosity, h, [0.0, 0.0, 0.0], [nx * h, ny * h, nz * h], sides=sides,
                      drag=a.fluid_drag, every=a.fluid_every, coupling=a.fluid_coupling, walls=a.fluid_walls == "on")


def build(a):
    """(simulation, the column's walls: wall ids, and a lifted gate's bodies) of a fresh run."""
    builder, walls = column_collapse(column_setup(a))
    if a.fluid_density > 0:
        immerse(builder, a)
    return simulation(a, builder.finalize(a.device)), walls


def rest_speed(a, model) -> float:
    """The speed (m/s) that 99 % of the free grains of an immersed column must be below for
    it to be at rest: --rest-speed times the terminal settling speed in the liquid of a
    sphere with the free grains' mean volume and density (`fluid.terminal_velocity`, by the
    run's drag law); inf for a dry column or --rest-speed 0 (the energy test alone). A flow
    in a viscous liquid creeps for seconds at speeds whose kinetic energy is far below the
    rest energy m g d: the energy test alone opened the gate on columns still sedimenting
    and stopped collapses whose fronts still moved at 6 mm/s (docs/immersed.md, section
    5.4). A percentile, not the fastest grain: a settled column keeps a few grains (0.2 to
    0.8 %) above the rest speed, some at up to 4 mm/s."""
    if a.fluid_density <= 0 or a.rest_speed <= 0:
        return float("inf")
    from .fluid import terminal_velocity

    free = ~model.body_fixed
    tpl = [model.templates[t] for t in model.body_template[free]]
    vol = float(np.mean([t.mass / t.density for t in tpl]))
    rho_s = float(np.mean([t.density for t in tpl]))
    d = (6.0 * vol / np.pi) ** (1.0 / 3.0)
    return a.rest_speed * terminal_velocity(a.fluid_drag, a.fluid_density, a.fluid_viscosity, d, rho_s)


def free_speeds(sim) -> np.ndarray:
    """The free grains' speeds (m/s, float64; one read of the velocities)."""
    v = sim.state.body_v.numpy()[~sim.model.body_fixed].astype(np.float64)
    return np.sqrt(np.sum(v**2, axis=1))


def grain_speed(sim, limit: float, q: float = REST_QUANTILE) -> float:
    """The q-th percentile of the free grains' speeds (m/s; q = 100: the fastest), read
    only where a rest speed applies (0 else)."""
    if not np.isfinite(limit):
        return 0.0
    sp = free_speeds(sim)
    return float(np.percentile(sp, q)) if len(sp) else 0.0


def advance(sim, run, a, chunk, rest_e, gate, rest_v=float("inf")):
    """One chunk of steps, then the phase's end test: rest (kinetic energy below
    rest_e after 0.1 s, of the grains that touch others where at most 1 % move alone:
    `mainjob.rest_test`; and 99 % of the grains slower than rest_v: `rest_speed`) or the
    phase's time limit. Settling ends by opening the gate (or the run, with
    --settle-only); a lifted gate stops once it has cleared the column.
    gate: the column's walls (`build`; a wall id in checkpoints of older runs)."""
    walls = gate if isinstance(gate, dict) else {"gate": gate}
    sim.step(chunk)
    lift_step(a, sim, walls, run.get("lift"))
    elapsed = sim.time - run["phase_start"]
    t_max = a.settle_max if run["phase"] == "settle" else a.run_max
    rt = rest_test(sim, a.rest, a.diameter, sim.kinetic_energy(), rest_e)  # lone movers left out
    rest, over = phase_end(elapsed, rt["kinetic"], rt["threshold"], t_max, sim.dt, grain_speed(sim, rest_v), rest_v)
    if not over:
        return
    if run["phase"] == "settle":
        if not rest:
            import warnings

            fast = (f", 99 % of the grains below {grain_speed(sim, rest_v):.3g} m/s against {rest_v:.3g} m/s"
                    if np.isfinite(rest_v) else "")
            warnings.warn(f"the column did not come to rest within --settle-max = {a.settle_max:g} s (kinetic energy "
                          f"{sim.kinetic_energy():.3g} J against the rest threshold {rest_e:.3g} J{fast}): the gate "
                          "opens on a column still moving, and its packing fraction and aspect ratio are those of a "
                          "column still settling; raise --settle-max", RuntimeWarning, stacklevel=2)
        run.update(phase="collapse" if not a.settle_only else "done", t_settle=elapsed, phase_start=sim.time,
                   settled_at_rest=bool(rest),
                   settle_steps=sim.steps_done, settled_stats=sim.stats.summary(last=chunk),
                   settled_state=sim.state_in_build_order())
        if not a.settle_only:
            run["lift"] = open_gate(a, sim, walls)
    else:
        run.update(phase="done", t_run=elapsed)


def start_prepared(a, sim, run):
    """--column-from: the settled column of the earlier run placed at rest, the run record
    at the gate's opening (t = 0, no settling steps; the settling's sweeps and residual
    those the earlier run reported), and the gate opened."""
    from . import prepared

    col = prepared.read(a.column_from)
    prepared.check_same(col, sim.build_model)
    prepared.place(sim, col)
    sim.detect()  # the placed column's contacts, which size the buffers at the gate's opening
    run.update(phase="collapse", settled_at_rest=col["settled_at_rest"], settle_steps=0,
               settled_stats=dict(iterations_mean=col["settled_iterations_mean"],
                                  residual_max=col["settled_residual_max"]),
               settled_state=sim.state_in_build_order(), column_from_settle_time=col["settle_time"], settle_wall=0.0)
    run["lift"] = open_gate(a, sim, run["gate"])


def main(argv=None):
    a = parse(argv)
    if a.replicas > 1:
        from . import replicas

        return replicas.run(a, option_defaults(a))
    ckpt = checkpoint_path(a.out)
    if a.resume:
        sim, run = resume(a, ckpt, option_defaults(a))
        gate = run["gate"]
    else:
        sim, gate = build(a)
        run = dict(phase="settle", phase_start=0.0, frames=0, wall=0.0, gate=gate, t_settle=0.0, t_run=0.0)
        if a.column_from is not None:
            start_prepared(a, sim, run)
    model = sim.build_model  # what the output holds: bodies in the build numbering
    m_grain = float(np.mean([model.templates[t].mass for t in model.body_template]))
    rest_e = rest_energy(a.rest, free_masses(model), a.diameter)
    rest_v = rest_speed(a, model)
    chunk = max(1, int(round(a.frame_every / a.dt)))
    params = dict(vars(a))
    params.update(n_spheres_total=model.n_spheres, grain_mass=m_grain, mass_method=model.templates[0].mass_method,
                  n_templates=len(model.templates))

    try:
        from tqdm import tqdm

        bar = tqdm(total=None, unit="step", disable=a.quiet, desc=run["phase"], initial=sim.steps_done)
    except ImportError:  # pragma: no cover
        bar = None

    with Interrupts() as stop, RunWriter(a.out, model, params, resume=run["frames"] if a.resume else None) as out:
        def frame():
            with stop.critical():
                st = sim.state_in_build_order()
                net = None
                if sim.steps_done and not a.no_network:
                    net = analysis.device_network_measures(sim)[0]  # reduced on the device: no contact copy
                fl = sim.scratch.fluid.fields() if sim.scratch.fluid is not None else None
                out.frame(st, sim.steps_done, sim.scratch.wall_remove_at.numpy(), net, fluid=fl)
                run["frames"] = out.frames
                run["frame_step"] = sim.steps_done
                if a.checkpoint_every and out.frames % a.checkpoint_every == 0:
                    save_checkpoint(sim, ckpt, a, run)

        wall0 = time.perf_counter() - run["wall"]
        try:
            if not a.resume:
                frame()
            while run["phase"] != "done":
                stop.check()  # a first SIGINT / SIGTERM stops here, at a frame
                was = run["phase"]
                advance(sim, run, a, chunk, rest_e, gate, rest_v)
                run["wall"] = time.perf_counter() - wall0
                if was == "settle" and run["phase"] != "settle":
                    run["settle_wall"] = run["wall"]
                frame()
                if a.reorder_every and out.frames % a.reorder_every == 0 and run["phase"] != "done":
                    sim.reorder()  # after the frame: its measures read the last step's contacts
                if bar is not None:
                    # one refresh, by update: the phase, count and postfix of the same chunk on one line
                    bar.set_description(run["phase"], refresh=False)
                    bar.set_postfix(t=f"{sim.time:.3f}", contacts=int(sim.stats.contacts[-1]),
                                    iters=int(sim.stats.iterations[-1]), refresh=False)
                    bar.update(chunk)
        except (KeyboardInterrupt, FloatingPointError) as e:
            # stopped (Ctrl-C, SIGTERM) or failed (diverged, grains through each other): the
            # simulation is back at the start of its last batch; keep everything so far
            if bar is not None:
                bar.close()
            failed = isinstance(e, FloatingPointError)
            with stop.critical():  # the checkpoint and the closed output, one piece
                run["wall"] = time.perf_counter() - wall0
                # a checkpoint only of a frame's state: a second signal or a failure may
                # leave the simulation inside a frame's chunk (then the last checkpoint stays)
                at_frame = sim.steps_done == run.get("frame_step", -1)
                if at_frame:
                    save_checkpoint(sim, ckpt, a, run)
                hint = ("go on with --resume and a smaller --dt or a larger --alert" if failed else
                        "go on with the same command and --resume")
                if not at_frame:
                    hint = (hint + " (it starts from the checkpoint of an earlier frame)" if os.path.exists(ckpt) else
                            "no checkpoint was written yet: run the command again without --resume")
                return close_stopped(sim, out, e, stop, hint, phase=run["phase"])
        if bar is not None:
            bar.close()
        wall = time.perf_counter() - wall0
        with stop.critical():
            results, fits, text = summarize(sim, run, a, chunk, rest_e, wall, rest_v)
            out.finish(sim.state_in_build_order(), sim.stats.arrays(), results)
            if os.path.exists(ckpt):
                os.remove(ckpt)
    print(text)
    png = os.path.splitext(a.out)[0] + ".png"
    st0 = run["settled_state"]
    plot_summary(png, model, st0, sim.state_in_build_order(), a, results["H0"], fits["ext"], fits["orient0"], fits["orient"])
    if a.settle_only:
        print(f"wrote {a.out} and {png}")
    else:
        from . import runplots

        print(f"wrote {a.out}, {png} and {runplots.series(a.out, a.L0, run['phase_start'])}")
    print(json.dumps({k: results[k] for k in ("runout", "H_inf_over_L0", "orientation_a_final", "steps_per_second")}))
    return results


def memory_peaks(device) -> dict:
    """{host_peak_mib: this process's peak resident memory, device_pool_peak_mib: the peak
    of Warp's memory pool on a CUDA device (0 on the CPU)}."""
    import resource

    import warp as wp

    dev = wp.get_device(device)
    pool = wp.get_mempool_used_mem_high(dev) / 2**20 if dev.is_cuda and wp.is_mempool_enabled(dev) else 0.0
    return {"host_peak_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, "device_pool_peak_mib": float(pool)}


def summarize(sim, run, a, chunk, rest_e, wall, rest_v=float("inf")):
    """(results dictionary, the deposit's extent and orientation fits, printed summary) of
    a finished run."""
    model = sim.build_model  # the settled state and st below are in its numbering
    st0 = run["settled_state"]
    r = model.sphere_radius.numpy()
    g0 = free_grains(model, st0, r=r)
    H0 = analysis.deposit_extent(g0["x"], g0["r"])["height"]
    orient0, in_plane0 = orientation(g0), analysis.orientation_in_plane(g0["axes"])
    settled_stats = run["settled_stats"]
    st = sim.state_in_build_order()
    g = free_grains(model, st, r=r)
    ext = analysis.deposit_extent(g["x"], g["r"])
    surface = analysis.surface_angle(g["x"], g["r"], front=ext["front"])
    orient, in_plane = orientation(g), analysis.orientation_in_plane(g["axes"])
    stats = sim.stats.arrays()
    contact_iters = float(np.sum(stats["contacts"].astype(np.float64) * stats["iterations"]))
    sp = free_speeds(sim)  # the final state, one read
    p99, fastest = (float(x) for x in np.percentile(sp, [REST_QUANTILE, 100.0])) if len(sp) else (0.0, 0.0)
    rt = rest_test(sim, a.rest, a.diameter, sim.kinetic_energy(), rest_e)
    dep = deposit_rest(model, st, g, ext["front"], a.rest, a.diameter, rest_v, beyond=ext["beyond"],
                       alone=sim.body_id[rt["moving"]] if rt["left_out"] else None)  # build numbering
    results = {
        "H0": H0,
        "L0": a.L0,
        "column_aspect_H0_over_L0": H0 / a.L0,
        "packing_fraction": packing_fraction(a, model, H0),
        "L_inf": ext["front"],
        "L_inf_max": ext["front_max"],
        # a wide channel's front: the median of its strips' (`analysis.deposit_extent`), their number and spread
        "front_strips": int(len(ext["front_strips"])),
        "L_inf_strip_iqr": ext["front_iqr"],
        "detached_spheres": ext["detached"],
        "H_inf": ext["height"],
        "runout": (ext["front"] - a.L0) / a.L0,
        "H_inf_over_L0": ext["height"] / a.L0,
        "surface_angle_final": surface["angle"],  # degrees: the deposit's free surface, 20 to 80 % of its length
        "surface_angle_final_stderr": surface["angle_stderr"],
        "orientation_a_initial": orient0["a"],
        "orientation_theta_star_initial": orient0["theta_star"],
        "orientation_a_final": orient["a"],
        "orientation_theta_star_final": orient["theta_star"],
        "orientation_n": orient["n"],
        # the same fit from the flow plane's block of <u u> (analysis.orientation_in_plane: rods across the
        # channel weigh nothing), and the axes' share out of that plane (3D; 0 in 2D)
        "orientation_a_in_plane_initial": in_plane0["a"],
        "orientation_a_in_plane_final": in_plane["a"],
        "orientation_theta_star_in_plane_final": in_plane["theta_star"],
        "axes_out_of_plane_initial": in_plane0["out_of_plane"],
        "axes_out_of_plane_final": in_plane["out_of_plane"],
        "settle_time": run["t_settle"],
        "settled_at_rest": run.get("settled_at_rest"),  # False: settling stopped at --settle-max (None: not recorded)
        "run_time": run["t_run"],
        "steps": sim.steps_done,
        "settle_steps": run["settle_steps"],
        "wall_seconds": wall,
        "steps_per_second": sim.steps_done / wall,
        "contact_iterations_per_second": contact_iters / wall,
        "settled_iterations_mean": settled_stats["iterations_mean"],
        "settled_residual_max": settled_stats["residual_max"],
        "at_rest": bool(rt["kinetic"] < rt["threshold"] and p99 < rest_v),
        # grains moving alone (touching no other grain: rolling on the floor, say) at the end, left out
        # of the rest test where at most 1 % of the grains (`mainjob.rest_test`); their fastest speed
        "lone_moving_grains": rt["lone_moving"],
        "lone_moving_left_out": rt["left_out"],
        "lone_fastest_speed": rt["lone_fastest"],
        # the rest test of the connected deposit alone (`mainjob.deposit_rest`): True where only
        # grains that rolled away from it still move
        "deposit_at_rest": dep["at_rest"],
        "detached_grains": dep["detached"],
        "rest_speed": float(rest_v) if np.isfinite(rest_v) else 0.0,  # m/s: the immersed rest test's speed (0: no speed test)
        "grain_speed_p99_final": p99,  # m/s: 99 % of the free grains are slower
        "max_grain_speed_final": fastest,
        "n_grains": int((~model.body_fixed).sum()),  # the free grains (a glued floor's not counted)
        "n_spheres_total": model.n_spheres,
        "simulated_seconds": run["t_settle"] + run["t_run"],
        # the phase after the gate opens on its own: its steps at the cap and its wall
        # time per simulated second (frames and their measures included)
        "collapse_steps": int(len(stats["unconverged"]) - run["settle_steps"]),
        "collapse_unconverged_fraction": float(np.mean(stats["unconverged"][run["settle_steps"]:]))
        if len(stats["unconverged"]) > run["settle_steps"] else 0.0,
        "collapse_iterations_mean": float(np.mean(stats["iterations"][run["settle_steps"]:]))
        if len(stats["iterations"]) > run["settle_steps"] else 0.0,
        "collapse_wall_per_simulated_second": (wall - run.get("settle_wall", wall)) / run["t_run"]
        if run["t_run"] > 0 else 0.0,
        # peak memory of this process (a resumed run: of its last chunk): resident on the host, and
        # Warp's memory pool on a CUDA device (0 on the CPU), MiB
        **memory_peaks(sim.model.device),
        "status": "complete",
        "floor": a.floor,
        "front_on_glued_floor": bool(a.floor == "glued" and ext["front"] <= (a.floor_length or 12.0 * a.L0)),
    }
    note = aspect_note(a, H0, results["packing_fraction"])
    if note:
        import warnings

        warnings.warn(note, RuntimeWarning, stacklevel=2)
    if "column_from_settle_time" in run:  # --column-from: the earlier run's settling
        results["column_from_settle_time"] = run["column_from_settle_time"]
    summ = sim.stats.summary()
    for k, v in summ.items():
        results[f"stats_{k}"] = v
    part = "spheres" if a.dim == 3 else "disks"
    law = stats["law_residual"]
    plane = "x-z" if a.dim == 3 else "x-y"
    text = "\n".join([
        f"{a.dim}D column: {results['n_grains']} {describe(a)} ({a.spheres} {part} each), L0 = {a.L0:g} m, "
        f"H0 = {H0:.4g} m (H0/L0 = {H0 / a.L0:.3f}, packing fraction {results['packing_fraction']:.3f}) on "
        f"{model.device}, mu = {a.mu:g}, mu_r = {a.mu_r:g}",
        f"runout (L_inf - L0)/L0 = {results['runout']:.3f}   H_inf/L0 = {results['H_inf_over_L0']:.3f}   "
        f"(farthest grain at (x - L0)/L0 = {(ext['front_max'] - a.L0) / a.L0:.3f}, {ext['detached']} spheres detached); "
        f"deposit surface at {surface['angle']:.1f} +- {surface['angle_stderr']:.1f} deg",
        f"orientation P(theta) fit ({plane} plane): settled a = {orient0['a']:.3f}, theta* = "
        f"{np.degrees(orient0['theta_star']):.1f} deg; final a = {orient['a']:.3f}, theta* = "
        f"{np.degrees(orient['theta_star']):.1f} deg (n = {orient['n']}, stderr of a ~ {orient['a_stderr']:.2f})"
        + (f"; from the plane's block of <u u> (rods across the channel weigh nothing): settled a = "
           f"{in_plane0['a']:.3f}, final a = {in_plane['a']:.3f}; the axes' share out of the plane <u_y^2> "
           f"{in_plane0['out_of_plane']:.2f} -> {in_plane['out_of_plane']:.2f}" if a.dim == 3 and a.aspect > 1 else ""),
        (f"settled column read from {a.column_from} (settled there in {run['column_from_settle_time']:.3g} s): "
         if a.column_from else "settled column: ") +
        f"{settled_stats['iterations_mean']:.1f} {a.method} sweeps/step, residual <= "
        f"{settled_stats['residual_max']:.2e}"
        + ("" if results.get("settled_at_rest") is not False else
           f"; NOT at rest when the gate opened (--settle-max {a.settle_max:g} s reached)"),
        f"collapse: {results['collapse_steps']} steps, {100 * results['collapse_unconverged_fraction']:.1f} % at the "
        f"cap, {results['collapse_iterations_mean']:.1f} sweeps/step, "
        f"{results['collapse_wall_per_simulated_second']:.1f} s of wall time per simulated second",
        f"steps ending at the {a.max_iter}-sweep cap without meeting tol: {summ['unconverged_steps']} of "
        f"{summ['steps']}; contact-law residual of the steps' results: median {np.median(law):.2e}, "
        f"max {law.max():.2e} (units of " + ("g dt)" if a.reference == "gravity" else "each step's v_ref = g dt + the "
        f"grains' mean speed, {np.mean(stats['v_ref']) / (9.81 * a.dt):.3g} g dt on average)")
        + (f"; deepest overlap {summ['max_overlap'] / (2 * model.r_min):.1%} of the smallest sphere diameter, "
           f"beyond 1 % in {summ['overlap_steps']} steps" if summ.get("overlap_steps") else ""),
        f"{sim.steps_done} steps in {wall:.1f} s: {results['steps_per_second']:.1f} steps/s, "
        f"{results['contact_iterations_per_second']:.3g} contact-iterations/s; peak memory {results['host_peak_mib']:.0f} "
        f"MiB on the host" + (f", {results['device_pool_peak_mib']:.0f} MiB of the device's pool"
                              if results["device_pool_peak_mib"] else "") + f"; at rest: {results['at_rest']}"
        + ("" if results["at_rest"] or not dep["at_rest"] else
           f" (the connected deposit is: only {dep['detached']} grains detached from it still move)")
        + (f"; {rt['lone_moving']} grains moving alone (touching no other grain, fastest {rt['lone_fastest']:.3g} m/s)"
           + (" left out of the rest test" if rt["left_out"] else "") if rt["lone_moving"] else ""),
        *([f"glued floor: {int(model.body_fixed.sum())} fixed grains of {a.floor_grain or a.diameter:g} m, heights "
           f"from its top, counted as walls in the network measures; the front "
           f"{'stayed on' if results['front_on_glued_floor'] else 'ran past'} it"] if a.floor == "glued" else []),
        "local-solver paths: " + str({k[5:]: v for k, v in summ.items() if k.startswith("path_")})
        + f" ill-posed: {summ['ill_posed_total']}",
        *([note] if note else []),
    ])
    return results, dict(ext=ext, orient0=orient0, orient=orient), text
