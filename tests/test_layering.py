"""The package's shape: dependencies point one way, there are no import cycles, and the domain runs without bpy.

The layers, bottom first (shared/DESIGN.md): a module may import its own folder and the folders
below it, never one above.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

from conftest import REPO

PACKAGE = "rebar_synth"
# A child's code: import every module named on its command line, print those that failed as JSON.
IMPORT_EACH = ("import importlib, json, sys\nfailed = {}\n"
               "for name in sys.argv[1:]:\n"
               "    try:\n"
               f"        importlib.import_module('{PACKAGE}.' + name)\n"
               "    except Exception as exc:\n"
               "        failed[name] = f'{type(exc).__name__}: {exc}'\n"
               "print(json.dumps(failed))\n")
DOMAIN_LAYERS = ("common", "model", "truth", "formats", "capture", "recon", "inspection", "pipeline", "cli")
BLENDER_LAYERS = ("nodes", "scene", "operators", "panels")  # the bpy side, each above the domain
# Only these need bpy by design: the Blender side, the properties, and the build benchmark that
# builds scenes.  Everything else must import in a process where bpy cannot be imported.
NEEDS_BPY = ("nodes", "scene", "operators", "panels", "props", "bench.build")
NOT_IMPORTABLE = ("__main__",)  # importing it runs the command line
NOT_PACKAGE = ("tests", "scripts", "wheels", "assets", "benchmarks")
BPY_MODULES = ("bpy", "bmesh", "mathutils", "gpu", "bpy_extras")


def package_modules() -> list[str]:
    """Every module of the package, as dotted names under the package root ('' is the package itself)."""
    names = []
    for path in sorted(REPO.rglob("*.py")):
        parts = path.relative_to(REPO).with_suffix("").parts
        if parts[0] in NOT_PACKAGE or any(p.startswith(".") for p in parts):
            continue
        names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return names


def _path_of(module: str) -> Path:
    base = REPO.joinpath(*module.split(".")) if module else REPO
    return base / "__init__.py" if (base / "__init__.py").is_file() else base.with_suffix(".py")


def _resolve(module: str, node: ast.ImportFrom, known: set[str]) -> list[str]:
    """The package modules a relative ``from ... import ...`` names: submodules where they exist."""
    is_package = _path_of(module).name == "__init__.py"
    parts = module.split(".") if module else []
    base = parts if is_package else parts[:-1]
    base = base[:len(base) - (node.level - 1)] if node.level > 1 else base
    target = ".".join(base + ([node.module] if node.module else []))
    submodules = [f"{target}.{a.name}".lstrip(".") for a in node.names if f"{target}.{a.name}".lstrip(".") in known]
    return submodules or [target]


def imports(module: str, known: set[str]) -> list[tuple[str, bool, int]]:
    """(imported package module or third-party top-level name, inside a function, line) for every import."""
    tree = ast.parse(_path_of(module).read_text(encoding="utf-8"))
    in_function = {id(sub) for node in ast.walk(tree) if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
                   for sub in ast.walk(node) if isinstance(sub, (ast.Import, ast.ImportFrom))}
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level > 0:
            found += [(target, id(node) in in_function, node.lineno) for target in _resolve(module, node, known)]
        elif isinstance(node, ast.ImportFrom):
            found.append((node.module.split(".")[0], id(node) in in_function, node.lineno))
        elif isinstance(node, ast.Import):
            found += [(a.name.split(".")[0], id(node) in in_function, node.lineno) for a in node.names]
    return found


def _folder(module: str) -> str:
    return module.split(".")[0]


def _graph() -> tuple[list[str], dict[str, list[tuple[str, bool, int]]]]:
    modules = package_modules()
    known = set(modules)
    return modules, {m: [i for i in imports(m, known) if i[0] in known] for m in modules}


def test_every_bpy_free_module_imports_where_bpy_cannot_be_imported():
    modules = [m for m in package_modules() if m and m not in NOT_IMPORTABLE
               and not any(m == n or m.startswith(n + ".") for n in NEEDS_BPY)]
    code = ("import sys\n"
            f"for name in {BPY_MODULES!r}:\n"
            "    sys.modules[name] = None  # import bpy now raises ImportError\n" + IMPORT_EACH)
    result = subprocess.run([sys.executable, "-c", code, *modules], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout.splitlines()[-1]) == {}
    assert {"cli.main", "pipeline.sample", "bench.suites", "formats.ifc_read"} <= set(modules)  # the list is real


def test_no_module_imports_a_layer_above_its_own():
    order = {folder: rank for rank, folder in enumerate(DOMAIN_LAYERS + BLENDER_LAYERS)}
    modules, graph = _graph()
    upward = []
    for module in modules:
        mine = order.get(_folder(module))
        for target, in_function, line in graph[module]:
            theirs = order.get(_folder(target))
            if mine is None or theirs is None or theirs <= mine:
                continue
            # Rendering needs bpy: the sample pipeline and the command line reach the scene inside functions.
            if _folder(target) == "scene" and in_function and _folder(module) in ("pipeline", "cli"):
                continue
            upward.append(f"{module}:{line} imports {target}")
    assert upward == []


def test_nothing_but_the_bench_command_imports_the_benchmarks():
    modules, graph = _graph()
    importers = sorted({m for m in modules for target, _, _ in graph[m]
                        if _folder(target) == "bench" and _folder(m) != "bench"})
    assert importers == ["cli.commands"]  # `rebar_synth bench` runs them


def test_the_domain_imports_no_bpy_and_no_blender_side_at_module_level():
    known = set(package_modules())
    found = []
    for module in (m for m in known if _folder(m) in DOMAIN_LAYERS):
        for target, in_function, line in imports(module, known):
            if not in_function and (target in BPY_MODULES or _folder(target) in BLENDER_LAYERS + ("props",)):
                found.append(f"{module}:{line} imports {target}")
    assert found == []


def test_there_is_no_import_cycle():
    """Module-level and function-level imports both count: an import inside a function is still a dependency."""
    modules, graph = _graph()
    edges = {m: sorted({t for t, _, _ in graph[m] if t != m}) for m in modules}
    assert _cycles(edges) == []
    assert "model.spec" in edges["model.defects"]  # the graph is real: defects builds on the spec


def _cycles(edges: dict[str, list[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan), each sorted."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for nxt in edges.get(node, []):
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in on_stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in edges:
        if node not in index:
            visit(node)
    return found
