"""``sandflow sweep`` on Dask distributed (issue 19): four tiny cases (20 x 10 cells, 4 frames)
on a LocalCluster and on an external scheduler with two workers started here as subprocesses
give frames bitwise equal to the same cases run one by one with ``sandflow run``; a worker
SIGKILLed in the middle of a case costs nothing (Dask reschedules the case, which resumes from
its checkpoint); a failing case is a row with its exit status and the sweep exits non-zero;
``sandflow calibrate`` on the same cluster finds the end time of a free fall."""
import csv
import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

pytest.importorskip("distributed")

from sandflow import cli                                        # noqa: E402
from sandflow.io.folder import (CALIBRATION_JSON_NAME, SWEEP_CSV_NAME, SWEEP_JSON_NAME,  # noqa: E402
                                frame_path, summary_path)
from sandflow.io.frames import list_frames, read_frame, read_summary  # noqa: E402
from sandflow.measures import measure                           # noqa: E402
from sandflow.sweep.cases import expand                         # noqa: E402
from sandflow.sweep.runner import sweep                         # noqa: E402

SCENE = """
[domain]
size = [0.4, 0.2]
cell_size = 0.02

[time]
end = 0.3
fps = 10

[[sand]]
shape = "box"
min = [0.0, 0.0]
max = [0.1, 0.14]
"""
SETS = ["material.alpha=0.4,0.7", "particles.seed=0:2"]
FRAMES = 4


@pytest.fixture(scope="module")
def scene_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("sweep_scene") / "tiny.toml"
    path.write_text(SCENE)
    return path


@pytest.fixture(scope="module")
def reference(scene_file, tmp_path_factory):
    """The four cases run one by one with ``sandflow run`` (the command line, in this process)."""
    root = tmp_path_factory.mktemp("one_by_one")
    cases, _ = expand(SETS)
    for c in cases:
        argv = ["run", str(scene_file), "--out", str(root / c.name), "--quiet"]
        for o in c.overrides:
            argv += ["--set", o]
        assert cli.main(argv) == 0
    return root, cases


def assert_bitwise(a, b):
    fa, fb = list_frames(a), list_frames(b)
    assert [i for i, _ in fa] == [i for i, _ in fb] == list(range(FRAMES))
    for (_, pa), (_, pb) in zip(fa, fb):
        da, db = read_frame(pa), read_frame(pb)
        assert sorted(da) == sorted(db)
        for key in da:
            assert da[key].dtype == db[key].dtype and da[key].tobytes() == db[key].tobytes(), \
                f"{pa}: {key} differs"


def assert_sweep_equals(out, reference, statuses=("ok",)):
    root, cases = reference
    rows = json.loads((out / SWEEP_JSON_NAME).read_text())["cases"]
    assert [r["case"] for r in rows] == [c.name for c in cases]
    for c, row in zip(cases, rows):
        assert row["status"] in statuses and row["exit_code"] == 0, row
        assert_bitwise(out / c.name, root / c.name)
    return rows


def test_a_sweep_on_a_local_cluster_equals_the_runs_one_by_one(scene_file, reference, tmp_path):
    out = tmp_path / "sweep"
    lines = []
    result = sweep(scene_file, out, SETS, measures=["runout", "mass_kept"], workers=2,
                   progress=False, log=lines.append)
    assert result.ok, result.failed
    assert "LocalCluster (2 workers)" in lines[0] and "dashboard:" in lines[0]
    rows = assert_sweep_equals(out, reference)
    root, cases = reference
    table = list(csv.DictReader((out / SWEEP_CSV_NAME).open()))
    assert len(table) == 4 and table[0]["material.alpha"] == "0.4"
    for c, row, line in zip(cases, rows, table):
        assert row["measures"] == measure(root / c.name, ["runout", "mass_kept"])
        assert float(line["runout"]) == row["measures"]["runout"]
        assert row["particles"] == read_summary(root / c.name)["particles"]
        assert row["wall_time"] > 0


@pytest.fixture(scope="module")
def external(tmp_path_factory):
    """A scheduler and two workers started as ``dask scheduler`` and ``dask worker
    --no-nanny`` subprocesses (a killed worker stays dead: its cases go to the other);
    yields (address, client)."""
    from dask.distributed import Client
    tmp = tmp_path_factory.mktemp("cluster")
    file = tmp / "scheduler.json"
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler",
                               "--scheduler-file", str(file), "--port", "0", "--no-dashboard",
                               "--host", "127.0.0.1"],
                              env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    client = None
    try:
        deadline = time.monotonic() + 60
        while not file.exists():
            assert time.monotonic() < deadline, "the scheduler did not start"
            time.sleep(0.05)
        for _ in range(2):
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "distributed.cli.dask_worker", "--scheduler-file",
                 str(file), "--nthreads", "1", "--no-dashboard", "--no-nanny"],
                env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        client = Client(scheduler_file=str(file), timeout="60s")
        client.wait_for_workers(2, timeout=120)
        yield client.scheduler.address, client
    finally:
        if client is not None:
            try:
                client.shutdown()           # the scheduler and its workers close
            except Exception:
                pass
        for p in procs:
            p.terminate()
        deadline = time.monotonic() + 5
        for p in procs:
            try:
                p.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def test_the_same_sweep_on_an_external_scheduler_and_resume(scene_file, reference, external,
                                                            tmp_path, capsys):
    address, _ = external
    out = tmp_path / "sweep"
    argv = ["sweep", str(scene_file), "--out", str(out), "--scheduler", address, "--quiet"]
    for s in SETS:
        argv += ["--set", s]
    assert cli.main(argv) == 0
    assert f"on {address} (2 workers)" in capsys.readouterr().out
    assert_sweep_equals(out, reference)
    stamps = [frame_path(out / c.name, FRAMES - 1).stat().st_mtime_ns for c in reference[1]]
    # --resume: every case is finished, so each is skipped (its frames untouched)
    assert cli.main(argv + ["--resume"]) == 0
    assert_sweep_equals(out, reference, statuses=("done",))
    assert stamps == [frame_path(out / c.name, FRAMES - 1).stat().st_mtime_ns
                      for c in reference[1]]


