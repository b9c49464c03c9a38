"""The package's import structure (issue 15): floors that import only downwards (the method in
``solver/``, the scene format, the run folder in ``io/``, the run and the pictures in ``view/``, the
CLI), hence no import circles; parsing a scene does not import the solver or Numba (``render`` and
``preview`` read a run's scene record through it), no module imports another's private
(underscore) names, and the run folder's file and folder names are written out only in ``io/folder``."""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "src" / "sandflow"

LAYERS = {"solver": 0, "meshfile": 1, "scene": 2, "io": 3, "simulation": 4, "view": 4,
          "measures": 5, "sweep": 6, "cli": 7}
"""The floors of the house, each importing only from lower floors or its own subpackage: the
method (``solver/``: physics, solvers and their data; no disk, no TOML), the mesh files a scene
names (``meshfile``: reading them), the scene format, the run folder (``io/``), the run itself
and the pictures (``view/``), the measures of a run, the sweeps of many runs on Dask
(``sweep/``), the command line."""


def _modules() -> list[str]:
    """Every module of the package by its dotted name below ``sandflow`` (``solver.step``)."""
    out = []
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE).with_suffix("").parts
        if parts[-1] != "__init__":
            out.append(".".join(parts))
    return out


def _path(module: str) -> Path:
    return PACKAGE.joinpath(*module.split(".")).with_suffix(".py")


def _resolve(parts: list[str], modules: set[str]) -> str | None:
    """The module a dotted import reaches (the longest prefix that is a module)."""
    for n in range(len(parts), 0, -1):
        name = ".".join(parts[:n])
        if name in modules:
            return name
    return None


def _imports(module: str) -> set[str]:
    """The sandflow modules ``module`` imports, at any depth of its code (``from .x import``,
    ``from ..solver import x``, ``from sandflow.x import``, ``import sandflow.x``)."""
    modules = set(_modules())
    package = module.split(".")[:-1]
    tree = ast.parse(_path(module).read_text())
    out = set()
    for node in ast.walk(tree):
        targets = []
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - (node.level - 1)]
            elif (node.module or "").split(".")[0] == "sandflow":
                base = []
            else:
                continue
            mod = (node.module or "").split(".")
            if node.level == 0:
                mod = mod[1:]
            mod = [m for m in mod if m]
            for a in node.names:
                targets.append(base + mod + [a.name])
        elif isinstance(node, ast.Import):
            targets = [a.name.split(".")[1:] for a in node.names if a.name.startswith("sandflow.")]
        for parts in targets:
            found = _resolve(parts, modules)
            if found:
                out.add(found)
    return out - {module}


def _graph() -> dict[str, set[str]]:
    return {m: _imports(m) for m in _modules()}


def _floor(module: str) -> str:
    return module.split(".")[0]


def test_every_module_lies_on_a_floor():
    assert {_floor(m) for m in _modules()} == set(LAYERS)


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


def test_each_floor_imports_only_from_below_or_its_own_subpackage():
    wrong = []
    for module, imported in _graph().items():
        for other in imported:
            same = _floor(other) == _floor(module)
            if not same and LAYERS[_floor(other)] >= LAYERS[_floor(module)]:
                wrong.append(f"sandflow.{module} imports sandflow.{other}")
    assert not wrong, "; ".join(sorted(wrong))


def test_the_method_imports_nothing_outside_it():
    for module, imported in _graph().items():
        if _floor(module) == "solver":
            wrong = {m for m in imported if _floor(m) != "solver"}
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
    assert not loaded & {"solver." + m for m in ("step", "region", "friction", "friction_cone",
                                                 "pressure", "qp_kernels", "operator_kernels")}


def test_the_compiled_solver_loops_import_no_physics_module():
    # qp_kernels holds the QP loops; the products they call live in operator_kernels (the bodies'
    # coupling term included), not in the physics modules that build them
    assert _imports("solver.qp_kernels") <= {"solver.operator_kernels"}


