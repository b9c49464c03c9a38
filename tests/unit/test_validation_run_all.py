"""validation/run_all.py runs each case in a context of its own (run_case: in this process or as
a Dask task) and merges the results in the suite's order (merge), so the report is the one a
single shared context gave: rows, sections, summary lines with their owners, commits, times."""
import types

from validation import run_all
from validation.framework import Context


def _case(name, n_rows, raises=False):
    def run(ctx):
        for k in range(n_rows):
            ctx.row(case=name, quantity=f"q{k}", reference="r", ref_value=1.0, value=float(k))
        ctx.sections[name] = f"## {name}\n"
        ctx.summary.append(f"{name} finding")
        ctx.commits.setdefault(ctx.case_now, {})["abc"] = n_rows
        if raises:
            raise RuntimeError(f"{name} broke")
    return types.SimpleNamespace(run=run)


def test_cases_run_apart_and_merge_in_order(monkeypatch, tmp_path):
    monkeypatch.setattr(run_all, "CASES", {"first": _case("first", 2), "second": _case("second", 1),
                                           "broken": _case("broken", 1, raises=True)})
    written = {}

    def write(ctx, names, total_wall, all_names=None):
        written.update(ctx=ctx, names=names, all_names=all_names)
        return str(tmp_path / "README.md")

    monkeypatch.setattr(run_all.report, "write", write)
    assert run_all.main(["--only", "second", "--only", "broken", "--only", "first"]) == 1
    ctx = written["ctx"]
    assert written["names"] == ["second", "broken", "first"]
    assert [(r.case, r.quantity) for r in ctx.rows] == [("second", "q0"), ("broken", "q0"),
                                                         ("first", "q0"), ("first", "q1")]
    assert ctx.summary_owner == ["second", "broken", "first"]
    assert ctx.summary == ["second finding", "broken finding", "first finding"]
    assert "broken broke" in ctx.sections["broken"] and ctx.sections["first"] == "## first\n"
    assert ctx.commits == {"second": {"abc": 1}, "broken": {"abc": 1}, "first": {"abc": 2}}
    assert list(ctx.case_wall) == ["second", "broken", "first"]


def test_merge_adds_commit_counts():
    ctx = Context()
    part = {"rows": [], "runs": [], "sections": {}, "summary": [], "log_lines": [], "wall": 1.0,
            "commits": {"repose": {"abc": 2}}}
    run_all.merge(ctx, "friction_angle", part)
    run_all.merge(ctx, "friction_angle", part)
    assert ctx.commits == {"repose": {"abc": 4}}
