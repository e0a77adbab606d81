"""Every code shared by the host and the kernels, defined once.

The classes are IntEnums, which Warp kernels read as integer constants
(`if kind == Wall.BOX:`), and whose names the host prints (`Law(0).name`).
"""

from enum import Enum, IntEnum


class Wall(IntEnum):
    """Wall kinds (`Model.wall_kind`)."""

    PLANE = 0  # half-space {x : n . x >= offset} (2D: a line)
    BOX = 1  # solid axis-aligned box [lo, hi] (2D: a rectangle)


class Named(IntEnum):
    """An IntEnum chosen by its lower-case name; `what` names the setting in errors."""

    @classmethod
    def from_name(cls, name: str):
        names = [m.name.lower() for m in cls]
        if name not in names:
            raise ValueError(f"{cls.what()} must be one of {names}, got {name!r}")
        return cls[name.upper()]


class Law(Named):
    """Normal contact laws (the normal bias of `contact_frame.normal_bias`)."""

    QUASI_INELASTIC = 0
    RESTITUTION = 1

    @staticmethod
    def what():
        return "law"


class LocalPath(IntEnum):
    """How the local solver answered one contact (the low bits of its code)."""

    SEPARATE = 0
    STICK = 1
    NEWTON = 2  # in 2D: the closed-form slide
    FALLBACK = 3
    UNRESOLVED = 4


class Code(IntEnum):
    """Layout of the local solver's packed code: path | ILL_POSED | iterations << ITER_SHIFT."""

    PATH_MASK = 7
    ILL_POSED = 8
    ITER_SHIFT = 4


PATH_NAMES = tuple(p.name.lower() for p in LocalPath)


class Stat(IntEnum):
    """Columns of the per-step integer statistics (`stats_int[slot, :]`)."""

    ITERATIONS = 0
    CONTACTS = 1
    PATH0 = 2  # one counter per LocalPath follows
    ILL_POSED = PATH0 + len(LocalPath)
    NONFINITE = ILL_POSED + 1
    NEEDED = NONFINITE + 1
    UNCONVERGED = NEEDED + 1  # 1 when the step's iterations ended at max_iter without meeting tol
    COLORS = UNCONVERGED + 1  # colours of the step's contacts (method="gauss_seidel")
    COLOR_OVERFLOW = COLORS + 1  # contacts past coloring.MAX_COLORS (their sweep is not Gauss-Seidel)
    COUNT = COLOR_OVERFLOW + 1  # number of columns


class FStat(IntEnum):
    """Columns of the per-step float statistics (`stats_float[slot, :]`)."""

    RESIDUAL = 0  # max |P^{k+1} - P^k| / max |P^{k+1}| of the last sweep
    MAX_OVERLAP = 1
    TIME = 2
    LAW_RESIDUAL = 3  # contact-law residual of the step's final iterate / reference velocity
    RELAXATION = 4  # the relaxation the step's iterations ended with (gauss_seidel lowers it when stalled)
    MAX_SPEED = 5  # max over bodies of |v| at the end of the step, L/T
    MAX_SPIN = 6  # max over bodies of |w|, 1/T
    V_REF = 7  # the step's reference velocity (`reference.py`), L/T
    COUNT = 8


class Stop(IntEnum):
    """What ends a step's iterations (`SolverSettings.stop`)."""

    CHANGE = 0  # max |P^{k+1} - P^k| <= tol max |P^{k+1}|
    LAW = 1  # contact-law residual <= tol * reference velocity


class EngineMethod(Named):
    """Iterations of the engine's solve (`SolverSettings.method`)."""

    JACOBI = 0  # P^{k+1} = the contacts' local solves at the velocities of P^k
    NESTEROV = 1  # the same Jacobi step taken from an extrapolated point, restarted when it stalls
    GAUSS_SEIDEL = 2  # contacts colour by colour, each at the velocities the ones before it left

    @staticmethod
    def what():
        return "method"


class Method(str, Enum):
    """Global solvers of assembled problems (`grainwarp.fclib_solvers.solve`)."""

    JACOBI = "jacobi"
    JACOBI_SCALED = "jacobi_scaled"
    NESTEROV = "nesterov"
    GAUSS_SEIDEL = "gauss_seidel"
    COLORED_GAUSS_SEIDEL = "colored_gauss_seidel"

    @classmethod
    def names(cls) -> tuple:
        return tuple(m.value for m in cls)
