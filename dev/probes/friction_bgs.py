"""Issue 14's probe of block Gauss-Seidel on the friction QP (captured final-pass QPs of
``benchmarks/friction_qps.py``), ordered along the load's path, by flux error to a tightly
solved reference (FISTA, cached next to the file as FILE.ref.npy by ``friction_admm.py``).

    PYTHONPATH=src .venv/bin/python dev/probes/friction_bgs.py runs/qps/qp_3d_10.npz [ORDERS] [SWEEPS]

The QP is min over x in K of f(x) = 1/2 |q_p + G x|^2 (K: n_balls balls |x_c| <= m_c of ball_k
components, then intervals |x_i| <= m_i). One block step minimises f exactly over one block
(a ball's k components, or one interval unknown) with the others fixed:
    y = argmin_{|y| <= m_c} 1/2 y^T H_c y + (g_c - H_c x_c)^T y,   H_c = G_c^T G_c, g_c = G_c^T r,
r = q_p + G x the current flux, then r += G_c (y - x_c). H_c's eigenvectors are computed once;
the ball-constrained minimiser is the trust-region subproblem's y = -(H_c + lam I)^-1 b with
lam >= 0 from the secular equation |y(lam)| = m_c (safeguarded Newton). A sweep visits every
block once, in the order given:
  natural  the unknowns' own order (cells C-ordered, then the wall unknowns);
  down     by height, top first (the load's path: the overburden reaches a cell from above);
  up       bottom first;
  sym      down then up (one sweep = two visits of every block; counted as 2 sweeps).
The question is the mesh dependence of the sweep count, against FISTA's iteration count to
the same flux error (``bench_friction_solvers.py``'s table in docs/method.md).

Findings (2026-12-21, main at 8f8f6ef, cone, the captured mid-collapse QPs): on the 3D column
of 10 cells (warm start flux error 4.6e-3; FISTA: 20 iterations to 1e-3, 320 to 1e-4) every
order reaches 1e-3 in 3 sweeps, then stalls: 6.9e-4 after 5 sweeps, 5.1e-4 after 100, 2.4e-4
after 300 (natural, down, up alike; sym and random slightly worse); the order along the load
makes no difference. On the column of 20 cells (FISTA: 80 to 1e-3, 1,280 to 1e-4) 28 sweeps to
1e-3 (9x the 10-cell count), 5.6e-4 after 100 and 3.0e-4 after 300; a sweep costs 0.9 ms / 7.9
ms (10 / 20 cells), about 2.5 FISTA iterations. Block Gauss-Seidel removes the local error
fast and leaves the same slowly converging global error FISTA does: not mesh-independent.
"""
from __future__ import annotations

import os
import sys
import time

import numba as nb
import numpy as np

sys.path.insert(0, "benchmarks")
sys.path.insert(0, ".")
from friction_qps import load  # noqa: E402
from dev.probes.friction_admm import reference  # noqa: E402

TARGETS = (1e-3, 1e-4, 1e-5)


def block_heights(qp: dict) -> np.ndarray:
    """Each unknown's height: the mean vertical coordinate (cells) of the faces its column
    reaches (face rows index the region's faces, axis 0's first, each axis C-ordered)."""
    grid = [int(v) for v in qp["grid"]]
    dim = len(grid)
    shapes = []
    for a in range(dim):
        s = list(grid)
        s[a] += 1
        shapes.append(tuple(s))
    sizes = np.array([int(np.prod(s)) for s in shapes])
    starts = np.concatenate([[0], np.cumsum(sizes)])
    rows = qp["rows"]
    z = np.empty(rows.size)
    for a in range(dim):
        sel = (rows >= starts[a]) & (rows < starts[a + 1])
        idx = np.unravel_index(rows[sel] - starts[a], shapes[a])
        vert = idx[dim - 1].astype(float)
        z[sel] = vert if a == dim - 1 else vert + 0.5
    gc = qp["G"].tocsc()
    counts = np.diff(gc.indptr)
    sums = np.add.reduceat(z[gc.indices], gc.indptr[:-1]) if gc.nnz else np.zeros(gc.shape[1])
    sums[counts == 0] = 0.0
    return sums / np.maximum(counts, 1)


