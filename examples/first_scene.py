"""A first 3D scene: rods on a floor behind a gate, a solid step, 200 steps.
The README's "Using it" snippet; run it as `python examples/first_scene.py`."""

import grainwarp as gw

b = gw.ModelBuilder(dim=3, mu=0.5)                           # grain-grain friction
rod = b.add_shape(gw.shapes.rod(aspect_ratio=3, diameter=0.005, n_spheres=3), density=2500)
b.add_grain(rod, pos=(0.01, 0.0, 0.003), quat=(0, 0, 0, 1))    # or add_grains(rod, pos_array, quat_array)
b.add_grain(rod, pos=(0.01, 0.0, 0.009), quat=(0, 0, 0, 1))
b.add_plane(normal=(0, 0, 1), point=(0, 0, 0), mu=0.4)         # floor
gate = b.add_plane(normal=(-1, 0, 0), point=(0.05, 0, 0), mu=0.4, remove_at=0.5)
b.add_box(lo=(0.1, -1, 0), hi=(0.12, 1, 0.02), mu=0.4)         # a solid step
model = b.finalize("cpu")                                      # or "cuda:0"

sim = gw.Simulation(model, dt=2e-4, gravity=(0, 0, -9.81),
                    solver=gw.SolverSettings(tol=1e-3, max_iter=200))  # the defaults: law residual <= 1e-3 g dt
sim.step(200)
state = sim.state.numpy()        # x (centres of mass), q (xyzw), v, w (world angular velocity), time
print(sim.stats.summary())       # iterations, residual, contacts, local-solver paths, ill-posed count
contacts = sim.contact_arrays()  # the contact network of the last step
print(f"t = {state['time']:.3f} s, {len(contacts['gap'])} contacts, top rod at z = {state['x'][1, 2]:.5f} m")
