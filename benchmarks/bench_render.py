"""Seconds to render one 3D frame of N particles at the default resolution (1280 x 720).

    python benchmarks/bench_render.py [--particles 1000000] [--no-bodies] [--out image.png]

The particles fill a slumped block (a column whose top has spread, 2 per cell per axis at
h = 5 mm) in a 0.4 x 0.4 x 0.25 m domain with one collider box and two rigid bodies (a sphere
and a tilted box; ``--no-bodies`` leaves them out); timings are for the second
frame (the first one includes loading Numba's compiled kernels) and are split into the
renderer itself, colouring, annotation and PNG encoding.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from sandflow.solver.bodies import RigidBody
from sandflow.view.color import Coloring
from sandflow.view.render import annotate, png_bytes
from sandflow.view.view3d import View3D


def particles(n: int, rng) -> tuple[np.ndarray, np.ndarray]:
    u = rng.random((n, 3))
    x = np.empty((n, 3))
    x[:, 0] = 0.3 * u[:, 0]
    x[:, 1] = 0.25 * u[:, 1]
    x[:, 2] = 0.2 * u[:, 2] * (1 - x[:, 0] / 0.3) ** 1.5        # a slope towards +x
    v = np.zeros_like(x)
    v[:, 0] = 0.8 * x[:, 0] / 0.3
    return x.astype(np.float32), v.astype(np.float32)


def bodies() -> list[RigidBody]:
    """A sphere half sunk in the slope and a box tilted by 30 degrees behind the collider."""
    a = np.radians(30) / 2
    q = np.array([np.cos(a) ** 2, np.sin(a) * np.cos(a), np.sin(a) * np.cos(a), np.sin(a) ** 2])
    return [RigidBody("sphere", 1.0, np.array([0.12, 0.15, 0.12]), np.zeros(3), radius=0.04),
            RigidBody("box", 1.0, np.array([0.27, 0.3, 0.03]), np.zeros(3),
                      half=np.array([0.05, 0.025, 0.02]), orientation=q / np.linalg.norm(q))]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--particles", type=int, default=1_000_000)
    ap.add_argument("--no-bodies", action="store_true")
    ap.add_argument("--out")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    x, v = particles(args.particles, rng)
    view = View3D((0.4, 0.4, 0.25), [(np.array([0.32, 0.15, 0.0]), np.array([0.38, 0.25, 0.06]))],
                  radius=0.5 * 0.005 / 2 * 1.3)
    col = Coloring("speed", 0.0, 0.8)
    for rep in range(2):
        t0 = time.perf_counter()
        rgb = col.rgb(x, v)
        t1 = time.perf_counter()
        img = view.render(x, rgb, [] if args.no_bodies else bodies())
        t2 = time.perf_counter()
        img = annotate(img, "t = 0.000 s", col)
        t3 = time.perf_counter()
        data = png_bytes(img)
        t4 = time.perf_counter()
    print(f"{args.particles} particles, {0 if args.no_bodies else 2} bodies, "
          f"{view.width}x{view.height}: colour {t1 - t0:.2f} s, "
          f"render {t2 - t1:.2f} s, annotate {t3 - t2:.2f} s, png {t4 - t3:.2f} s, "
          f"total {t4 - t0:.2f} s")
    if args.out:
        with open(args.out, "wb") as fh:
            fh.write(data)


if __name__ == "__main__":
    main()
