"""Compiled loops of the particles' contact with the domain (``colliders.push_out``), apart from
``colliders``, which the scene parser imports without Numba."""
from __future__ import annotations

import numba as nb


@nb.njit(cache=True)
def push_into_domain(x, v, lo, hi):
    """In place, per particle and axis: x = clip(x, lo, hi[axis]); where x was below lo the
    velocity's negative component is set to 0, where above hi[axis] its positive one."""
    n, dim = x.shape
    for i in range(n):
        for a in range(dim):
            xa = x[i, a]
            if xa < lo:
                x[i, a] = lo
                if v[i, a] < 0.0:
                    v[i, a] = 0.0
            elif xa > hi[a]:
                x[i, a] = hi[a]
                if v[i, a] > 0.0:
                    v[i, a] = 0.0
