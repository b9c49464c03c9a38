"""The registry of measures (sandflow.measures), shared by validation/, ``sandflow measure`` and
``sandflow sweep --measure``: the profile fits on profiles of known slope and front, and the
registry on a tiny run folder against the same functions on the frames read directly."""
import math

import numpy as np
import pytest

from sandflow import cli
from sandflow.io.frames import list_frames, read_frame
from sandflow.measures import (MEASURES, MeasureError, RunFrames, column_heights, deposit,
                               flank_fit, measure, pile_angle)
from sandflow.scene import parse_scene
from sandflow.simulation import build

TINY = {"domain": {"size": [0.4, 0.2], "cell_size": 0.02}, "time": {"end": 0.1, "fps": 10},
        "sand": [{"shape": "box", "min": [0.0, 0.0], "max": [0.1, 0.14]}]}


def test_the_registry_holds_the_measures_the_issue_names():
    assert {"runout", "pile_angle", "final_height", "settled", "body_depth",
            "mass_kept"} <= set(MEASURES)
    for m in MEASURES.values():
        assert m.doc and isinstance(m.unit, str)


def test_flank_fit_recovers_the_slope_of_a_triangular_heap():
    x = (np.arange(80) + 0.5) * 0.01
    for deg in (20.0, 32.0, 45.0):
        H = np.maximum(0.0, 0.2 - np.abs(x - 0.4) * math.tan(math.radians(deg)))
        f = flank_fit(x, H)
        assert f["left"] == pytest.approx(deg, abs=1e-6)
        assert f["right"] == pytest.approx(deg, abs=1e-6)


def test_pile_angle_of_a_2d_wedge_of_particles():
    # a heap of particles whose columns are a 30 deg triangle (up to the seeding's one cell)
    sc = parse_scene({"domain": {"size": [1.0, 0.3], "cell_size": 0.01},
                      "time": {"end": 0.1},
                      "sand": [{"shape": "box", "min": [0.0, 0.0], "max": [1.0, 0.25]}]})
    model, state = build(sc)
    top = 0.25 - np.abs(state.x[:, 0] - 0.5) * math.tan(math.radians(30.0))
    keep = state.x[:, 1] < top
    state.x, state.v, state.m = state.x[keep], state.v[keep], state.m[keep]
    assert pile_angle(model, state) == pytest.approx(30.0, abs=1.5)


def test_deposit_front_interpolates_the_thin_column():
    sc = parse_scene(TINY)
    model, state = build(sc)
    d = deposit(model, state)
    # the block [0, 0.1] m: the bilinear splat spreads its edge by up to a cell (h = 0.02)
    assert 0.1 <= d["front"] <= 0.1 + 1.5 * 0.02
    assert d["H_inf"] == pytest.approx(0.14, abs=0.02)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("measures") / "run"
    scene = tmp_path_factory.mktemp("scene") / "tiny.toml"
    scene.write_text('[domain]\nsize = [0.4, 0.2]\ncell_size = 0.02\n[time]\nend = 0.2\nfps = 10\n'
                     '[[sand]]\nshape = "box"\nmin = [0.0, 0.0]\nmax = [0.1, 0.14]\n')
    assert cli.main(["run", str(scene), "--out", str(out), "--quiet"]) == 0
    return out


def test_the_run_folder_measures_are_the_functions_on_its_frames(tiny_run):
    values = measure(tiny_run, ["runout", "final_height", "settled", "mass_kept",
                                "pile_angle"])
    run = RunFrames(tiny_run)
    frames = list_frames(tiny_run)
    last = read_frame(frames[-1][1])
    assert values["settled"] == pytest.approx(float(np.linalg.norm(
        last["v"].astype(float), axis=1).max()), rel=1e-12)
    assert values["final_height"] == float(column_heights(run.model, run.last).max())
    assert values["mass_kept"] == 1.0
    assert values["runout"] == (deposit(run.model, run.last)["front"]
                                - deposit(run.model, run.first)["front"])
    assert values["runout"] > 0.02              # the block spreads along the floor
    assert values["pile_angle"] == pile_angle(run.model, run.last)


def test_measure_on_the_command_line(tiny_run, capsys):
    assert cli.main(["measure", str(tiny_run), "--measure", "final_height",
                     "--measure", "mass_kept"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("final_height = ") and out[0].endswith(" m")
    assert out[1] == "mass_kept = 1"
    assert cli.main(["measure", str(tiny_run), "--measure", "nope"]) == 2
    assert "unknown" in capsys.readouterr().err
    with pytest.raises(MeasureError, match="no \\[\\[body\\]\\]"):
        measure(tiny_run, ["body_depth"])


def test_mass_kept_counts_the_emitted_grains(tmp_path):
    """A pour (no sand at t = 0, an emitter) keeps all its mass: 1, not a division by zero or
    the growth of the particle count."""
    from sandflow.scene import parse_scene
    from sandflow.simulation import run
    scene = parse_scene({"domain": {"size": [0.2, 0.2], "cell_size": 0.02},
                         "time": {"end": 0.1, "fps": 20},
                         "emitter": [{"shape": "box", "min": [0.08, 0.12], "max": [0.12, 0.16],
                                      "rate": 0.01}]})
    run(scene, tmp_path / "pour", progress=False)
    assert measure(tmp_path / "pour", ["mass_kept"])["mass_kept"] == 1.0


def test_every_measure_of_a_pour_that_starts_empty_is_a_value_or_a_clear_refusal(tmp_path, capsys):
    """A pour's first frame has no grain: each measure gives a number (nan where the measure
    has no meaning) or, for body_depth, exit 2 with one line; never a traceback."""
    scene = parse_scene({"domain": {"size": [0.2, 0.2], "cell_size": 0.02},
                         "time": {"end": 0.1, "fps": 20},
                         "emitter": [{"shape": "box", "min": [0.08, 0.12], "max": [0.12, 0.16],
                                      "rate": 0.01}]})
    from sandflow.simulation import run
    run(scene, tmp_path / "pour", progress=False)
    for name in sorted(MEASURES):
        code = cli.main(["measure", str(tmp_path / "pour"), "--measure", name])
        out, err = capsys.readouterr()
        assert (code, name == "body_depth") in ((0, False), (2, True)), (name, code, err)
        assert "Traceback" not in err and len(err.strip().splitlines()) <= 1, err
