"""Grain shapes: families, random spherical-harmonic grains and a clump fitted to one.
The README's "Grain shapes" snippet; run it as `python examples/grain_shapes.py`."""

import grainwarp as gw
from grainwarp import fitting, harmonics, shapes

rod = shapes.rod(3.0, 0.005, n_spheres=5)            # spheres in a row (capsule-like)
egg = shapes.spheroid(3.0, 0.005, n_spheres=9)       # balls inscribed in a prolate spheroid
grains = harmonics.random_grains(4, elongation=0.7, flatness=0.8, roughness=0.05, beta=1.6,
                                 degree=12, size=0.006, seed=1)     # meshes + statistics
print(grains.summary()["elongation"])                # mean, std, requested
clump = fitting.from_mesh(grains.meshes[0], n_spheres=20)  # any closed trimesh.Trimesh
print(clump.fit_report)                              # volume / inertia error, surface distance
b = gw.ModelBuilder(dim=3, mu=0.5)
for shape in (rod, egg, clump):
    b.add_shape(shape, density=2650)
