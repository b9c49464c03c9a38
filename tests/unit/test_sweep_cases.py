"""``sandflow sweep --set``: lists, ranges and single values expanded into the cartesian product,
the case names, and the table (no Dask here: tests/io/test_sweep.py runs sweeps)."""
import csv
import json

import pytest

from sandflow.io.folder import SWEEP_CSV_NAME, SWEEP_JSON_NAME
from sandflow.sweep.cases import SweepError, expand, parse_set, split_values, write_table


def test_lists_ranges_and_single_values():
    assert parse_set("material.alpha=0.3,0.5,0.7") == ("material.alpha", ["0.3", "0.5", "0.7"])
    assert parse_set("particles.seed=0:3") == ("particles.seed", ["0", "1", "2"])
    assert parse_set("particles.seed=-1:1") == ("particles.seed", ["-1", "0"])
    assert parse_set("domain.size=[1,0.5]") == ("domain.size", ["[1,0.5]"])
    assert parse_set("domain.size=[1,0.5],[2, 0.5]") == ("domain.size", ["[1,0.5]", "[2, 0.5]"])
    assert split_values('"a,b",c') == ['"a,b"', "c"]
    assert parse_set("material.yield=cone") == ("material.yield", ["cone"])


@pytest.mark.parametrize("bad", ["alpha", "=0.3", "particles.seed=3:3", "material.alpha=0.3,,0.5"])
def test_bad_items_name_themselves(bad):
    with pytest.raises(SweepError, match="--set"):
        parse_set(bad)


def test_the_product_in_order_and_the_names():
    cases, varied = expand(["material.alpha=0.3,0.5", "particles.seed=0:3", "time.end=0.2"])
    assert varied == ["material.alpha", "particles.seed"]
    assert len(cases) == 6
    assert cases[0].overrides == ("material.alpha=0.3", "particles.seed=0", "time.end=0.2")
    assert cases[1].overrides[1] == "particles.seed=1"            # the last varies fastest
    assert [c.name for c in cases[:2]] == ["alpha=0.3_seed=0", "alpha=0.3_seed=1"]
    assert len({c.name for c in cases}) == 6
    one, _ = expand(["time.end=0.2"])
    assert [c.name for c in one] == ["case"]
    # the same last part of two keys: the full keys name the case
    two, _ = expand(["material.density=1500,1600", "body.1.density=500,600"])
    assert two[0].name == "material.density=1500_body.1.density=500"
    with pytest.raises(SweepError, match="twice"):
        expand(["material.alpha=0.3", "material.alpha=0.5"])


def test_names_are_folder_names_and_unique():
    cases, _ = expand(["domain.size=[1,0.5],[1, 0.5]"])
    assert [c.name for c in cases] == ["size=-1-0.5", "size=-1-0.5~2"]
    assert all("/" not in c.name and " " not in c.name for c in cases)


def test_the_table(tmp_path):
    cases, varied = expand(["material.alpha=0.3,0.5"])
    rows = [{**c.record(), "status": "ok", "exit_code": 0, "wall_time": 1.5, "particles": 10,
             "resumed_at_frames": [2], "measures": {"runout": 0.25}} for c in cases]
    rows[1].update(status="failed", exit_code=2, error="scene error: x", measures={})
    write_table(tmp_path, rows, varied, ["runout"], {"scene_file": "s.toml"})
    table = list(csv.DictReader((tmp_path / SWEEP_CSV_NAME).open()))
    assert [r["case"] for r in table] == ["alpha=0.3", "alpha=0.5"]
    assert table[0]["material.alpha"] == "0.3" and table[0]["runout"] == "0.25"
    assert table[0]["resumed_at_frames"] == "2"
    assert table[1]["status"] == "failed" and table[1]["runout"] == ""
    data = json.loads((tmp_path / SWEEP_JSON_NAME).read_text())
    assert data["scene_file"] == "s.toml" and data["cases"][1]["exit_code"] == 2