FALL = """
[domain]
size = [0.2, 0.4]
cell_size = 0.02

[time]
end = 0.1
fps = 20

[[sand]]
shape = "box"
min = [0.06, 0.3]
max = [0.14, 0.38]
"""


def test_calibrate_recovers_the_time_of_a_free_fall(external, tmp_path, capsys):
    # a block in free fall (exact in the method): its largest speed is g t, so calibrating
    # [time] end for settled = 1 m/s must give 1 / 9.81 s
    address, _ = external
    scene = tmp_path / "fall.toml"
    scene.write_text(FALL)
    out = tmp_path / "cal"
    assert cli.main(["calibrate", str(scene), "--param", "time.end", "--range", "0.05,0.2",
                     "--target", "settled=1.0", "--tol", "0.005", "--out", str(out),
                     "--scheduler", address, "--quiet"]) == 0
    said = capsys.readouterr().out
    data = json.loads((out / CALIBRATION_JSON_NAME).read_text())
    assert data["converged"] and abs(data["measured"] - 1.0) <= 0.005
    assert abs(data["value"] - 1.0 / 9.81) <= 0.005 / 9.81 + 1e-6
    assert f"time.end = {data['value']:.6g} gives settled = " in said
    assert f"ran {len(data['evaluations'])} cases: round1/end=0.05" in said
    first = data["evaluations"][0]
    assert first["case"] == "round1/end=0.05" and summary_path(out / first["case"]).exists()
    assert measure(out / data["evaluations"][-1]["case"], ["settled"])["settled"] == \
        data["evaluations"][-1]["measured"]


def test_a_worker_killed_mid_case_loses_nothing(scene_file, reference, external, tmp_path):
    address, client = external
    out = tmp_path / "sweep"
    result = {}
    runner = threading.Thread(target=lambda: result.update(r=sweep(
        scene_file, out, SETS, scheduler=address, progress=False, log=lambda line: None)))
    runner.start()
    killed = None
    deadline = time.monotonic() + 120
    while killed is None and runner.is_alive():
        assert time.monotonic() < deadline, "no case got past frame 1"
        processing = client.processing()
        for addr, keys in processing.items():
            for key in keys:
                name = next((c.name for c in reference[1] if f"-{c.name}-" in str(key)), None)
                if name and frame_path(out / name, 1).exists() \
                        and not frame_path(out / name, FRAMES - 1).exists():
                    pid = client.run(os.getpid, workers=[addr])[addr]
                    os.kill(pid, signal.SIGKILL)
                    killed = name
                    break
            if killed:
                break
        time.sleep(0.02)
    runner.join(timeout=180)
    assert killed, "the sweep finished before a case could be killed mid-way"
    assert result["r"].ok, result["r"].failed
    rows = assert_sweep_equals(out, reference)
    row = next(r for r in rows if r["case"] == killed)
    assert row["attempt"] >= 2 and row["resumed_at_frames"], row    # resumed, not restarted


def test_a_failing_case_is_recorded_and_the_exit_is_non_zero(scene_file, external, tmp_path,
                                                             capsys):
    address, _ = external
    out = tmp_path / "sweep"
    assert cli.main(["sweep", str(scene_file), "--out", str(out), "--scheduler", address,
                     "--set", "material.alpha=0.5,-1", "--set", "time.end=0.1",
                     "--measure", "mass_kept", "--quiet"]) == 1
    said = capsys.readouterr().out
    assert "case alpha=-1 failed (exit 2): scene error: [material] alpha = -1" in said
    assert "1 of 2 cases finished, 1 failed: alpha=-1" in said
    rows = {r["case"]: r for r in json.loads((out / SWEEP_JSON_NAME).read_text())["cases"]}
    assert rows["alpha=0.5"]["status"] == "ok" and rows["alpha=0.5"]["measures"] == \
        {"mass_kept": 1.0}
    bad = rows["alpha=-1"]
    assert bad["status"] == "failed" and bad["exit_code"] == 2
    assert "\n" not in bad["error"] and "[material] alpha" in bad["error"]
    assert np.isfinite(rows["alpha=0.5"]["wall_time"])
