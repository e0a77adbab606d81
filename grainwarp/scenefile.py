"""Scene files for the main job: every option of `grainwarp collapse` in a TOML file.

    grainwarp collapse --print-defaults > scene.toml   # a complete, commented file
    grainwarp collapse scene.toml --set solver.tol=1e-4 --set grains.aspect=6

The file has one table per group (`SECTIONS`); each key is an option of the command line
with its dashes written as underscores (`mu_r_wall` for `--mu-r-wall`); a flag
(`settle_only`, `no_network`, ...) takes true or false. Keys the file leaves out keep
their defaults. Precedence: defaults < the scene file < options on the command line <
`--set`. Every value is checked by the option's own rule and an error names the key and
the file; an unknown key or table is refused with the valid ones listed.
"""

from __future__ import annotations

import argparse

try:  # the standard library from Python 3.11; tomli (the same parser) before
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib

from .checks import InputError

SECTIONS = {
    "grains": ("dim", "grains", "shape", "sh_set", "aspect", "spheres", "diameter", "size_spread", "size_classes", "orientation",
               "orientation_a", "orientation_theta"),
    "column": ("L0", "width", "column_aspect", "packing", "floor", "floor_grain", "floor_length", "gate", "gate_speed",
               "rain", "rain_fraction", "column_from"),
    "materials": ("mu", "mu_wall", "prepare_mu", "mu_r", "mu_r_wall", "law", "restitution"),
    "solver": ("dt", "alert", "tol", "stop", "method", "order", "max_iter", "relaxation", "no_mass_split", "reference"),
    "run": ("settle_max", "run_max", "rest", "rest_speed", "frame_every", "settle_only", "seed", "replicas", "device",
            "reorder_every"),
    "output": ("out", "quiet", "no_network", "checkpoint_every"),
    "fluid": ("fluid_density", "fluid_viscosity", "fluid_cell", "fluid_length", "fluid_height", "fluid_top",
              "fluid_drag", "fluid_coupling", "fluid_walls", "fluid_every"),
}
NOT_IN_FILES = ("resume", "overwrite", "set", "print_defaults")  # what a run is asked to do, not what the scene is


def _actions(parser: argparse.ArgumentParser) -> dict:
    return {a.dest: a for a in parser._actions if a.option_strings and a.dest != "help"}


def check_sections(parser: argparse.ArgumentParser):
    """Every option of the parser is in exactly one table (a test keeps them in step)."""
    listed = [k for keys in SECTIONS.values() for k in keys]
    options = sorted(set(_actions(parser)) - set(NOT_IN_FILES))
    return sorted(listed) == options and len(listed) == len(set(listed))


def _option(action) -> str:
    return max(action.option_strings, key=len)


def _to_text(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    return str(v)


def argv_from(parser: argparse.ArgumentParser, table: dict, where: str) -> list:
    """The command-line arguments that a {section: {key: value}} table stands for; each
    value checked by its option's rule (InputError naming section.key and `where`)."""
    acts = _actions(parser)
    out = []
    for section, keys in table.items():
        if section not in SECTIONS:
            raise InputError(f"{where}: unknown table [{section}]; the tables are {', '.join(SECTIONS)}")
        if not isinstance(keys, dict):
            raise InputError(f"{where}: [{section}] must be a table of keys, got {keys!r:.40}")
        for key, value in keys.items():
            if key not in SECTIONS[section]:
                raise InputError(f"{where}: unknown key {section}.{key}; [{section}] takes {', '.join(SECTIONS[section])}")
            a = acts[key]
            name = f"{section}.{key}"
            if isinstance(a, argparse._StoreTrueAction):
                if not isinstance(value, bool):
                    raise InputError(f"{where}: {name} must be true or false, got {value!r}")
                if value:
                    out.append(_option(a))
                continue
            if isinstance(value, (bool, dict, list)):
                raise InputError(f"{where}: {name} must be a single value, got {value!r:.40}")
            text = str(value)
            try:
                if a.type is not None:
                    a.type(text)
            except (argparse.ArgumentTypeError, ValueError, TypeError) as e:
                raise InputError(f"{where}: {name} = {value!r}: {e}") from None
            if a.choices is not None and (a.type(text) if a.type else text) not in a.choices:
                raise InputError(f"{where}: {name} = {value!r}: must be one of {', '.join(map(str, a.choices))}")
            out += [_option(a), text]
    return out


def load(path: str, what: str = "scene file") -> dict:
    """A TOML file as a dictionary; InputError naming `what` and the path otherwise."""
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise InputError(f"{what} {path!r} does not exist") from None
    except IsADirectoryError:
        raise InputError(f"{what} {path!r} is a directory") from None
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"{what} {path!r} is not valid TOML: {e}") from None


def parse_set(text: str) -> dict:
    """'section.key=value' (value in TOML syntax, or a bare word) as a one-key table."""
    if "=" not in text or "." not in text.split("=", 1)[0]:
        raise InputError(f"--set {text!r}: write section.key=value, e.g. solver.tol=1e-4")
    lhs, rhs = text.split("=", 1)
    section, key = lhs.strip().split(".", 1)
    try:
        value = tomllib.loads(f"v = {rhs.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = rhs.strip()  # a bare word: cuda:0, results/run.h5
    return {section: {key: value}}


def defaults_toml(parser: argparse.ArgumentParser) -> str:
    """A complete scene file of the defaults, each key with its help as a comment."""
    acts = _actions(parser)
    lines = ["# grainwarp collapse scene file (every key; delete the ones you keep at their default)", ""]
    for section, keys in SECTIONS.items():
        lines.append(f"[{section}]")
        for key in keys:
            a = acts[key]
            help_ = (a.help or "").replace("\n", " ")
            if isinstance(a, argparse._StoreTrueAction):
                value = "false"
            elif a.default is None:
                lines.append(f"# {key} =   # {help_}")
                continue
            elif isinstance(a.default, str):
                value = f'"{a.default}"'
            else:
                value = _to_text(a.default)
            lines.append(f"{key} = {value}   # {help_}")
        lines.append("")
    return "\n".join(lines)
