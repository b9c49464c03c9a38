"""Writes the small closed meshes the example scenes use (and the tests reuse the functions).

    python scenes/meshes/make_meshes.py        # rewrites scenes/meshes/*.obj, *.stl, *.ply

Every mesh is a closed, consistently oriented triangle surface (what sandflow's watertightness
check asks for), in metres, built from NumPy only:

- ``revolve``: a closed profile polygon in the (r, z) half-plane (r >= 0) swept about the z
  axis; profile vertices on the axis become one pole (the quads there become triangles);
- ``heightfield_block``: the solid under a height field z = f(x, y) down to a flat bottom;
- writers for OBJ (text), STL (binary) and PLY (text).
"""
from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def revolve(profile, segments: int = 32):
    """(V, F) of the solid swept by the closed profile [(r, z), ...] about the z axis."""
    prof = np.asarray(profile, float)
    ang = 2 * np.pi * np.arange(segments) / segments
    verts, index = [], {}
    for i, (r, z) in enumerate(prof):
        if r == 0:
            index[(i, 0)] = len(verts)
            verts.append((0.0, 0.0, z))
            for j in range(1, segments):
                index[(i, j)] = index[(i, 0)]
        else:
            for j in range(segments):
                index[(i, j)] = len(verts)
                verts.append((r * np.cos(ang[j]), r * np.sin(ang[j]), z))
    faces = []
    n = len(prof)
    for i in range(n):
        k = (i + 1) % n
        for j in range(segments):
            m = (j + 1) % segments
            a, b, c, d = index[(i, j)], index[(k, j)], index[(k, m)], index[(i, m)]
            for tri in ((a, c, b), (a, d, c)):
                if len(set(tri)) == 3:
                    faces.append(tri)
    return np.array(verts), np.array(faces, np.int64)


def heightfield_block(xs, ys, heights, bottom: float = 0.0):
    """(V, F) of the solid {bottom <= z <= heights[i, j]} over the grid xs x ys."""
    nx, ny = len(xs), len(ys)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    top = np.stack([X, Y, heights], -1).reshape(-1, 3)
    low = np.stack([X, Y, np.full_like(X, bottom)], -1).reshape(-1, 3)
    V = np.concatenate([top, low])
    off = nx * ny

    def idx(i, j):
        return i * ny + j

    F = []
    for i in range(nx - 1):
        for j in range(ny - 1):
            a, b, c, d = idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)
            F += [(a, b, c), (a, c, d)]                                 # top, facing +z
            F += [(a + off, c + off, b + off), (a + off, d + off, c + off)]   # bottom, -z
    ring = ([idx(i, 0) for i in range(nx - 1)] + [idx(nx - 1, j) for j in range(ny - 1)]
            + [idx(i, ny - 1) for i in range(nx - 1, 0, -1)]
            + [idx(0, j) for j in range(ny - 1, 0, -1)])
    for p, q in zip(ring, ring[1:] + ring[:1]):     # counter-clockwise seen from above
        F += [(p, p + off, q + off), (p, q + off, q)]
    return V, np.array(F, np.int64)


def write_obj(path, V, F) -> None:
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in V]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in F]
    Path(path).write_text("# sandflow scenes/meshes/make_meshes.py\n" + "\n".join(lines) + "\n")


def write_stl(path, V, F) -> None:
    out = [b"sandflow scenes/meshes/make_meshes.py".ljust(80, b" "), struct.pack("<I", len(F))]
    for tri in F:
        p = V[tri]
        n = np.cross(p[1] - p[0], p[2] - p[0])
        n = n / (np.linalg.norm(n) or 1.0)
        out.append(struct.pack("<12fH", *n, *p.ravel(), 0))
    Path(path).write_bytes(b"".join(out))


def write_ply(path, V, F) -> None:
    head = ["ply", "format ascii 1.0", "comment sandflow scenes/meshes/make_meshes.py",
            f"element vertex {len(V)}", "property float x", "property float y",
            "property float z", f"element face {len(F)}",
            "property list uchar int vertex_indices", "end_header"]
    body = [f"{x:.9g} {y:.9g} {z:.9g}" for x, y, z in V] + [f"3 {a} {b} {c}" for a, b, c in F]
    Path(path).write_text("\n".join(head + body) + "\n")


