"""Exports of one large frame (issue 18): every format for a 200,000-grain 3D frame.

    python benchmarks/bench_exports.py [--grains 200000] [--no-save]

A synthetic frame (random positions in a 1 m box, velocities, the per-grain fields of
``[output] fields``, a body) is written as PLY and VTP (``io.export.write_exports``) and, with
usd-core, as a one-frame USD stage (``io.usd.write_usd``); the grid fields of a 64^3 grid as
VTK ImageData (``io.export.vti_bytes``). Printed (seconds per format) and appended to
benchmarks/results.jsonl (benchmark "exports"). The target: all of them under 1 s.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import _common as C
import numpy as np

from sandflow.io.export import vti_bytes, write_exports
from sandflow.io.grains import grain_attributes
from sandflow.scene import parse_scene


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--grains", type=int, default=200_000)
    ap.add_argument("--no-save", action="store_true")
    args = ap.parse_args(argv)
    n = args.grains
    rng = np.random.default_rng(0)
    frame = {"t": np.float64(0.5), "x": rng.random((n, 3), dtype=np.float32),
             "v": rng.standard_normal((n, 3), dtype=np.float32),
             "source": rng.integers(0, 3, n).astype(np.int32),
             "pressure": rng.random(n, dtype=np.float32), "phi": rng.random(n, dtype=np.float32),
             "stress": rng.standard_normal((n, 3, 3), dtype=np.float32),
             "yield_ratio": rng.random(n, dtype=np.float32),
             "body_x": np.array([[0.5, 0.5, 0.8]]), "body_q": np.array([[1.0, 0, 0, 0]])}
    scene = parse_scene({"domain": {"size": [1.0, 1.0, 1.0], "cell_size": 0.02},
                         "time": {"end": 1.0}, "particles": {"per_cell": 2},
                         "sand": [{"shape": "box", "min": [0, 0, 0], "max": [1, 1, 0.5]}],
                         "body": [{"shape": "sphere", "center": [0.5, 0.5, 0.8],
                                   "radius": 0.05, "density": 1000.0}]})
    times = {}
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        attrs = grain_attributes(frame, 0.005)
        times["attributes"] = time.perf_counter() - t0
        for fmt in ("ply", "vtk"):
            t0 = time.perf_counter()
            write_exports(Path(tmp), 0, [fmt], 0.5, frame["x"], frame["v"], attrs)
            times[fmt] = time.perf_counter() - t0
        from sandflow.io.usd import UsdUnavailable, load_pxr, write_usd
        try:
            load_pxr()                  # the libraries' first load (about 1.5 s) is not timed
            t0 = time.perf_counter()
            write_usd(tmp, scene, [(0, frame)])
            times["usd"] = time.perf_counter() - t0
        except UsdUnavailable:          # no usd-core: the other formats only
            pass
        g = 64
        cells = {"pressure": rng.random((g, g, g)), "phi": rng.random((g, g, g)),
                 "velocity": rng.random((3, g, g, g)), "stress": rng.random((3, 3, g, g, g))}
        t0 = time.perf_counter()
        (Path(tmp) / "grid.vti").write_bytes(vti_bytes(cells, 1.0 / g, 0.5))
        times["vti_64^3"] = time.perf_counter() - t0
    total = sum(v for k, v in times.items() if k != "vti_64^3")
    print(f"{n} grains, 3D: " + ", ".join(f"{k} {v:.3f} s" for k, v in times.items())
          + f"; grain formats together {total:.3f} s ({'under' if total < 1 else 'OVER'} 1 s)")
    if not args.no_save:
        rec = C.stamp({"grains": n, "seconds": times, "grain_formats_total": total}, "exports")
        print(f"appended to {C.append_result(rec)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
