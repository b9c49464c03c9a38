"""validation.report: a run of only some cases (run_all --only) keeps the other cases' parts of
docs/validation/README.md."""
from validation import report
from validation.framework import Context, Row


def _add(ctx, case, value):
    ctx.rows.append(Row(case=case, quantity=f"q of {case}", reference="ref", ref_value=1.0,
                        value=value, status="pass", section=f"sec-{case}"))
    ctx.sections[case] = f"## Section of {case}\n\nvalue {value}\n"
    ctx.summary.append(f"summary of {case}: {value}")
    ctx.summary_owner.append(case)
    ctx.case_wall[case] = 1.0


def test_a_run_of_one_case_keeps_the_others(tmp_path):
    full = Context(out=tmp_path)
    _add(full, "a", 1.0)
    _add(full, "b", 1.0)
    report.write(full, ["a", "b"], 1.0, all_names=["a", "b"])
    for _ in range(2):                 # and again: carried parts are carried unchanged
        only = Context(out=tmp_path)
        _add(only, "b", 2.0)
        report.write(only, ["b"], 1.0, all_names=["a", "b"])
        text = (tmp_path / "README.md").read_text()
        assert text.count("## Section of a") == 1 and "## Section of a\n\nvalue 1.0" in text
        assert text.count("## Section of b") == 1 and "value 2.0" in text
        assert text.count("summary of a: 1.0") == 1 and "summary of b: 2.0" in text
        assert "summary of b: 1.0" not in text
        assert text.count("| q of a |") == 1 and text.count("| q of b |") == 1
        assert text.index("Section of a") < text.index("Section of b")
        assert "2 pass, 0 fail" in text
        assert "carried over from the previous report" in text


def test_reuse_takes_only_measurements_made_with_the_same_simulator_code(tmp_path, monkeypatch):
    """``Context.measure`` with reuse: a cached measurement is taken when it was made with the
    same src/ (``simulator_fingerprint``), and made again when with other code."""
    import json

    from validation import framework
    calls = []

    def fn():
        calls.append(1)
        return {"value": len(calls)}
    monkeypatch.setattr(framework, "_FINGERPRINT", "tree-a")
    ctx = Context(out=tmp_path, cache=tmp_path, reuse=True)
    first = ctx.measure("case", "label", {"p": 1}, fn)
    again = ctx.measure("case", "label", {"p": 1}, fn)
    assert first["value"] == again["value"] == 1 and len(calls) == 1
    (path,) = (tmp_path / "case").glob("*.json")
    assert json.loads(path.read_text())["_src"] == "tree-a"
    monkeypatch.setattr(framework, "_FINGERPRINT", "tree-b")          # src/ changed
    changed = ctx.measure("case", "label", {"p": 1}, fn)
    assert changed["value"] == 2 and len(calls) == 2
    monkeypatch.setattr(framework, "_FINGERPRINT", "unknown")         # no git: never reused
    ctx.measure("case", "label", {"p": 1}, fn)
    assert len(calls) == 3


def test_simulator_fingerprint_is_the_src_tree_when_clean():
    from validation import framework
    framework._FINGERPRINT = None
    fp = framework.simulator_fingerprint()
    tree = framework._git("rev-parse", "HEAD:src").strip()
    if not tree:
        assert fp == "unknown"
    else:
        assert fp.startswith(tree[:12])
        clean = not framework._git("status", "--porcelain", "--", "src").strip()
        assert ("+" in fp) == (not clean)
