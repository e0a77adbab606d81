"""The energies summed on the device (`grainwarp.energy`) against a float64 NumPy
reference, per scene of an ensemble bit for bit against the scene alone, and across a
re-sort of the bodies."""

import numpy as np
import pytest

from conftest import DIMS, requires_cuda, rod

import grainwarp as gw
from grainwarp.model import quat_rotate_np


def scene(dim, seed, n=300):
    """n rods of 3 spheres on a loose lattice (more than one chunk of 256 bodies), with
    random velocities, spins and orientations, and one fixed rod."""
    rng = np.random.default_rng(seed)
    b = gw.ModelBuilder(dim=dim, mu=0.4)
    t = b.add_shape(rod(dim, 3.0, 0.004, 3), 2500.0)
    side = int(np.ceil(n ** (1.0 / (dim - 1))))
    for i in range(n):
        p = np.zeros(dim)
        p[0] = 0.02 * (i % side)
        p[dim - 1] = 0.02 * (i // side) + 0.01 + 0.001 * seed
        if dim == 3:
            p[1] = 0.02 * ((i // side) % 3)
            q = rng.normal(size=4)
            b.add_grain(t, p, quat=q / np.linalg.norm(q), vel=rng.normal(size=3), omega=None if i == 7 else rng.normal(size=3) * 20,
                        fixed=(i == 7))
        else:
            b.add_grain(t, p, angle=float(rng.uniform(-3, 3)), vel=rng.normal(size=2), omega=None if i == 7 else float(rng.normal() * 20),
                        fixed=(i == 7))
    return b


def reference(model, st, g):
    """float64 from the float32 state: kinetic (translation + rotation in the body frame) and
    gravitational energy, summed with math.fsum (exact rounding of the sum); g as the
    step applies it, rounded to float32."""
    import math

    m = model.body_mass_host
    v = st["v"].astype(np.float64)
    inertia = model.body_inertia.numpy().astype(np.float64)
    if model.dim == 3:
        wb = quat_rotate_np(st["q"].astype(np.float64) * np.array([-1, -1, -1, 1.0]), st["w"].astype(np.float64))
        rot = np.sum(inertia * wb**2, axis=1)
    else:
        rot = inertia * st["w"].astype(np.float64) ** 2
    kinetic = math.fsum(0.5 * m * np.sum(v**2, axis=1)) + math.fsum(0.5 * rot)
    potential = -math.fsum(m * (st["x"].astype(np.float64) @ np.asarray(g, np.float32).astype(np.float64)))
    return kinetic, potential


@DIMS
def test_device_energies_match_a_float64_reference(dim):
    model = scene(dim, 0).finalize("cpu")
    sim = gw.Simulation(model, dt=1e-4)
    g = (0.0, 0.0, -9.81) if dim == 3 else (0.0, -9.81)
    ke, pe = reference(model, sim.state.numpy(), g)
    assert ke > 0.01 and abs(pe) > 0.01
    assert sim.kinetic_energy() == pytest.approx(ke, rel=1e-12)
    assert sim.energy() == pytest.approx(ke + pe, rel=1e-12)
    sim.step(3)  # and after steps, whose float32 quaternions are unit to 1e-7 only: Warp's
    # rotation and the reference's unit-quaternion formula then part at about 1e-11
    ke, pe = reference(model, sim.state.numpy(), g)
    assert sim.kinetic_energy() == pytest.approx(ke, rel=1e-9) and sim.energy() == pytest.approx(ke + pe, rel=1e-9)


@requires_cuda
@DIMS
def test_cuda_energies_match_the_float64_reference_and_repeat(dim):
    model = scene(dim, 2).finalize("cuda:0")
    sim = gw.Simulation(model, dt=1e-4)
    sim.step(3)
    g = (0.0, 0.0, -9.81) if dim == 3 else (0.0, -9.81)
    ke, pe = reference(model, sim.state.numpy(), g)
    assert sim.kinetic_energy() == pytest.approx(ke, rel=1e-9) and sim.energy() == pytest.approx(ke + pe, rel=1e-9)
    assert sim.energy() == sim.energy()  # no atomics: the same bits every time


@DIMS
def test_a_scenes_energy_is_the_scene_alones_bit_for_bit(dim):
    alone = [gw.Simulation(scene(dim, s, n=260 + 50 * s).finalize("cpu"), dt=1e-4) for s in range(3)]
    ens = gw.Simulation(gw.ModelBuilder.combine([scene(dim, s, n=260 + 50 * s) for s in range(3)]).finalize("cpu"),
                        dt=1e-4)
    ke = ens.scene_kinetic_energies()
    assert [float(k) for k in ke] == [a.kinetic_energy() for a in alone]
    assert len(set(ke)) == 3


def test_energies_survive_a_re_sort_of_the_bodies():
    model = scene(3, 1).finalize("cpu")
    sim = gw.Simulation(model, dt=1e-4)
    sim.step(2)
    ke, e = sim.kinetic_energy(), sim.energy()
    sim.reorder()
    assert sim.model is not model
    assert sim.kinetic_energy() == pytest.approx(ke, rel=1e-12) and sim.energy() == pytest.approx(e, rel=1e-12)
