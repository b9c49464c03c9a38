"""MAC grid geometry and the classification of cells, faces and edges.

Layout (Goktekin et al. 2004, as in Narain's thesis §5.4): the domain [0, L_0] x ... x [0, L_{d-1}]
is cut into cells of size h. Scalars (phi, p, the diagonal deviatoric stresses s_ii) live at
cell centres, array shape ``shape``. Velocity component a lives on the faces normal to axis a,
array shape ``shape`` with entry a increased by one. The off-diagonal stress s_ab (a < b) lives on
the cell edges parallel to the remaining axes, i.e. node-aligned along a and b: array shape
``shape`` with entries a and b increased by one (in 2D these are the grid nodes).

Solids. Outside the domain is an implicit layer of solid "ghost" cells; cells inside static
colliders are solid too. A face between a fluid (non-solid) cell and a solid cell is a *wall
face*: no material crosses it, and it carries a normal-stress unknown of its own (the method
text's ghost cell with phi = 1, one per wall face). ``wall_plus[a]`` marks wall faces whose solid
side is in the +a direction (outward normal +e_a), ``wall_minus[a]`` those whose solid side is -a.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np


def pad_axis(arr: np.ndarray, axis: int, before: int = 1, after: int = 1, value=0) -> np.ndarray:
    """Pad ``arr`` along one axis with a constant (``np.pad``'s result, without its overhead)."""
    arr = np.asarray(arr)
    shape = list(arr.shape)
    shape[axis] += before + after
    out = np.full(shape, value, dtype=arr.dtype)
    index = [slice(None)] * arr.ndim
    index[axis] = slice(before, before + arr.shape[axis])
    out[tuple(index)] = arr
    return out


def axes_view(arr: np.ndarray, order) -> np.ndarray:
    """A view of a 2D or 3D grid array with 3 axes, arr's axes in ``order`` (a permutation of
    (0, 1, 2); a 2D array takes the order of its two axes from it and gets a trailing axis of
    1): the layout the compiled loops over chosen axes take."""
    if arr.ndim == 2:
        return (arr.T if order.index(1) < order.index(0) else arr)[:, :, None]
    return arr.transpose(order)


def axis_first(arr: np.ndarray, axis: int) -> np.ndarray:
    """``axes_view`` with ``axis`` first and the others in order."""
    return axes_view(arr, _AXIS_FIRST[axis])


_AXIS_FIRST = ((0, 1, 2), (1, 0, 2), (2, 0, 1))
"""Per axis, the transpose that puts it first and keeps the others in order (``np.moveaxis``'s,
without its overhead)."""


def take(arr: np.ndarray, axis: int, start: int | None, stop: int | None) -> np.ndarray:
    """``arr[..., start:stop, ...]`` along ``axis`` (a view)."""
    index = [slice(None)] * arr.ndim
    index[axis] = slice(start, stop)
    return arr[tuple(index)]


@dataclass(frozen=True)
class Grid:
    """A regular MAC grid over the box [0, size].

    shape: cells per axis.
    cell_size: h [m].
    """

    shape: tuple[int, ...]
    cell_size: float

    @property
    def dim(self) -> int:
        return len(self.shape)

    @property
    def size(self) -> np.ndarray:
        """Physical extent of the domain [m]."""
        return np.asarray(self.shape, dtype=float) * self.cell_size

    @property
    def cell_volume(self) -> float:
        """h^d [m^d] (m^2 per unit depth in 2D)."""
        return self.cell_size**self.dim

    def face_shape(self, axis: int) -> tuple[int, ...]:
        s = list(self.shape)
        s[axis] += 1
        return tuple(s)

    @property
    def edge_pairs(self) -> list[tuple[int, int]]:
        """Index pairs (a, b), a < b, of the off-diagonal stress components."""
        return [(a, b) for a in range(self.dim) for b in range(a + 1, self.dim)]

    def edge_shape(self, a: int, b: int) -> tuple[int, ...]:
        s = list(self.shape)
        s[a] += 1
        s[b] += 1
        return tuple(s)

    def cell_centres(self) -> np.ndarray:
        """Cell-centre coordinates, array of shape (*shape, d) [m]."""
        axes = [(np.arange(n) + 0.5) * self.cell_size for n in self.shape]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)


@dataclass
class SolidMask:
    """Which cells are solid, and the derived face and edge classification.

    solid: bool array over cells (static colliders); the ghost layer outside the domain is
    always solid and is not stored.
    """

    grid: Grid
    solid: np.ndarray = field(default=None)

    def __post_init__(self):
        if self.solid is None:
            self.solid = np.zeros(self.grid.shape, dtype=bool)
        self.solid = np.asarray(self.solid, dtype=bool)
        d = self.grid.dim
        self.fluid_face: list[np.ndarray] = []
        self.wall_plus: list[np.ndarray] = []
        self.wall_minus: list[np.ndarray] = []
        for a in range(d):
            padded = pad_axis(self.solid, a, value=True)
            left, right = take(padded, a, None, -1), take(padded, a, 1, None)
            self.fluid_face.append(~left & ~right)
            self.wall_plus.append(~left & right)
            self.wall_minus.append(left & ~right)

    @cached_property
    def wall_face(self) -> list[np.ndarray]:
        return [p | m for p, m in zip(self.wall_plus, self.wall_minus)]

    @cached_property
    def open_face(self) -> list[np.ndarray]:
        """Faces touching at least one fluid cell (interior or wall faces)."""
        return [f | w for f, w in zip(self.fluid_face, self.wall_face)]

    @cached_property
    def fluid_cell(self) -> np.ndarray:
        return ~self.solid
