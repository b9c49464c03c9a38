"""docs/api.md: its example runs as written (the Python API of the page works)."""
import re
from pathlib import Path

DOC = Path(__file__).resolve().parents[2] / "docs" / "api.md"


def test_the_api_page_example_runs(capsys):
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)
    assert len(blocks) == 1
    exec(compile(blocks[0], str(DOC), "exec"), {"__name__": "api_example"})
    out = capsys.readouterr().out
    assert "grains" in out and "3 frames" in out


def test_the_api_page_names_exist():
    import sandflow.io.frames as frames
    import sandflow.scene as scene
    import sandflow.simulation as simulation
    import sandflow.solver.fields as fields
    text = DOC.read_text()
    for module, names in ((scene, ("load_scene", "parse_scene")),
                          (simulation, ("build", "advance", "run")),
                          (frames, ("Run", "list_frames", "read_frame", "read_summary")),
                          (fields, ("cell_fields", "grain_fields"))):
        for name in names:
            assert f"{name}(" in text and callable(getattr(module, name)), name
