"""Every settings field says what it means and in which unit (issue 15): a docstring under each
field of the config dataclasses that ends its first sentence's clause with a unit in brackets
(``[m]``, ``[-]`` for a ratio) or says it has none (a choice, a switch); the closed sets are
``enum.StrEnum`` whose values are the scene file's strings; and the ``[solver]`` block of
docs/scene-format.md lists every field of ``SolverSettings`` (its keys are the field names)."""
from __future__ import annotations

import ast
import dataclasses
import re
from pathlib import Path

import pytest

from sandflow.solver import config
from sandflow.solver.config import FlipBlend, Material, SolverSettings, YieldSet

ROOT = Path(__file__).resolve().parents[2]
CLASSES = (Material, SolverSettings)


def _field_docstrings(cls) -> dict[str, str]:
    tree = ast.parse(Path(config.__file__).read_text())
    node = next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == cls.__name__)
    out = {}
    for here, after in zip(node.body, node.body[1:] + [None]):
        if isinstance(here, ast.AnnAssign) and isinstance(here.target, ast.Name):
            doc = (after.value.value if isinstance(after, ast.Expr)
                   and isinstance(after.value, ast.Constant) else None)
            out[here.target.id] = doc
    return out


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_every_settings_field_has_a_docstring_with_its_unit(cls):
    docs = _field_docstrings(cls)
    assert set(docs) == {f.name for f in dataclasses.fields(cls)}
    for name, doc in docs.items():
        assert doc, f"{cls.__name__}.{name} has no docstring"
        assert re.search(r"\[[^\]]+\]|no\s+unit", doc), f"{cls.__name__}.{name}: {doc!r}"


def test_closed_sets_are_enums_equal_to_the_scene_strings():
    assert [str(v) for v in YieldSet] == ["cone", "box"]
    assert [str(v) for v in FlipBlend] == ["step", "time"]
    assert Material(yield_set="box").yield_set is YieldSet.BOX
    assert SolverSettings(flip_blend="time").flip_blend is FlipBlend.TIME
    assert Material().yield_set == "cone" and SolverSettings().flip_blend == "step"
    with pytest.raises(ValueError):
        Material(yield_set="ball")


def test_scene_format_lists_every_solver_key():
    text = (ROOT / "docs" / "scene-format.md").read_text()
    block = text[text.index("[solver]"):]
    block = block[:block.index("\n\n")]
    keys = {line.split("=")[0].strip() for line in block.splitlines()[1:]
            if "=" in line and not line.lstrip().startswith("#")}
    assert keys == {f.name for f in dataclasses.fields(SolverSettings)}


def test_shapes_are_an_enum_the_scene_parses_into():
    from sandflow.scene import parse_scene
    from sandflow.solver.bodies import Shape
    from sandflow.solver.colliders import MovingCollider
    assert [s.value for s in Shape] == ["sphere", "box", "polygon", "mesh"]
    assert Shape.SPHERE == "sphere"
    scene = parse_scene({
        "domain": {"size": [0.4, 0.2], "cell_size": 0.02}, "time": {"end": 0.1},
        "sand": [{"shape": "box", "min": [0, 0], "max": [0.1, 0.1]},
                 {"shape": "sphere", "center": [0.2, 0.1], "radius": 0.03},
                 {"shape": "polygon", "vertices": [[0.3, 0.1], [0.35, 0.1], [0.3, 0.15]]}],
        "body": [{"shape": "sphere", "center": [0.3, 0.15], "radius": 0.02, "density": 900.0}],
        "collider": [{"shape": "sphere", "center": [0.35, 0.05], "radius": 0.02,
                      "velocity": [0.0, 0.1]}]})
    assert [type(b["shape"]) for b in scene.sand] == [Shape, Shape, Shape]
    assert type(scene.bodies[0].shape) is Shape
    movers = [c for c in scene.colliders if isinstance(c, MovingCollider)]
    assert movers and all(type(c.shape) is Shape for c in movers)
