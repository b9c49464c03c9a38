"""Pressure: the unilateral incompressibility QP (method text eqs. 5.6-5.13).

In scaled units p_hat = p dt^2 / (rho_max h^2) the face flux of volume fraction after the
update is  q = q_known - D1 p_hat  (q in volume fraction x cells per step, see ``operators``),
and the predicted volume fraction is phi_next = phi - div(q). The pressure solves

    minimise  F(p) = 1/2 p^T A1 p + b1^T p    subject to  p >= 0,
    A1 = D1^T D1,   b1 = (1 - phi - (D1^T q_known)_cells,  -(D1^T q_known)_walls),

whose KKT conditions are the complementarity p >= 0, 1 - phi_next >= 0, p (1 - phi_next) = 0 on
cells and, on each wall face (the method text's ghost cell with phi = 1), p_wall >= 0, no flux
into the wall, p_wall * flux = 0. Unknowns on solid cells and off the walls are fixed to 0.
"""
from __future__ import annotations

import numpy as np

from .grid import SolidMask
from .operator_kernels import (face_classes, pressure_apply_2d, pressure_apply_3d,
                               pressure_grad_adjoint_axis, pressure_grad_axis)
from .grid import axis_first
from .operators import grad, grad_adjoint
from .packing import Packing
from .pressure_multigrid import SWEEPS, ActiveSetMultigrid
from .qp import QPResult, mprgp
from .qp_kernels import NO_COUPLING, mprgp_pressure


