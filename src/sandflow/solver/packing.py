"""Packing several grid arrays into the single 1-D vector a QP solver works on."""
from __future__ import annotations

import numpy as np


class Packing:
    """Concatenation of arrays of fixed shapes into one vector, and back (views)."""

    def __init__(self, shapes):
        self.shapes = [tuple(s) for s in shapes]
        self.sizes = [int(np.prod(s)) for s in self.shapes]
        self.offsets = np.concatenate([[0], np.cumsum(self.sizes)]).astype(int)
        self.size = int(self.offsets[-1])

    def pack(self, arrays) -> np.ndarray:
        return np.concatenate([np.asarray(a, float).ravel() for a in arrays])

    def unpack(self, vec: np.ndarray) -> list[np.ndarray]:
        return [vec[o:o + n].reshape(s) for o, n, s in zip(self.offsets, self.sizes, self.shapes)]