def blocks(qp: dict):
    """(block start pointers, unknown indices) in the unknowns' own order: ball c is
    [c, c + n, .., c + (k-1) n], each interval unknown a block of one."""
    n, k = int(qp["n_balls"]), int(qp["ball_k"])
    total = qp["m"].size
    members, ptr = [], [0]
    for c in range(n):
        members.extend(c + j * n for j in range(k))
        ptr.append(len(members))
    for i in range(n * k, total):
        members.append(i)
        ptr.append(len(members))
    return np.array(ptr, dtype=np.int64), np.array(members, dtype=np.int64)


def block_eigen(gc, ptr, members):
    """Per block: H_c = G_c^T G_c's eigenvalues and eigenvectors, packed (offsets by k^2)."""
    nb_ = ptr.size - 1
    evals = np.zeros(members.size)
    evecs_ptr = np.zeros(nb_ + 1, dtype=np.int64)
    for b in range(nb_):
        k = ptr[b + 1] - ptr[b]
        evecs_ptr[b + 1] = evecs_ptr[b] + k * k
    evecs = np.zeros(evecs_ptr[-1])
    for b in range(nb_):
        cols = members[ptr[b]:ptr[b + 1]]
        sub = gc[:, cols]
        h = (sub.T @ sub).toarray()
        w, v = np.linalg.eigh(h)
        evals[ptr[b]:ptr[b + 1]] = np.maximum(w, 0.0)
        evecs[evecs_ptr[b]:evecs_ptr[b + 1]] = v.ravel()
    return evals, evecs, evecs_ptr


@nb.njit(cache=True)
def _sweep(order, ptr, members, cptr, cidx, cval, evals, evecs, eptr, m, x, r):
    """One block Gauss-Seidel sweep over the blocks in ``order`` (module docstring)."""
    b_vec = np.zeros(8)
    bp = np.zeros(8)
    y = np.zeros(8)
    for b in order:
        s, e = ptr[b], ptr[b + 1]
        k = e - s
        radius = m[members[s]]
        if radius <= 0.0:
            continue
        # g = G_c^T r, b = g - H x_c = Q (w' - diag(e) Q^T x_c) with w' = Q^T g
        for j in range(k):
            col = members[s + j]
            acc = 0.0
            for p in range(cptr[col], cptr[col + 1]):
                acc += cval[p] * r[cidx[p]]
            b_vec[j] = acc
        q0 = eptr[b]
        # rotate: bp = Q^T g - diag(ev) Q^T x_c
        for i in range(k):
            gi = 0.0
            xi = 0.0
            for j in range(k):
                qji = evecs[q0 + j * k + i]
                gi += qji * b_vec[j]
                xi += qji * x[members[s + j]]
            bp[i] = gi - evals[s + i] * xi
        if k == 1:
            hh = evals[s]
            if hh <= 0.0:
                continue
            ynew = -bp[0] / hh
            ynew = min(max(ynew, -radius), radius)
            # interval: Q is +-1
            val = ynew * evecs[q0]
            col = members[s]
            d = val - x[col]
            if d != 0.0:
                x[col] = val
                for p in range(cptr[col], cptr[col + 1]):
                    r[cidx[p]] += cval[p] * d
            continue
        emax = 0.0
        bnorm = 0.0
        for i in range(k):
            emax = max(emax, evals[s + i])
            bnorm += bp[i] * bp[i]
        bnorm = np.sqrt(bnorm)
        tiny = 1e-12 * max(emax, 1e-300)
        # unconstrained minimiser inside the ball?
        inside = True
        sq = 0.0
        for i in range(k):
            if evals[s + i] <= tiny:
                if abs(bp[i]) > 1e-14 * (bnorm + 1e-300):
                    inside = False
                y[i] = 0.0
            else:
                y[i] = -bp[i] / evals[s + i]
                sq += y[i] * y[i]
        if inside and sq <= radius * radius:
            pass
        else:
            lo = max(0.0, bnorm / radius - emax)
            hi = bnorm / radius + 1e-300
            lam = lo
            for _ in range(60):
                n2 = 0.0
                d3 = 0.0
                for i in range(k):
                    den = evals[s + i] + lam
                    if den <= 0.0:
                        den = 1e-300
                    n2 += (bp[i] / den) ** 2
                    d3 += bp[i] * bp[i] / den ** 3
                nrm = np.sqrt(n2)
                phi = 1.0 / radius - 1.0 / nrm
                if abs(phi) * radius < 1e-13:
                    break
                if phi < 0.0:
                    hi = lam
                else:
                    lo = lam
                dphi = -d3 / (nrm * n2)
                step = lam - phi / dphi if dphi != 0.0 else 0.5 * (lo + hi)
                if not (lo < step < hi):
                    step = 0.5 * (lo + hi)
                lam = step
            sq = 0.0
            for i in range(k):
                den = evals[s + i] + lam
                y[i] = -bp[i] / den if den > 0.0 else 0.0
                sq += y[i] * y[i]
            if sq > radius * radius:
                scale = radius / np.sqrt(sq)
                for i in range(k):
                    y[i] *= scale
        # back: x_c = Q y, update the flux
        for j in range(k):
            val = 0.0
            for i in range(k):
                val += evecs[q0 + j * k + i] * y[i]
            col = members[s + j]
            d = val - x[col]
            if d != 0.0:
                x[col] = val
                for p in range(cptr[col], cptr[col + 1]):
                    r[cidx[p]] += cval[p] * d


