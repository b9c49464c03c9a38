"""The package's import structure (issue 15): no import circles among sandflow's modules, the
method does not import the scene format, the run folder, the pictures or the CLI, and parsing a
scene does not import the solver or Numba (``render`` and ``preview`` read a run's scene record
through it)."""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "src" / "sandflow"

METHOD = {"bodies", "colliders", "config", "coupling", "density", "friction", "friction_cone",
          "grid", "kernels", "operators", "packing", "particles", "pressure", "qp", "qp_kernels",
          "region", "state", "step", "transfer"}
"""The method's modules: the physics, its solvers and its data (no disk, no TOML)."""

OUTSIDE_THE_METHOD = {"scene", "simulation", "cli", "output", "checkpoint", "export", "render",
                      "preview"}


def _imports(module: str) -> set[str]:
    """The sandflow modules ``module`` imports, at any depth of its code (``from .x import``,
    ``from . import x``, ``from sandflow.x import``, ``import sandflow.x``)."""
    tree = ast.parse((PACKAGE / f"{module}.py").read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level == 1 and node.module:
                out.add(node.module.split(".")[0])
            elif node.level == 1:
                out.update(a.name for a in node.names)
            elif node.module and node.module.startswith("sandflow."):
                out.add(node.module.split(".")[1])
            elif node.module == "sandflow":
                out.update(a.name for a in node.names)
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("sandflow."):
                    out.add(a.name.split(".")[1])
    modules = {p.stem for p in PACKAGE.glob("*.py")}
    return (out & modules) - {module, "__init__"}


def _graph() -> dict[str, set[str]]:
    return {p.stem: _imports(p.stem) for p in PACKAGE.glob("*.py") if p.stem != "__init__"}


def test_the_method_list_names_real_modules():
    modules = {p.stem for p in PACKAGE.glob("*.py")}
    assert METHOD <= modules and OUTSIDE_THE_METHOD <= modules


def test_no_import_circles():
    graph = _graph()
    state: dict[str, int] = {}          # 1 on the current path, 2 done
    path: list[str] = []

    def visit(node):
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                cycle = path[path.index(nxt):] + [nxt]
                pytest.fail("import circle: " + " -> ".join(cycle))
            if nxt not in state:
                visit(nxt)
        path.pop()
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node)


def test_the_method_imports_nothing_outside_it():
    graph = _graph()
    for module in sorted(METHOD):
        wrong = graph[module] & OUTSIDE_THE_METHOD
        assert not wrong, f"sandflow.{module} imports {sorted(wrong)}"


def test_parsing_a_scene_imports_neither_the_solver_nor_numba():
    code = ("import sys; from sandflow.scene import load_scene, parse_scene; "
            "parse_scene({'domain': {'size': [1.0, 1.0], 'cell_size': 0.1}, "
            "'time': {'end': 1.0}, 'sand': [{'shape': 'box', 'min': [0, 0], 'max': [0.5, 0.5]}]}); "
            "mods = sorted(m[9:] for m in sys.modules if m.startswith('sandflow.')); "
            "print(' '.join(mods)); print('numba' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True).stdout.split("\n")
    loaded = set(out[0].split())
    assert out[1] == "False", f"numba imported by the scene parser (with {sorted(loaded)})"
    assert not loaded & {"step", "region", "friction", "pressure", "qp_kernels", "kernels"}


def test_the_compiled_solver_loops_import_no_physics_module():
    # qp_kernels holds the QP loops; the products they call live in kernels (the bodies'
    # coupling term included), not in the physics modules that build them
    assert _imports("qp_kernels") <= {"kernels"}
