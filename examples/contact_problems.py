"""Frictional-contact problems: another code's problem solved with the engine's local
solvers, and the engine's own problem of one step assembled as u = W r + q through the
public stages. The README's "Contact problems" snippet; run it as
`python examples/contact_problems.py`."""

import numpy as np

import grainwarp as gw
from grainwarp import assemble, fclib, stages

p = fclib.load("tests/data/fclib/Rover4396.dat")           # .dat or FCLIB .hdf5, local or global
res = fclib.solve(p, method="gauss_seidel", tol=1e-6, max_iter=2000)   # or "jacobi", "jacobi_scaled"
print(res.error, res.iterations, fclib.error(p, res.r))

b = gw.ModelBuilder(dim=3, mu=0.5)
ball = b.add_shape(gw.shapes.sphere(0.005), density=2500)
b.add_grains(ball, pos=[[0.0, 0.0, 0.005], [0.0, 0.0, 0.015], [0.0, 0.0, 0.025]])   # a tower of three
b.add_plane(normal=(0, 0, 1), point=(0, 0, 0))
sim = gw.Simulation(b.finalize("cpu"), dt=1e-4, solver=gw.SolverSettings(stop="change", tol=1e-7, max_iter=1000))
sim.step(10)
problem = assemble.assemble(sim)                     # the next step's problem: detect, free velocities, prepare
stages.solve(*sim.stage_args)                        # the engine's own sweeps on it (no time advance)
P = sim.contacts.P.numpy()[: problem.n_contacts].astype(np.float64).ravel()
print(f"{problem.n_contacts} contacts, engine impulses solve the assembled problem to {fclib.error(problem, P):.1e}")