def run(qp, q_ref, order_name, sweeps, heights, ptr, members, gc, eig):
    evals, evecs, eptr = eig
    nblk = ptr.size - 1
    block_h = np.array([heights[members[ptr[b]]] for b in range(nblk)])
    if order_name == "natural":
        orders = [np.arange(nblk)]
    elif order_name == "down":
        orders = [np.argsort(-block_h, kind="stable")]
    elif order_name == "up":
        orders = [np.argsort(block_h, kind="stable")]
    elif order_name == "sym":
        down = np.argsort(-block_h, kind="stable")
        orders = [down, down[::-1]]
    elif order_name == "random":
        orders = [np.random.default_rng(0).permutation(nblk)]
    else:
        raise SystemExit(f"unknown order {order_name}")
    x = qp["x0"].copy()
    r = qp["q_p"] + qp["G"] @ x
    first, errors = {}, []
    t0 = time.perf_counter()
    done = 0
    while done < sweeps:
        for order in orders:
            _sweep(order.astype(np.int64), ptr, members, gc.indptr, gc.indices, gc.data,
                   evals, evecs, eptr, qp["m"], x, r)
            done += 1
            err = float(np.abs(r - q_ref).max())
            errors.append(err)
            for t in TARGETS:
                if t not in first and err <= t:
                    first[t] = done
    seconds = time.perf_counter() - t0
    f = 0.5 * float(r @ r)
    return first, errors, seconds / max(done, 1), f


def main(argv) -> int:
    path = argv[0]
    names = (argv[1] if len(argv) > 1 else "natural,down,up,sym").split(",")
    sweeps = int(argv[2]) if len(argv) > 2 else 200
    qp = load(path)
    x_ref = reference(path, qp, int(os.environ.get("REF_ITS", "40000")))
    q_ref = qp["q_p"] + qp["G"] @ x_ref
    f_ref = 0.5 * float(q_ref @ q_ref)
    gc = qp["G"].tocsc()
    gc.sort_indices()
    ptr, members = blocks(qp)
    t0 = time.perf_counter()
    eig = block_eigen(gc, ptr, members)
    heights = block_heights(qp)
    warm = float(np.abs(qp["q_p"] + qp["G"] @ qp["x0"] - q_ref).max())
    print(f"{path}: {qp['G'].shape[0]} faces, {qp['m'].size} unknowns ({int(qp['n_balls'])} "
          f"balls), warm start flux error {warm:.1e}, set-up {time.perf_counter() - t0:.1f} s")
    for name in names:
        first, errors, per_sweep, f = run(qp, q_ref, name, sweeps, heights, ptr, members, gc, eig)
        marks = [i for i in (1, 5, 10, 20, 50, 100, 200, 500, sweeps) if i <= len(errors)]
        print(f"{name}: first below {first}; flux error after "
              + " / ".join(f"{i}: {errors[i - 1]:.1e}" for i in marks)
              + f"; {per_sweep * 1e3:.2f} ms per sweep; f - f_ref {f - f_ref:.1e}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
