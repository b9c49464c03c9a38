"""The probes in dev/probes (measurement scripts behind figures of docs/method.md, not tests):
dev/probes/README.md lists each of them, and the imports of each still run against today's
package (every ``import`` and ``from ... import`` at any depth of its code, with the paths the
probes put on sys.path themselves: the repository root, src, tests/physics and benchmarks)."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PROBES = sorted((ROOT / "dev" / "probes").glob("*.py"))
OPTIONAL = {"pyamg"}
"""Optional dependencies (the ``bench`` extra) a probe may import inside a function."""


def test_the_probe_readme_lists_every_probe():
    text = (ROOT / "dev" / "probes" / "README.md").read_text()
    assert PROBES
    missing = [p.name for p in PROBES if f"`{p.name}`" not in text]
    assert not missing, f"dev/probes/README.md does not list {missing}"


@pytest.mark.parametrize("probe", PROBES, ids=lambda p: p.stem)
def test_the_imports_of_each_probe_run(probe, monkeypatch):
    for extra in (ROOT, ROOT / "src", ROOT / "tests" / "physics", ROOT / "benchmarks"):
        monkeypatch.syspath_prepend(str(extra))
    tree = ast.parse(probe.read_text())
    for node in ast.walk(tree):
        if not isinstance(node, (ast.Import, ast.ImportFrom)) or getattr(node, "level", 0):
            continue
        if isinstance(node, ast.ImportFrom) and node.module == "__future__":
            continue
        names = [node.module] if isinstance(node, ast.ImportFrom) else [a.name for a in node.names]
        if any(n.split(".")[0] in OPTIONAL for n in names):
            continue
        code = compile(ast.Module(body=[node], type_ignores=[]), str(probe), "exec")
        exec(code, {"__name__": "probe_imports"})
