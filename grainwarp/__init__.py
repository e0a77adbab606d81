"""grainwarp: Non-Smooth Contact Dynamics of sphere-cluster grains on NVIDIA Warp.

The Warp kernels live in the top-level folder `kernels/`, shipped as `grainwarp.kernels`
by the packaging metadata (pyproject.toml, `package-dir`): install the package (`pip
install -e .` for a checkout) before importing it.
"""

import warp as _wp

# no banner or module-load lines in the command lines' tables (Warp >= 1.10: log_level;
# older: quiet)
_wp.config.quiet = True
if hasattr(_wp, "LOG_WARNING"):
    _wp.config.log_level = _wp.LOG_WARNING

from . import local, shapes, stages  # noqa: E402,F401
from .builder import ModelBuilder  # noqa: E402,F401
from .model import Contacts, Model, State  # noqa: E402,F401
from .simulation import Simulation, SolverSettings, StepStats  # noqa: E402,F401
