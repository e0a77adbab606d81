"""A 2D scene: planar rods and a disk cluster on a line. The README's "Two dimensions"
snippet; run it as `python examples/planar_scene.py`."""

import grainwarp as gw
from grainwarp import shapes2d

b = gw.ModelBuilder(dim=2, mu=0.4)
rod = b.add_shape(shapes2d.rod_2d(aspect_ratio=3, diameter=0.005, n_disks=3), density=2500)  # kg/m^2
blob = b.add_shape(shapes2d.disk_cluster([[0, 0], [0.004, 0.001]], [0.003, 0.002]), density=2500)
b.add_grains(rod, pos=[[0.01, 0.004], [0.03, 0.004]], angle=[0.0, 0.3])   # pos (n, 2), angle (n,) rad; vel (n, 2), omega (n,)
b.add_grain(blob, pos=(0.02, 0.02))
b.add_line(normal=(0, 1), point=(0, 0), mu=0.4)         # floor; add_box(lo, hi) takes 2-vectors
gate = b.add_line(normal=(-1, 0), point=(0.12, 0), mu=0.4)
sim = gw.Simulation(b.finalize("cpu"), dt=2e-4)       # gravity defaults to (0, -9.81)
sim.step(500)
st = sim.state.numpy()                                 # x (n, 2), q: angles (n,), v (n, 2), w (n,)
print(f"t = {st['time']:.2f} s: heights {st['x'][:, 1].round(4)}, angles {st['q'].round(3)}")