def _sandflow_module(node: ast.ImportFrom) -> bool:
    """Whether ``node`` imports from sandflow (``from .x``, ``from . ``, ``from sandflow.x``)."""
    return node.level >= 1 or (node.module or "").split(".")[0] == "sandflow"


def test_no_module_imports_a_private_name_of_another():
    # ``from .x import _y`` (or ``from sandflow.x import _y``), and ``x._y`` on a sandflow
    # module bound by ``from . import x`` / ``import sandflow.x as x``: a name another module
    # needs loses its underscore (tests may still reach private names)
    modules = {m.split(".")[-1] for m in _modules()} | set(LAYERS)
    wrong = []
    for path in sorted(PACKAGE.rglob("*.py")):
        tree = ast.parse(path.read_text())
        bound = set()                   # local names of sandflow modules
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and _sandflow_module(node):
                for a in node.names:
                    if a.name.startswith("_") and not a.name.startswith("__"):
                        wrong.append(f"{path.stem}:{node.lineno} imports {a.name} from "
                                     f"{'.' * node.level}{node.module or ''}")
                    if a.name in modules:
                        bound.add(a.asname or a.name)
            elif isinstance(node, ast.Import):
                for a in node.names:
                    if a.name.startswith("sandflow.") and a.asname:
                        bound.add(a.asname)
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                    and node.value.id in bound and node.attr.startswith("_")
                    and not node.attr.startswith("__")):
                wrong.append(f"{path.stem}:{node.lineno} uses {node.value.id}.{node.attr}")
    assert not wrong, "private names taken from another module: " + "; ".join(wrong)


def _run_folder_names() -> dict[str, str]:
    """io.folder's constants (NAME: value), read from its source."""
    tree = ast.parse(_path("io.folder").read_text())
    out = {}
    for node in tree.body:
        if (isinstance(node, ast.Assign) and len(node.targets) == 1
                and isinstance(node.targets[0], ast.Name) and node.targets[0].id.isupper()
                and isinstance(node.value, ast.Constant) and isinstance(node.value.value, str)):
            out[node.targets[0].id] = node.value.value
    return out


def test_the_run_folder_imports_nothing_from_sandflow():
    assert _imports("io.folder") == set()


def test_the_run_folder_names_are_written_out_only_in_io_folder():
    # every file and folder name of a run folder (docs/output-format.md) is a constant of
    # run_folder; elsewhere no string (docstrings aside) equals one (or a suffix's glob,
    # "*.npz"), and none holds a file name (e.g. a help text "DIR/movie.mp4"). PLY_DIR, VTK_DIR and RENDER_DIR are left out of
    # the check: "ply" and "vtk" are also the format names of [output] formats, "render"
    # the command's name, and "grid" (GRID_DIR) the [output] key and the summary's grid shape
    names = _run_folder_names()
    assert {"FRAMES_DIR", "PLY_DIR", "VTK_DIR", "PVD_NAME", "LOG_NAME", "CHECKPOINT_NAME",
            "SUMMARY_NAME", "RENDER_DIR", "MOVIE_NAME", "PREVIEW_NAME"} <= set(names)
    for folder in ("PLY_DIR", "VTK_DIR", "RENDER_DIR", "GRID_DIR"):
        del names[folder]
    files = {v for k, v in names.items() if k.endswith("_NAME")}
    literals = set(names.values()) | {"*" + v for k, v in names.items() if k.endswith("_SUFFIX")}
    wrong = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if path == _path("io.folder"):
            continue
        tree = ast.parse(path.read_text())
        prose = {id(n.value) for n in ast.walk(tree)          # docstrings, bare strings
                 if isinstance(n, ast.Expr) and isinstance(n.value, ast.Constant)}
        for node in ast.walk(tree):
            if (isinstance(node, ast.Constant) and isinstance(node.value, str)
                    and id(node) not in prose):
                if node.value in literals or any(f in node.value for f in files):
                    wrong.append(f"{path.stem}:{node.lineno} {node.value!r}")
    assert not wrong, "run-folder names outside io/folder.py: " + "; ".join(wrong)
