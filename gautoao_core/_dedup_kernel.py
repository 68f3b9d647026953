"""Numba kernel behind :func:`gautoao_core.masks.pairwise_intersections` (imported lazily)."""

from __future__ import annotations

import numpy as np
from numba import njit, prange

_M1 = np.uint64(0x5555555555555555)
_M2 = np.uint64(0x3333333333333333)
_M4 = np.uint64(0x0F0F0F0F0F0F0F0F)
_H01 = np.uint64(0x0101010101010101)


@njit(inline="always", cache=True)
def _popcount(x):  # SWAR popcount of one uint64 word
    x = x - ((x >> np.uint64(1)) & _M1)
    x = (x & _M2) + ((x >> np.uint64(2)) & _M2)
    x = (x + (x >> np.uint64(4))) & _M4
    return (x * _H01) >> np.uint64(56)


@njit(parallel=True, cache=True)
def pairwise_popcount(words, r0, r1, w0, w1):
    """int64 (M, M) common set bits of ``words`` uint64 (M, H, Wwords).

    r0/r1: first/past-last row with a set bit per mask; w0/w1: the same for word columns.
    """
    m = words.shape[0]
    out = np.zeros((m, m), np.int64)
    for i in prange(m):
        for j in range(i, m):
            total = 0
            # only rows and words inside both masks' bounding boxes can hold common pixels
            for r in range(max(r0[i], r0[j]), min(r1[i], r1[j])):
                for w in range(max(w0[i], w0[j]), min(w1[i], w1[j])):
                    total += _popcount(words[i, r, w] & words[j, r, w])
            out[i, j] = total
            out[j, i] = total
    return out
