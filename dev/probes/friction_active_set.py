"""Issue 14's probe of where FISTA's friction error lives, on captured 3D final-pass QPs
(``benchmarks/friction_qps.py``), against a tightly solved reference.

    PYTHONPATH=src .venv/bin/python dev/probes/friction_active_set.py runs/qps/qp_3d_10.npz
    MODE=twolevel PYTHONPATH=src .venv/bin/python dev/probes/friction_active_set.py FILE

Environment: ITS (FISTA iteration counts to look at, "30 320 1280"), REF_ITS (reference
iterations, 40000; the reference is cached next to FILE as FILE.ref.npy), MODE ("where":
active set and error location, the default; "twolevel": FISTA cycles with a coarse step),
NU (FISTA iterations per cycle, 20), CYCLES (12), TANGENT (1: the coarse step moves every ball
in its tangent space with the curvature |g| / m; 0: only the balls inside their bound), MARGIN
(how close to its bound a ball counts as at it, 0.05), LAM (the coarse system's Tikhonov
term, 1e-6).

"where" prints, for the reference: the fraction of balls at their bound (|x_c| >= 0.999 m_c),
per layer of cells from the floor; for FISTA after each ITS count: the flux error (inf- and
2-norm), the share of the error's energy in 2 x 2 x 2 block means (smoothness; white noise
gives 1/8), the share per layer of faces from the floor, and how many balls' at-bound state
differs from the reference's.

"twolevel" alternates NU FISTA iterations with a Galerkin coarse step on 2 x 2 x 2 aggregates
of the balls' components (piecewise constant deviators; the wall edges' intervals stay out):
min 1/2 |r + G P d|^2 + LAM/2 |d|^2 solved exactly (splu), P restricted to the balls inside
their bound (TANGENT=0) or projected on each at-bound ball's tangent plane with the curvature
term (TANGENT=1), then a projected backtracking line search on the QP's energy.

Findings (session 11, main at e4eb060, cone; docs/method.md, "Friction's convergence in flux"):
98.4% / 98.1% of the balls are at their bound mid-collapse (columns 10 / 20), 99.7% at the start
(column 20); after the step's own 615 iterations only 36 of 15,555 balls differ from the
reference's set at the start. The error sits at the floor (64% / 55% of its energy in the two
lowest layers of faces after 30 / 320 iterations, column 10 mid-collapse) and is only mildly
smooth (27-29% in block means once at 1e-4). The two-level cycle changes the flux error by at
most 3% per coarse step and, restarting FISTA's momentum each cycle, ends worse than plain FISTA
(6.4e-4 after 240 iterations against 3.5e-4 after 160).
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spl

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from bench_friction_solvers import fista  # noqa: E402
from friction_qps import load  # noqa: E402


def _face_layout(qp):
    grid = tuple(int(v) for v in qp["grid"])
    shapes = []
    for a in range(len(grid)):
        s = list(grid)
        s[a] += 1
        shapes.append(tuple(s))
    offsets = np.concatenate([[0], np.cumsum([int(np.prod(s)) for s in shapes])])
    return grid, shapes, offsets


def face_fields(qp, values):
    """The per-row values (the captured faces) as one array per axis, 0 on faces not captured."""
    _, shapes, off = _face_layout(qp)
    rows, out = qp["rows"], []
    for a, shape in enumerate(shapes):
        f = np.zeros(int(np.prod(shape)))
        sel = (rows >= off[a]) & (rows < off[a + 1])
        f[rows[sel] - off[a]] = values[sel]
        out.append(f.reshape(shape))
    return out


def ball_cells(qp):
    """Each ball's cell (integer index in the region): the mean of the centres of the faces its
    columns reach (its own six faces and their neighbours' shears, symmetric about the cell)."""
    _, shapes, off = _face_layout(qp)
    rows, dim = qp["rows"], len(shapes)
    centre = np.zeros((rows.size, dim))
    for a, shape in enumerate(shapes):
        sel = (rows >= off[a]) & (rows < off[a + 1])
        idx = np.array(np.unravel_index(rows[sel] - off[a], shape)).T + 0.5
        idx[:, a] -= 0.5
        centre[sel] = idx
    g = qp["G"].tocsc()
    n_balls = int(qp["n_balls"])
    cells = np.array([centre[g.indices[g.indptr[c]:g.indptr[c + 1]]].mean(0)
                      for c in range(n_balls)])
    return np.floor(cells).astype(int)


def balls(qp, x):
    nb, k = int(qp["n_balls"]), int(qp["ball_k"])
    return np.stack([x[j * nb:(j + 1) * nb] for j in range(k)])


def energy(qp, x):
    r = qp["q_p"] + qp["G"] @ x
    return 0.5 * float(r @ r)


def project(qp, x):
    nb, k, m = int(qp["n_balls"]), int(qp["ball_k"]), qp["m"]
    b = balls(qp, x)
    n = np.sqrt((b * b).sum(0))
    b = b * np.where(n > m[:nb], m[:nb] / np.maximum(n, 1e-300), 1.0)
    return np.concatenate([b.ravel(), np.clip(x[k * nb:], -m[k * nb:], m[k * nb:])])


def reference(path, qp):
    cached = Path(str(path) + ".ref.npy")
    if cached.exists():
        return np.load(cached)
    x, it, kkt, _ = fista(qp, qp["x0"], int(os.environ.get("REF_ITS", 40000)), tol=1e-11)
    print(f"  reference: {it} iterations, KKT {kkt:.1e}")
    np.save(cached, x)
    return x


def where(path, its):
    qp = load(path)
    x_ref = reference(path, qp)
    q_ref = qp["q_p"] + qp["G"] @ x_ref
    nb, m = int(qp["n_balls"]), qp["m"]
    z = ball_cells(qp)[:, -1]
    at_ref = np.sqrt((balls(qp, x_ref) ** 2).sum(0)) >= 0.999 * m[:nb]
    print(f"{path}: {m.size} unknowns, {nb} balls; at their bound at the reference "
          f"{at_ref.mean():.3f}; by layer " +
          " ".join(f"{at_ref[z == k].mean():.2f}" for k in range(6) if np.any(z == k)))
    for n in its:
        x, it, kkt, _ = fista(qp, qp["x0"], n)
        err = qp["q_p"] + qp["G"] @ x - q_ref
        fields = face_fields(qp, err)
        total = block = 0.0
        layers = np.zeros(max(f.shape[-1] for f in fields))
        for f in fields:
            even = f[tuple(slice(0, (d // 2) * 2) for d in f.shape)]
            means = even.reshape([v for d in even.shape for v in (d // 2, 2)]).mean(
                axis=tuple(range(1, 2 * f.ndim, 2)))
            total += float((even ** 2).sum())
            block += float((means ** 2).sum()) * 2 ** f.ndim
            layer = (f ** 2).sum(axis=tuple(range(f.ndim - 1)))
            layers[:layer.size] += layer
        at = np.sqrt((balls(qp, x) ** 2).sum(0)) >= 0.999 * m[:nb]
        print(f"  {it} iterations: flux error inf {np.abs(err).max():.2e}, 2-norm "
              f"{np.linalg.norm(err):.2e} (KKT {kkt:.1e}); block means hold "
              f"{block / total:.2f} of its energy; by face layer from the floor " +
              " ".join(f"{v / layers.sum():.2f}" for v in layers[:8]) +
              f"; balls whose at-bound state differs from the reference: {(at != at_ref).sum()}")


def _aggregates(qp, block=2):
    _, agg = np.unique(ball_cells(qp) // block, axis=0, return_inverse=True)
    return agg.ravel(), int(agg.max()) + 1


def _prolongation(qp, x, agg, n_agg, margin, tangent):
    """Ball c's components from its aggregate's (identity), truncated (TANGENT=0: at-bound balls
    dropped) or projected on the tangent plane of an at-bound ball (TANGENT=1)."""
    nb, k, m = int(qp["n_balls"]), int(qp["ball_k"]), qp["m"]
    b = balls(qp, x)
    norm = np.sqrt((b * b).sum(0))
    at = norm >= (1 - margin) * m[:nb]
    n = b / np.maximum(norm, 1e-300)
    rows, cols, vals = [], [], []
    for i in range(k):
        for j in range(k):
            if tangent:
                v = float(i == j) - np.where(at, n[i] * n[j], 0.0)
            else:
                v = np.where(at, 0.0, float(i == j))
            rows.append(np.arange(nb) + i * nb)
            cols.append(agg + j * n_agg)
            vals.append(v)
    p = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(m.size, k * n_agg))
    p.eliminate_zeros()
    return p, at, n


def coarse_step(qp, x, agg, n_agg, margin, lam, tangent):
    nb, k, m, g_op = int(qp["n_balls"]), int(qp["ball_k"]), qp["m"], qp["G"]
    p, at, n = _prolongation(qp, x, agg, n_agg, margin, tangent)
    r = qp["q_p"] + g_op @ x
    grad = g_op.T @ r
    curv = np.where(at, np.maximum(0.0, -(balls(qp, grad) * n).sum(0)) / np.maximum(m[:nb], 1e-300),
                    0.0) if tangent else np.zeros(nb)
    curvature = sp.diags(np.concatenate([np.tile(curv, k), np.zeros(m.size - k * nb)]))
    gp = (g_op @ p).tocsc()
    keep = np.flatnonzero(np.asarray(abs(gp).sum(0)).ravel() > 0)
    gp, p = gp[:, keep], p[:, keep]
    a = (gp.T @ gp + p.T @ curvature @ p + lam * sp.identity(keep.size)).tocsc()
    d = p @ spl.spsolve(a, -(p.T @ grad))
    e0 = 0.5 * float(r @ r)
    for t in 0.5 ** np.arange(7):
        x_new = project(qp, x + t * d)
        if energy(qp, x_new) < e0:
            return x_new, t, 1 - at.mean()
    return x, 0.0, 1 - at.mean()


def twolevel(path):
    qp = load(path)
    q_ref = qp["q_p"] + qp["G"] @ reference(path, qp)
    nu, cycles = int(os.environ.get("NU", 20)), int(os.environ.get("CYCLES", 12))
    margin, lam = float(os.environ.get("MARGIN", 0.05)), float(os.environ.get("LAM", 1e-6))
    tangent = os.environ.get("TANGENT", "1") == "1"
    agg, n_agg = _aggregates(qp)
    x, total = qp["x0"].copy(), 0
    print(f"{path}: {n_agg} aggregates, {'tangent' if tangent else 'inside only'}")
    for cycle in range(cycles):
        x, it, kkt, _ = fista(qp, x, nu)
        total += it
        before = np.abs(qp["q_p"] + qp["G"] @ x - q_ref).max()
        x, t, inside = coarse_step(qp, x, agg, n_agg, margin, lam, tangent)
        after = np.abs(qp["q_p"] + qp["G"] @ x - q_ref).max()
        print(f"  cycle {cycle}: {total} FISTA iterations, flux error {before:.2e} -> "
              f"{after:.2e} by the coarse step (t {t:.3g}; balls inside {inside:.2f})")


def main(argv):
    mode = os.environ.get("MODE", "where")
    its = [int(v) for v in os.environ.get("ITS", "30 320 1280").split()]
    for path in argv:
        where(path, its) if mode == "where" else twolevel(path)


if __name__ == "__main__":
    main(sys.argv[1:])
