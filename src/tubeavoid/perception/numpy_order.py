"""Sums and means formed in numpy's own order, for compiled kernels (numba).

A compiled pass that replaces a numpy reduction must add in numpy's order to
give the same bits (the onboard pipeline's results are reproduced exactly by
its replays, ``benchmarks/bench_scan.py``). numpy 2's orders, checked by
``tests/unit/test_perception_numpy_order.py``:

* ``numpy.sum`` of a contiguous run (and ``mean`` along a contiguous axis):
  pairwise, :func:`pairwise_sum`;
* ``numpy.add.reduceat`` over a contiguous run: its first value plus the
  pairwise sum of the rest, :func:`reduceat_sum`;
* ``mean(axis=0)`` of a C-contiguous (N, 3) array: row after row,
  :func:`centred`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["block_sum", "centred", "pairwise_sum", "reduceat_sum"]


@njit(cache=True)
def block_sum(a: np.ndarray, lo: int, n: int) -> float:
    """numpy's sum of a block of at most 128 values ``a[lo:lo + n]``: in 8
    accumulators, then the rest in turn."""
    if n < 8:
        res = 0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r = np.empty(8)
    for j in range(8):
        r[j] = a[lo + j]
    i = 8
    m = n - n % 8
    while i < m:
        for j in range(8):
            r[j] += a[lo + i + j]
        i += 8
    res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(cache=True)
def pairwise_sum(a: np.ndarray, lo: int, n: int) -> float:
    """``numpy.sum`` of ``a[lo:lo + n]`` (contiguous float64) in numpy's own
    order, so bit for bit equal: blocks of at most 128 (:func:`block_sum`),
    longer runs halved (the first half a multiple of 8) and the two sums
    added. numpy recurses; this walks the same tree with an explicit stack
    (a recursive numba function cannot be cached)."""
    if n <= 128:
        return block_sum(a, lo, n)
    s_lo = np.empty(64, dtype=np.int64)
    s_n = np.empty(64, dtype=np.int64)
    s_left = np.empty(64)
    s_right = np.zeros(64, dtype=np.bool_)  # the left half is summed: on the right one
    top = 0
    s_lo[0], s_n[0] = lo, n
    while True:
        cl, cn = s_lo[top], s_n[top]
        if cn > 128 and not s_right[top]:
            n2 = cn // 2
            n2 -= n2 % 8
            top += 1
            s_lo[top], s_n[top], s_right[top] = cl, n2, False
            continue
        v = block_sum(a, cl, cn)
        # Hand the sum up: a left half waits for its right one, a right
        # half completes its parent.
        top -= 1
        while top >= 0:
            if not s_right[top]:
                s_left[top], s_right[top] = v, True
                n2 = s_n[top] // 2
                n2 -= n2 % 8
                s_lo[top + 1], s_n[top + 1], s_right[top + 1] = s_lo[top] + n2, s_n[top] - n2, False
                top += 1
                break
            v = s_left[top] + v
            top -= 1
        if top < 0:
            return v


@njit(cache=True)
def reduceat_sum(a: np.ndarray, lo: int, n: int) -> float:
    """``numpy.add.reduceat`` of the run ``a[lo:lo + n]`` (n >= 1, contiguous
    float64): its first value plus the pairwise sum of the rest."""
    return a[lo] + pairwise_sum(a, lo + 1, n - 1)


@njit(cache=True)
def centred(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(points - m, m)`` with ``m = points.mean(axis=0)`` of an (N, 3) array
    (N >= 1), bit for bit: numpy adds the rows in turn, then divides by N."""
    n = points.shape[0]
    m = np.empty(3)
    for k in range(3):
        m[k] = points[0, k]
    for i in range(1, n):
        for k in range(3):
            m[k] += points[i, k]
    for k in range(3):
        m[k] /= n
    d = np.empty((n, 3))
    for i in range(n):
        for k in range(3):
            d[i, k] = points[i, k] - m[k]
    return d, m
