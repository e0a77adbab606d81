"""grainwarp: Non-Smooth Contact Dynamics of sphere-cluster grains on NVIDIA Warp."""

import os as _os

# Running from a source checkout (not installed): `grainwarp.kernels` lives in ../kernels.
_here = _os.path.dirname(_os.path.abspath(__file__))
if not _os.path.isdir(_os.path.join(_here, "kernels")):
    _root = _os.path.dirname(_here)
    if _os.path.isfile(_os.path.join(_root, "kernels", "__init__.py")) and _root not in __path__:
        __path__.append(_root)

import warp as _wp  # noqa: E402

_wp.config.quiet = True

from . import local, shapes  # noqa: E402,F401
from .builder import ModelBuilder  # noqa: E402,F401
from .model import Contacts, Model, State  # noqa: E402,F401
from .simulation import Simulation, SolverSettings, StepStats  # noqa: E402,F401
