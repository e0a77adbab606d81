"""Input checks: every public entry point refuses a bad value where it enters, with an
error that names the parameter, the value and the valid range (`InputError`, a
ValueError). The command lines turn it into one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import numbers
import re
import sys

import numpy as np

__all__ = ["InputError", "real", "count", "vector", "points", "choice", "flag"]

F32_MAX = float(np.finfo(np.float32).max)
F32_TINY = float(np.finfo(np.float32).tiny)  # smallest normal float32


class InputError(ValueError):
    """A bad argument: the message names the parameter, its value and what is allowed."""


def _range_text(lo, hi, lo_open, hi_open) -> str:
    if lo is not None and hi is not None:
        return f"in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    if lo is not None:
        return f"{'>' if lo_open else '>='} {lo:g}"
    if hi is not None:
        return f"{'<' if hi_open else '<='} {hi:g}"
    return "finite"


def real(name: str, value, lo=None, hi=None, lo_open=False, hi_open=False, allow_inf=False,
         float32=True) -> float:
    """A real number (int or float, not bool, str or complex) within the range; finite
    unless allow_inf; representable in float32 when float32 (the device's precision)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise InputError(f"{name} must be a real number {_range_text(lo, hi, lo_open, hi_open)}, "
                         f"got {value!r} ({type(value).__name__})")
    v = float(value)
    if np.isnan(v) or (np.isinf(v) and not allow_inf):
        raise InputError(f"{name} must be a finite number {_range_text(lo, hi, lo_open, hi_open)}, got {v}")
    bad = ((lo is not None and (v < lo or (lo_open and v == lo)))
           or (hi is not None and (v > hi or (hi_open and v == hi))))
    if bad:
        raise InputError(f"{name} must be {_range_text(lo, hi, lo_open, hi_open)}, got {v:g}")
    if float32 and np.isfinite(v) and abs(v) > F32_MAX:
        raise InputError(f"{name} = {v:g} overflows float32 (|x| <= {F32_MAX:.3g}): choose units that keep it "
                         "within range")
    return v


def count(name: str, value, lo: int = 0, hi: int | None = None) -> int:
    """An integer (an int, or a float with an integral value) within [lo, hi]."""
    if isinstance(value, (bool, np.bool_)):
        raise InputError(f"{name} must be an integer >= {lo}, got {value!r}")
    if isinstance(value, numbers.Integral):
        v = int(value)
    elif isinstance(value, numbers.Real) and np.isfinite(float(value)) and float(value).is_integer():
        v = int(value)
    else:
        raise InputError(f"{name} must be an integer >= {lo}{'' if hi is None else f' and <= {hi}'}, got {value!r}")
    if v < lo or (hi is not None and v > hi):
        raise InputError(f"{name} must be in [{lo}, {'inf' if hi is None else hi}], got {v}")
    return v


def vector(name: str, value, n: int, finite: bool = True) -> np.ndarray:
    """A real vector of n components (float64)."""
    return points(name, value, (n,), finite=finite)


def points(name: str, value, shape: tuple | None = None, finite: bool = True) -> np.ndarray:
    """A real array of the given shape (-1: any length; None: any shape), float64; refuses
    complex, strings, objects, NaN and inf (when finite) and float32 overflow."""
    try:
        a = np.asarray(value)
    except Exception as e:  # ragged lists
        raise InputError(f"{name} must be a real array of shape {shape}, got {value!r:.80}: {e}") from None
    if a.dtype.kind not in "biuf":
        raise InputError(f"{name} must be real numbers, got dtype {a.dtype} ({np.asarray(value).ravel()[:3]!r:.80})")
    if a.dtype.kind == "b":
        raise InputError(f"{name} must be real numbers, got booleans")
    a = a.astype(np.float64)
    if shape is not None and (a.ndim != len(shape) or any(s not in (-1, t) for s, t in zip(shape, a.shape))):
        want = "(" + ", ".join("N" if s == -1 else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
        raise InputError(f"{name} must have shape {want}, got {a.shape}")
    if finite and not np.all(np.isfinite(a)):
        k = int(np.argmax(~np.isfinite(a.ravel())))
        raise InputError(f"{name} must be finite, got {a.ravel()[k]} at flat index {k}")
    if np.any(np.abs(a[np.isfinite(a)]) > F32_MAX):
        raise InputError(f"{name} overflows float32 (|x| <= {F32_MAX:.3g})")
    return a


def choice(name: str, value, options) -> str:
    options = tuple(options)
    if not isinstance(value, str) or value not in options:
        raise InputError(f"{name} must be one of {options}, got {value!r}")
    return value


def flag(name: str, value) -> bool:
    if not isinstance(value, (bool, np.bool_, int)) or (isinstance(value, int) and value not in (0, 1)):
        raise InputError(f"{name} must be True or False, got {value!r}")
    return bool(value)


# ---------------------------------------------------------------------- command lines
class Parser(argparse.ArgumentParser):
    """argparse with a one-line error (no usage block): `prog: error: message`, exit 2."""

    def error(self, message):
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        sys.exit(2)


def cli_real(lo=None, hi=None, lo_open=False, hi_open=False, allow_inf=False):
    """argparse type: a real number in the range (the message names the range)."""

    def parse(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        try:
            return real("value", v, lo, hi, lo_open, hi_open, allow_inf=allow_inf)
        except InputError as e:
            raise argparse.ArgumentTypeError(str(e).replace("value must be ", "must be ")) from None

    parse.__name__ = "number"
    return parse


def cli_int(lo=0, hi=None):
    """argparse type: an integer in [lo, hi] ("1e4" accepted when integral)."""

    def parse(text):
        try:
            v = float(text) if any(c in text for c in ".eE") else int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        try:
            return count("value", v, lo, hi)
        except InputError as e:
            raise argparse.ArgumentTypeError(str(e).replace("value must be ", "must be ")) from None

    parse.__name__ = "integer"
    return parse


def cli_int_list(lo=1):
    """argparse type: comma-separated integers, each >= lo (e.g. 1e3,1e4)."""

    one = cli_int(lo)

    def parse(text):
        items = [x for x in text.split(",") if x.strip()]
        if not items:
            raise argparse.ArgumentTypeError(f"{text!r}: give at least one integer")
        return [one(x.strip()) for x in items]

    parse.__name__ = "list of integers"
    return parse


def cli_device(text):
    """argparse type: a Warp device present on this machine (cpu, cuda, cuda:N)."""
    import warp as wp

    if not re.fullmatch(r"cpu|cuda(:\d+)?", text):
        raise argparse.ArgumentTypeError(f"{text!r} is not a Warp device (cpu, cuda or cuda:N)")
    if text.startswith("cuda"):
        n = wp.get_cuda_device_count()
        k = int(text.split(":")[1]) if ":" in text else 0
        if k >= n:
            raise argparse.ArgumentTypeError(f"{text!r}: this machine has {n} CUDA device(s)")
    return text


cli_device.__name__ = "device"
