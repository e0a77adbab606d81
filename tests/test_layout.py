"""The shape of the code, checked: one kernel per stage for both dimensions, stages used
through their public face, codes defined once, no import circles, examples that need no
path tricks."""

import ast
import importlib
import os
import pkgutil
import re
from typing import Any

import warp as wp

import grainwarp
import grainwarp.kernels
from grainwarp.kernels import dim as kdim

ROOT = os.path.join(os.path.dirname(__file__), "..")


def python_files(*folders):
    for folder in folders:
        for dirpath, _, files in os.walk(os.path.join(ROOT, folder)):
            for f in files:
                if f.endswith(".py"):
                    yield os.path.join(dirpath, f)


def kernel_modules():
    for m in pkgutil.iter_modules(grainwarp.kernels.__path__):
        yield importlib.import_module(f"grainwarp.kernels.{m.name}")


def test_no_kernel_has_a_2d_twin_and_every_generic_kernel_serves_both_dimensions():
    kernels = [(mod.__name__, name, k) for mod in kernel_modules() for name, k in vars(mod).items()
               if isinstance(k, wp.Kernel) and k.module.name == mod.__name__]
    assert len(kernels) > 20
    for mod, name, k in kernels:
        assert not re.search(r"_(2|3)d$", name), f"{mod}.{name}: a per-dimension twin"
        generic = [a.label for a in k.adj.args if a.type is Any or getattr(a.type, "dtype", None) is Any]
        if generic:
            assert len(k.overloads) == 2, f"{mod}.{name}: {len(k.overloads)} explicit overloads, expected 2 (2D, 3D)"
            assert all(g in kdim.ROLES for g in generic)


def test_the_contact_update_is_written_once():
    src = {f: open(f).read() for f in python_files("kernels")}
    solves = {f for f, s in src.items() if re.search(r"\bsolve_local\(", s) and "def solve_local(" not in s}
    assert {os.path.basename(f) for f in solves} == set(), f"local solves outside local_solver.py: {solves}"
    callers = {os.path.basename(f) for f, s in src.items() if "contact_update(" in s}
    assert {"local_solver.py", "jacobi.py", "assembled.py"} <= callers


def simulation_private_members():
    tree = ast.parse(open(os.path.join(ROOT, "grainwarp", "simulation.py")).read())
    cls = next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == "Simulation")
    names = {n.name for n in cls.body if isinstance(n, ast.FunctionDef) and n.name.startswith("_")
             and not n.name.startswith("__")}
    for node in ast.walk(cls):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "self" \
                and node.attr.startswith("_") and not node.attr.startswith("__"):
            names.add(node.attr)
    return names


def test_no_module_outside_simulation_names_a_private_simulation_member():
    private = simulation_private_members()
    assert {"_run_batch", "_snapshot", "_backup"} <= private
    for f in python_files("grainwarp", "kernels", "tests", "examples"):
        if os.path.basename(f) in ("simulation.py", "guards.py", "test_layout.py"):  # guards: Simulation's mixin
            continue
        text = open(f).read()
        for name in private:
            assert not re.search(rf"\.{name}\b", text), f"{f} uses Simulation.{name}"


def test_examples_and_the_package_do_not_touch_sys_path():
    for f in python_files("examples", "grainwarp", "kernels"):
        text = open(f).read()
        assert "sys.path" not in text, f"{f} touches sys.path"
        assert "__path__.append" not in text and "__path__.insert" not in text, f"{f} edits a package __path__"


def test_codes_are_defined_once_in_the_enums_module():
    pattern = re.compile(r"^(WALL|LAW|PATH|S|F|N_STATS)_[A-Z0-9_]* = ", re.M)
    for f in python_files("grainwarp", "kernels"):
        if os.path.basename(f) != "enums.py":
            assert not pattern.search(open(f).read()), f"{f} defines a code the enums module owns"
    for f in python_files("grainwarp", "kernels", "tests"):
        if os.path.basename(f) != "test_layout.py":
            assert "& 7" not in open(f).read(), f"{f}: a literal path mask (Code.PATH_MASK)"


def module_imports(path, package):
    """The grainwarp modules a file imports (any level, relative imports resolved)."""
    tree = ast.parse(open(path).read())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.startswith("grainwarp"):
                out.add(mod)
                out.update(f"{mod}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("grainwarp"))
    return out


def test_no_import_circles():
    modules = {}
    for f in python_files("grainwarp"):
        rel = os.path.relpath(f, ROOT)[:-3].replace(os.sep, ".")
        name = rel[: -len(".__init__")] if rel.endswith(".__init__") else rel
        package = name if rel.endswith("__init__") else name.rsplit(".", 1)[0]
        modules[name] = (f, package)
    for f in python_files("kernels"):
        rel = os.path.relpath(f, os.path.join(ROOT, "kernels"))[:-3]
        name = "grainwarp.kernels" + ("" if rel == "__init__" else "." + rel)
        modules[name] = (f, "grainwarp.kernels")
    graph = {m: {d for d in module_imports(f, p) if d in modules and d != m} for m, (f, p) in modules.items()}
    # the package __init__ files re-export: a module importing its own package is not a circle
    state = {}

    def visit(m, stack):
        state[m] = 1
        for d in graph[m]:
            if d == "grainwarp":
                continue
            if state.get(d) == 1:
                raise AssertionError("import circle: " + " -> ".join(stack + [m, d]))
            if not state.get(d):
                visit(d, stack + [m])
        state[m] = 2

    for m in graph:
        if m != "grainwarp" and not state.get(m):
            visit(m, [])
