"""The particle-grid transfer kernels on their own (issue 14): ms per call of the face-vector
gather, the splat, and one value to and from the cells.

    python benchmarks/bench_transfer.py [--grains 64000] [--cells 24] [--dim 3] [--repeats 20]

The grains lie uniformly in a cube region of ``cells`` cells per axis (h = 0.02 m), in random
order and sorted by cell (grains seeded on a lattice stay nearly sorted); each call's fastest of
``repeats`` is kept. To compare two versions, run the script with each one's sources on
PYTHONPATH, alternating, on the same machine (docs/method.md, Particle-grid transfers).
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np

import _common as C


def best_ms(fn, repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * min(times)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--grains", type=int, default=64000)
    ap.add_argument("--cells", type=int, default=24)
    ap.add_argument("--dim", type=int, default=3, choices=(2, 3))
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--results", help="JSON-lines file (default benchmarks/results.jsonl)")
    ap.add_argument("--no-save", action="store_true")
    args = ap.parse_args(argv)
    from sandflow.solver import transfer
    from sandflow.solver.grid import Grid

    grid = Grid((args.cells,) * args.dim, 0.02)
    rng = np.random.default_rng(0)
    pos = rng.uniform(0.0, args.cells * 0.02, (args.grains, args.dim))
    mass, vel = rng.random(args.grains), rng.standard_normal((args.grains, args.dim))
    cells = rng.standard_normal(grid.shape)
    faces = [rng.standard_normal(grid.face_shape(a)) for a in range(args.dim)]
    print(C.machine_line(C.machine()))
    rows = {}
    for order, p in (("random", pos),
                     ("sorted", np.ascontiguousarray(pos[np.lexsort(pos.T[::-1])]))):
        rows[order] = {
            "face_gather": best_ms(lambda: transfer.gather_face_vector(grid, p, faces),
                                   args.repeats),
            "splat": best_ms(lambda: transfer.splat(grid, p, mass, vel), args.repeats),
            "scatter_cells": best_ms(lambda: transfer.scatter(grid, p, mass), args.repeats),
            "gather_cells": best_ms(lambda: transfer.gather(grid, p, cells), args.repeats),
        }
        print(f"{order}: " + ", ".join(f"{k} {v:.2f}" for k, v in rows[order].items()) +
              f" ms ({args.grains} grains, {args.cells}^{args.dim} cells)", flush=True)
    rec = C.stamp({"grains": args.grains, "cells": args.cells, "dim": args.dim,
                   "repeats": args.repeats, "ms_per_call": rows}, "transfer")
    if not args.no_save:
        C.append_result(rec, args.results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