def sphere(radius: float = 1.0, segments: int = 32):
    """A UV sphere about the origin (revolved semicircle)."""
    t = np.linspace(-np.pi / 2, np.pi / 2, segments // 2 + 1)
    prof = np.stack([radius * np.cos(t), radius * np.sin(t)], 1)
    prof[0, 0] = prof[-1, 0] = 0.0
    return revolve(prof, segments)


def torus(major: float, minor: float, segments: int = 32, tube: int = 16):
    """A torus about the z axis."""
    t = 2 * np.pi * np.arange(tube) / tube
    return revolve(np.stack([major + minor * np.cos(t), minor * np.sin(t)], 1), segments)


BULB, NECK = 0.07, 0.02
"""The hourglass's inner radius in the bulbs and at the neck [m]."""


def hourglass(segments: int = 40):
    """An hourglass glass [m]: a closed shell of revolution, inner radius BULB in the bulbs
    and NECK at the neck, inner height 0.30 m from z = 0.03, walls 0.02 m thick, closed at
    both ends; axis z through the origin."""
    z = np.linspace(0.0, 0.30, 31)
    u = np.abs(z - 0.15) / 0.15                   # 0 at the neck, 1 at the ends
    r_in = NECK + (BULB - NECK) * np.sin(0.5 * np.pi * np.clip(u / 0.8, 0, 1)) ** 2
    wall = 0.02
    r_out = r_in + wall
    z0 = 0.03
    inner = [(r, z0 + zz) for r, zz in zip(r_in, z)]
    outer = [(r, z0 + zz) for r, zz in zip(r_out, z)]
    prof = ([(0.0, z0 - wall), (r_out[0], z0 - wall)] + outer[1:-1]
            + [(r_out[-1], z0 + 0.30 + wall), (0.0, z0 + 0.30 + wall), (0.0, z0 + 0.30)]
            + inner[::-1] + [(0.0, z0)])
    return revolve(prof, segments)


def hourglass_sand(segments: int = 40):
    """The sand of the hourglass's upper bulb: the bulb's inside from 0.03 m above the neck to
    0.04 m below the top, 3 mm inside the glass."""
    z = np.linspace(0.18, 0.26, 12)
    u = np.abs(z - 0.15) / 0.15
    r = NECK + (BULB - NECK) * np.sin(0.5 * np.pi * np.clip(u / 0.8, 0, 1)) ** 2 - 0.003
    prof = [(0.0, 0.03 + z[0])] + [(ri, 0.03 + zi) for ri, zi in zip(r, z)] \
        + [(0.0, 0.03 + z[-1])]
    return revolve(prof, segments)


def funnel(segments: int = 32):
    """A conical funnel [m]: a shell 0.03 m thick (across), inner radius 0.12 m at the top (z = 0.2)
    to 0.025 m at the spout (z = 0.06); open at both ends; axis z."""
    prof = [(0.025, 0.06), (0.055, 0.06), (0.15, 0.20), (0.12, 0.20)]
    return revolve(prof, segments)


def bucket(segments: int = 32):
    """A bucket [m]: radius 0.06 m outside, 0.08 m tall, walls and bottom 0.015 m thick, open top."""
    prof = [(0.0, 0.0), (0.06, 0.0), (0.06, 0.08), (0.045, 0.08), (0.045, 0.015), (0.0, 0.015)]
    return revolve(prof, segments)


def drum(segments: int = 48):
    """A drum ring [m]: inner radius 0.12 m, wall 0.025 m, depth 0.1 m (z from -0.05 to 0.05),
    open at both faces (the domain's walls close it); axis z."""
    return revolve([(0.12, -0.05), (0.145, -0.05), (0.145, 0.05), (0.12, 0.05)], segments)


def terrain(n: int = 25):
    """A terrain block [m] over [0, 0.6] x [0, 0.4]: two hills and a valley on a 2 cm base."""
    xs, ys = np.linspace(0, 0.6, n), np.linspace(0, 0.4, n)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    h = (0.03 + 0.07 * np.exp(-((X - 0.18) ** 2 + (Y - 0.2) ** 2) / 0.006)
         + 0.04 * np.exp(-((X - 0.45) ** 2 + (Y - 0.12) ** 2) / 0.004))
    return heightfield_block(xs, ys, h, bottom=0.0)


def main() -> None:
    write_obj(HERE / "hourglass.obj", *hourglass())
    write_obj(HERE / "hourglass_sand.obj", *hourglass_sand())
    write_stl(HERE / "funnel.stl", *funnel())
    write_ply(HERE / "bucket.ply", *bucket())
    write_obj(HERE / "drum.obj", *drum())
    write_ply(HERE / "terrain.ply", *terrain())
    write_stl(HERE / "sand_block.stl", *revolve([(0.0, 0.0), (0.06, 0.0), (0.06, 0.05),
                                                  (0.0, 0.05)], 24))
    for p in sorted(HERE.glob("*.*")):
        if p.suffix in (".obj", ".stl", ".ply"):
            print(f"{p.name}: {p.stat().st_size:,} bytes")


if __name__ == "__main__":
    main()