class PressureProblem:
    """The pressure QP on one solid mask (matrix-free, constant coefficients)."""

    def __init__(self, mask: SolidMask, walls: bool = True):
        self.mask = mask
        self.walls = walls
        grid = mask.grid
        shapes = [grid.shape] + ([grid.face_shape(a) for a in range(grid.dim)] if walls else [])
        self.packing = Packing(shapes)
        upper = [np.where(mask.solid, 0.0, np.inf)]
        if walls:
            upper += [np.where(w, np.inf, 0.0) for w in mask.wall_face]
        self.upper = self.packing.pack(upper)
        self.lower = np.zeros(self.packing.size)
        # the solvers work on the entries that can be non-zero (upper > 0): fixed ones (solid
        # cells, and the faces of the wall layout that are not walls: most of it) are 0
        self.variable = np.flatnonzero(self.upper > self.lower)
        self._lower_v = np.ascontiguousarray(self.lower[self.variable])
        self._upper_v = np.ascontiguousarray(self.upper[self.variable])
        self.norm_A = 4.0 * grid.dim   # graph Laplacian of maximum degree 2d
        # Numba kernel for apply_A (2D / 3D); other dimensions use the NumPy reference
        self._kernel = {2: pressure_apply_2d, 3: pressure_apply_3d}.get(grid.dim)
        self._kernel_args = (*face_classes(mask, walls), walls)
        # the same for the compiled solver (``qp_kernels.mprgp_pressure``): shape (nx, ny, nz),
        # nz = 0 in 2D, and the face classes flattened
        classes = [c.ravel() for c in self._kernel_args[:-1]]
        if grid.dim == 2:
            classes.append(np.zeros(0, dtype=np.int8))
        self._flat_args = ((tuple(int(n) for n in grid.shape) + (0,))[:3], *classes, walls)
        self._multigrid = None      # ``solve_multigrid``'s ActiveSetMultigrid, made on first use

    @property
    def layouts(self) -> list[tuple[int, ...]]:
        """Per packed part, the axes on which it is node-aligned (``Region.crop``): () for the
        cells, (a,) for the wall faces normal to a."""
        return [()] + ([(a,) for a in range(self.mask.grid.dim)] if self.walls else [])

    def unpack(self, vec):
        parts = self.packing.unpack(vec)
        return (parts[0], parts[1:]) if self.walls else (parts[0], None)

    def grad(self, vec) -> list[np.ndarray]:
        """D1 vec on the faces: ``operators.grad``, by compiled loops in 2D and 3D
        (``operator_kernels.pressure_grad_axis``; the same values, up to the sign of zeros)."""
        if self._kernel is None:
            return self.grad_reference(vec)
        cell, wall = self.unpack(np.ascontiguousarray(vec, dtype=np.float64))
        classes = self._kernel_args[:-1]
        out = []
        for a in range(self.mask.grid.dim):
            g = np.empty(self.mask.grid.face_shape(a))
            pressure_grad_axis(axis_first(cell, a), axis_first(wall[a] if self.walls else g, a),
                               axis_first(classes[a], a), self.walls, axis_first(g, a))
            out.append(g)
        return out

    def grad_adjoint(self, faces) -> np.ndarray:
        """D1^T of a face field, packed: ``operators.grad_adjoint``, by compiled loops in 2D and
        3D (``operator_kernels.pressure_grad_adjoint_axis``; the same values, up to the sign of
        zeros)."""
        if self._kernel is None:
            return self.grad_adjoint_reference(faces)
        out = np.zeros(self.packing.size)
        parts = self.packing.unpack(out)
        classes = self._kernel_args[:-1]
        for a in range(self.mask.grid.dim):
            g = np.ascontiguousarray(faces[a], dtype=np.float64)
            wall = parts[1 + a] if self.walls else g
            pressure_grad_adjoint_axis(axis_first(g, a), axis_first(classes[a], a), self.walls,
                                       axis_first(parts[0], a), axis_first(wall, a))
        return out

    def grad_reference(self, vec) -> list[np.ndarray]:
        """``grad`` by the NumPy operator (``operators.grad``; the tests' reference)."""
        cell, wall = self.unpack(vec)
        return grad(self.mask, cell, wall, walls=self.walls)

    def grad_adjoint_reference(self, faces) -> np.ndarray:
        """``grad_adjoint`` by the NumPy operator (``operators.grad_adjoint``)."""
        out = grad_adjoint(self.mask, faces, walls=self.walls)
        return self.packing.pack([out[0], *out[1]]) if self.walls else out.ravel()

    def face_rows(self, axis: int, idx: np.ndarray):
        """Rows of D1 for the faces ``idx`` (flat indices into the faces normal to ``axis``):
        (cols, coefs), int64 and float arrays of shape (len(idx), 2) with
        (D1 v)_f = coefs[f, 0] v[cols[f, 0]] + coefs[f, 1] v[cols[f, 1]] for packed v
        (+ the cell or wall unknown on the face's high side, - the one on its low side;
        coefficients 0 on closed faces, see ``operators.grad``)."""
        mask, grid = self.mask, self.mask.grid
        idx = np.asarray(idx, dtype=np.int64)
        I = np.unravel_index(idx, grid.face_shape(axis))
        n = grid.shape[axis]
        high = tuple(np.minimum(c, n - 1) if k == axis else c for k, c in enumerate(I))
        low = tuple(np.maximum(c - 1, 0) if k == axis else c for k, c in enumerate(I))
        cell_hi = np.ravel_multi_index(high, grid.shape)
        cell_lo = np.ravel_multi_index(low, grid.shape)
        interior = mask.fluid_face[axis].ravel()[idx]
        if self.walls:
            plus, minus = mask.wall_plus[axis].ravel()[idx], mask.wall_minus[axis].ravel()[idx]
            wall = self.packing.offsets[1 + axis] + idx
        else:
            plus = minus = np.zeros(idx.size, dtype=bool)
            wall = np.zeros(idx.size, dtype=np.int64)
        cols = np.zeros((idx.size, 2), dtype=np.int64)
        cols[:, 0] = np.where(plus, wall, cell_hi)
        cols[:, 1] = np.where(minus, wall, cell_lo)
        on = (interior | plus | minus).astype(float)
        return cols, np.stack([on, -on], axis=1)

    def apply_A(self, vec: np.ndarray) -> np.ndarray:
        """A1 vec = D1^T D1 vec (Numba kernel; same result as ``apply_A_reference``)."""
        if self._kernel is None:
            return self.apply_A_reference(vec)
        return self._kernel(np.ascontiguousarray(vec, dtype=np.float64), *self._kernel_args)

    def apply_A_reference(self, vec: np.ndarray) -> np.ndarray:
        """A1 vec composed from the NumPy operators (the definition; used by the tests)."""
        return self.grad_adjoint_reference(self.grad_reference(vec))

    def _full(self, x_variable) -> np.ndarray:
        x = np.zeros(self.packing.size)
        x[self.variable] = x_variable
        return x

    def solve_python(self, apply, norm, b, x0, *, tol, rtol=0.0, max_iter) -> QPResult:
        """``qp.mprgp`` on min 1/2 p^T A p + b^T p, lower <= p <= upper, over the variable
        entries only (the fixed ones are 0 at every feasible point, so it is the same problem);
        apply: the full A (A1, or A1 plus a coupling term), norm: an upper bound of ||A||."""
        var = self.variable

        def apply_variable(v):
            return apply(self._full(v))[var]
        res = mprgp(apply_variable, np.asarray(b)[var], self._lower_v, self._upper_v,
                    np.asarray(x0)[var], tol=tol, rtol=rtol, max_iter=max_iter, norm_A=norm)
        return QPResult(x=self._full(res.x), iterations=res.iterations, matvecs=res.matvecs,
                        residual=res.residual, converged=res.converged)

    def solve_multigrid(self, b, x0, *, tol, rtol=0.0, max_iter, sweeps=SWEEPS) -> QPResult:
        """``solve_compiled`` (no coupling) warm-started by the active-set multigrid solve
        (``pressure_multigrid.ActiveSetMultigrid``, its conjugate gradients stopped at half the
        tolerance): MPRGP then stops on the same KKT residual, max(tol, rtol * the residual at
        x0). The result's iterations and matvecs count both solvers' (a multigrid CG iteration
        is one product and one V-cycle; sweeps: the V-cycle's smoothing sweeps)."""
        if self._multigrid is None:
            self._multigrid = ActiveSetMultigrid(self)
        mg = self._multigrid
        x_mg, tol_used = mg.solve(b, x0, tol=tol, rtol=rtol, sweeps=sweeps)
        res = self.solve_compiled(b, x_mg, tol=tol_used, max_iter=max_iter)
        return QPResult(x=res.x, iterations=res.iterations + mg.stats["cg_iterations"],
                        matvecs=res.matvecs + mg.stats["products"], residual=res.residual,
                        converged=res.converged)

    def solve_compiled(self, b, x0, *, tol, rtol=0.0, max_iter, coupled=None) -> QPResult:
        """``solve_python`` with A = A1 (plus the coupling term ``coupled``, a
        ``coupling.CoupledTerm``, when given) as one compiled loop (``qp_kernels.mprgp_pressure``:
        the same steps and iterates; expansion step 1.9 / (norm_A + coupled.norm))."""
        var = self.variable
        if coupled is None:
            cp, norm = NO_COUPLING, self.norm_A
        else:
            cp = coupled.kernel_arrays()
            norm = self.norm_A + coupled.norm
        shape, c0, c1, c2, walls = self._flat_args
        x, it, matvecs, res, tol_used = mprgp_pressure(
            shape, c0, c1, c2, walls, coupled is not None, cp, var, self.packing.size,
            np.ascontiguousarray(np.asarray(b)[var], dtype=np.float64), self._lower_v,
            self._upper_v, np.ascontiguousarray(np.asarray(x0)[var], dtype=np.float64),
            float(tol), float(rtol), int(max_iter), 1.9 / norm)
        return QPResult(x=self._full(x), iterations=int(it), matvecs=int(matvecs),
                        residual=float(res), converged=bool(res <= tol_used))

    def rhs(self, phi: np.ndarray, q_known: list[np.ndarray]) -> np.ndarray:
        """b1 = 1 - phi* on cells (phi* predicted with q_known), -flux into the wall on walls."""
        c = -self.grad_adjoint(q_known)
        c[: phi.size] += 1.0 - phi.ravel()
        return c

    def solve(self, phi, q_known, x0, *, tol, rtol=0.0, max_iter, coupled=None,
              multigrid=False, mg_sweeps=SWEEPS):
        """Returns (QPResult, total face flux q = q_known - (1 + E) D1 p).

        coupled: optional rigid-body coupling term (``coupling.CoupledTerm``, kind "p"): its
        D1^T E D1 is added to A1 by a fused kernel, and the step bound is norm_A + coupled.norm,
        an upper bound of lambda_max(A1) (proved in ``CoupledTerm``). rtol: relative tolerance
        of an inexact solve (see ``qp``). multigrid: warm-start MPRGP with the active-set
        multigrid solve (``solve_multigrid``, its V-cycle smoothed by ``mg_sweeps`` sweeps;
        without a coupling term, in 2D and 3D)."""
        b = self.rhs(phi, q_known)
        if multigrid and coupled is None and self._kernel is not None:
            res = self.solve_multigrid(b, x0, tol=tol, rtol=rtol, max_iter=max_iter,
                                       sweeps=mg_sweeps)
        elif self._kernel is not None:
            res = self.solve_compiled(b, x0, tol=tol, rtol=rtol, max_iter=max_iter,
                                      coupled=coupled)
        else:
            if coupled is None:
                apply, norm = self.apply_A, self.norm_A
            else:
                def apply(v):
                    return coupled.apply_into(v, self.apply_A(v))
                norm = self.norm_A + coupled.norm
            res = self.solve_python(apply, norm, b, x0, tol=tol, rtol=rtol, max_iter=max_iter)
        gp = self.grad(res.x)
        if coupled is not None:
            gp = [g + e for g, e in zip(gp, coupled.faces(gp))]
        return res, [qk - g for qk, g in zip(q_known, gp)]
