"""Splitting a large cluster (a wall, a pole, a building) into parts of bounded size.

A single bounding sphere around a 12 m pole or a 30 m wall is a huge obstacle
that the tube and its peers must avoid as a whole. :func:`split_cluster` cuts
such a cluster into parts whose points all lie within ``max_radius_m`` of the
part's centroid, so that each part gets a bounding sphere of bounded radius
(:func:`tubeavoid.perception.bound_point_sets`) and no new guidance law is
needed.

Recursive bisection, deterministic: a part whose radius about its centroid
exceeds ``max_radius_m`` is cut by the plane normal to its principal axis
(largest covariance eigenvector) through the middle of its extent along that
axis, so an elongated part is cut across its length into pieces of about
equal extent; if that leaves fewer than ``min_points`` on one side the cut is
at the median instead. A part that cannot be cut without a side below
``min_points`` is kept as it is (its radius may then exceed the bound; that
needs fewer than ``2 min_points`` points spread over more than
``2 max_radius_m``, i.e. a very sparse cluster).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from tubeavoid.perception.clustering import _radix_order

__all__ = ["group_rows", "part_geometry", "part_radii", "split_cluster", "voxel_centroids"]


def _radius(p: np.ndarray) -> float:
    q = p - p.mean(axis=0)
    return float(np.sqrt(np.max(np.einsum("ij,ij->i", q, q))))


def split_cluster(points: np.ndarray, max_radius_m: float, min_points: int = 1) -> list[np.ndarray]:
    """Cut a cluster into parts whose points lie within ``max_radius_m`` of their centroid.

    Parameters
    ----------
    points : array_like, shape (N, 3)
        The cluster's points, NED world frame, m.
    max_radius_m : float
        Largest distance from a part's centroid to its points, m (> 0).
    min_points : int
        Smallest part produced by a cut (>= 1); match the perception's
        ``min_cluster_points`` so that no part is dropped as too small.

    Returns
    -------
    list of ndarray of int
        Indices into ``points`` of each part, ascending within a part, the
        parts in order of their first index; the parts are disjoint and cover
        every point. One part (all indices) when the cluster is already within
        the bound. The arrays are views of one index array.

    Raises
    ------
    ValueError
        If ``points`` is not (N, 3) or not finite, ``max_radius_m`` is not
        positive, or ``min_points`` is not an integer >= 1.
    """
    p = np.ascontiguousarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {p.shape}")
    if not max_radius_m > 0.0:
        raise ValueError(f"max_radius_m must be > 0, got {max_radius_m!r}")
    if isinstance(min_points, bool) or not isinstance(min_points, int) or min_points < 1:
        raise ValueError(f"min_points must be an integer >= 1, got {min_points!r}")
    if p.shape[0] == 0:
        return []
    if not np.isfinite(p).all():
        raise ValueError("points must be finite")
    perm, starts = _split_segments(p, float(max_radius_m) ** 2, min_points)
    return [perm[starts[k]:starts[k + 1]] for k in range(starts.size - 1)]


@njit(cache=True)
def _stable_argsort(v: np.ndarray) -> np.ndarray:
    """Indices that sort ``v`` (float64), ties in index order: numpy's
    ``argsort(kind="stable")`` for values without NaN (a bottom-up merge sort;
    compiles in a fraction of numba's own mergesort's second)."""
    n = v.size
    a = np.arange(n)
    b = np.empty(n, dtype=np.int64)
    width = 1
    while width < n:
        for lo in range(0, n, 2 * width):
            mid = min(lo + width, n)
            hi = min(lo + 2 * width, n)
            i, j = lo, mid
            for t in range(lo, hi):
                if i < mid and (j >= hi or v[a[i]] <= v[a[j]]):
                    b[t] = a[i]
                    i += 1
                else:
                    b[t] = a[j]
                    j += 1
        a, b = b, a
        width *= 2
    return a


@njit(cache=True)
def part_geometry(points: np.ndarray, rows: np.ndarray, starts: np.ndarray,
                  centre_points: np.ndarray, centre_rows: np.ndarray,
                  centre_starts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centre, centroid and extent of each part, bit for bit as numpy's means
    and ``einsum("ij,ij->i")`` norms give them.

    Parameters
    ----------
    points : ndarray, shape (N, 3)
        The cluster's points, NED, m (float64, C order, as ``centre_points``;
        the index arrays int64).
    rows, starts : ndarray of int
        Part k is ``points[rows[starts[k]:starts[k + 1]]]`` (ascending rows).
    centre_points : ndarray, shape (M, 3)
        Points whose mean is a part's centre, NED, m (``points`` itself, or
        the voxel centroids the part was split on).
    centre_rows, centre_starts : ndarray of int
        Part k's centre is the mean of
        ``centre_points[centre_rows[centre_starts[k]:centre_starts[k + 1]]]``.

    Returns
    -------
    centres : ndarray, shape (K, 3)
        NED, m.
    centroids : ndarray, shape (K, 3)
        Mean of each part's points, NED, m.
    extents : ndarray, shape (K,)
        Largest distance from the centre to a point of the part, m.
    """
    n_parts = starts.size - 1
    centres = np.empty((n_parts, 3))
    centroids = np.empty((n_parts, 3))
    extents = np.empty(n_parts)
    for k in range(n_parts):
        c0, c1, c2 = _rows_mean(centre_points, centre_rows, centre_starts[k], centre_starts[k + 1])
        centres[k, 0], centres[k, 1], centres[k, 2] = c0, c1, c2
        centroids[k, 0], centroids[k, 1], centroids[k, 2] = _rows_mean(
            points, rows, starts[k], starts[k + 1])
        extents[k] = math.sqrt(_rows_max_sq(points, rows, starts[k], starts[k + 1], c0, c1, c2))
    return centres, centroids, extents


@njit(cache=True, inline="always")
def _rows_mean(p: np.ndarray, idx: np.ndarray, lo: int, hi: int) -> tuple[float, float, float]:
    """Mean of the rows ``p[idx[lo:hi]]`` (hi > lo) as numpy's ``mean(axis=0)``
    forms it: row after row from the first, then divided by the count."""
    i0 = idx[lo]
    c0, c1, c2 = p[i0, 0], p[i0, 1], p[i0, 2]
    for t in range(lo + 1, hi):
        i = idx[t]
        c0 += p[i, 0]
        c1 += p[i, 1]
        c2 += p[i, 2]
    m = hi - lo
    return c0 / m, c1 / m, c2 / m


@njit(cache=True, inline="always")
def _rows_max_sq(p: np.ndarray, idx: np.ndarray, lo: int, hi: int,
                 c0: float, c1: float, c2: float) -> float:
    """Largest squared distance from (c0, c1, c2) of the rows ``p[idx[lo:hi]]``,
    each summed in the order of ``einsum("ij,ij->i")``: (dx^2 + dz^2) + dy^2."""
    r2 = 0.0
    for t in range(lo, hi):
        i = idx[t]
        dx, dy, dz = p[i, 0] - c0, p[i, 1] - c1, p[i, 2] - c2
        r2 = max(r2, (dx * dx + dz * dz) + dy * dy)
    return r2


@njit(cache=True)
def _split_segments(p: np.ndarray, max_r2: float, min_points: int):
    """:func:`split_cluster`'s bisection, compiled: (index array, part starts).

    Each part is a segment of the index array, ascending; the segments are in
    order of their first index. The arithmetic is numpy's where its order is
    fixed (centroids row after row, squared norms in the order of
    ``einsum("ij,ij->i")``, ``(dx^2 + dz^2) + dy^2``);
    the covariance and the projection on its principal axis are sums in row
    order (numpy's BLAS may fuse or reorder them, depending on the machine).
    Their values can then differ from numpy's by an ulp. That moves a cut for
    points tied with it to about 1e-15 m (a lattice, a vertical pole's rings),
    flips the side of points exactly on it when LAPACK returns the axis with
    the other sign, and turns the axis itself when the two largest
    eigenvalues are (nearly) equal: the bound holds either way, but the parts
    differ. Recorded flights' clusters: 2 of 3,211 split differently."""
    n = p.shape[0]
    perm = np.arange(n)
    tmp = np.empty(n, dtype=np.int64)
    s = np.empty(n)
    st_lo = np.empty(n + 1, dtype=np.int64)
    st_hi = np.empty(n + 1, dtype=np.int64)
    out_lo = np.empty(n, dtype=np.int64)
    out_hi = np.empty(n, dtype=np.int64)
    g = np.empty((3, 3))
    n_out = 0
    st_lo[0] = 0
    st_hi[0] = n
    top = 1
    while top > 0:
        top -= 1
        lo = st_lo[top]
        hi = st_hi[top]
        m = hi - lo
        c0, c1, c2 = _rows_mean(p, perm, lo, hi)
        r2 = _rows_max_sq(p, perm, lo, hi, c0, c1, c2)
        if m < 2 * min_points or r2 <= max_r2:
            out_lo[n_out] = lo
            out_hi[n_out] = hi
            n_out += 1
            continue
        g[:, :] = 0.0
        for t in range(lo, hi):
            i = perm[t]
            dx, dy, dz = p[i, 0] - c0, p[i, 1] - c1, p[i, 2] - c2
            g[0, 0] += dx * dx
            g[0, 1] += dx * dy
            g[0, 2] += dx * dz
            g[1, 1] += dy * dy
            g[1, 2] += dy * dz
            g[2, 2] += dz * dz
        g[1, 0] = g[0, 1]
        g[2, 0] = g[0, 2]
        g[2, 1] = g[1, 2]
        _, vecs = np.linalg.eigh(g)
        a0, a1, a2 = vecs[0, 2], vecs[1, 2], vecs[2, 2]  # the principal axis
        s_lo = np.inf
        s_hi = -np.inf
        for t in range(lo, hi):
            i = perm[t]
            v = (p[i, 0] - c0) * a0 + (p[i, 1] - c1) * a1 + (p[i, 2] - c2) * a2
            s[t] = v
            s_lo = min(s_lo, v)
            s_hi = max(s_hi, v)
        mid = 0.5 * (s_lo + s_hi)
        k = 0
        for t in range(lo, hi):
            k += s[t] < mid
        # Stable partition: the left side (s < mid), then the right, each in
        # ascending index order; at the median instead if a side is too small.
        n_left = 0
        if k < min_points or m - k < min_points:
            order = _stable_argsort(s[lo:hi])
            left = np.zeros(m, dtype=np.bool_)
            for t in range(m // 2):
                left[order[t]] = True
            for t in range(m):
                if left[t]:
                    tmp[lo + n_left] = perm[lo + t]
                    n_left += 1
            n_right = n_left
            for t in range(m):
                if not left[t]:
                    tmp[lo + n_right] = perm[lo + t]
                    n_right += 1
        else:
            for t in range(lo, hi):
                if s[t] < mid:
                    tmp[lo + n_left] = perm[t]
                    n_left += 1
            n_right = n_left
            for t in range(lo, hi):
                if not s[t] < mid:
                    tmp[lo + n_right] = perm[t]
                    n_right += 1
        for t in range(lo, hi):
            perm[t] = tmp[t]
        # The right side waits, the left goes first (as a stack of parts).
        st_lo[top] = lo + n_left
        st_hi[top] = hi
        st_lo[top + 1] = lo
        st_hi[top + 1] = lo + n_left
        top += 2
    # Parts in order of their first (smallest) index.
    first = np.empty(n_out, dtype=np.int64)
    for j in range(n_out):
        first[j] = perm[out_lo[j]]
    rank, _ = _radix_order(first, n)  # distinct indices below n
    out = np.empty(n, dtype=np.int64)
    starts = np.empty(n_out + 1, dtype=np.int64)
    pos = 0
    for r in range(n_out):
        j = rank[r]
        starts[r] = pos
        for t in range(out_lo[j], out_hi[j]):
            out[pos] = perm[t]
            pos += 1
    starts[n_out] = pos
    return out, starts


def part_radii(points: np.ndarray, parts: list[np.ndarray]) -> np.ndarray:
    """Largest distance from each part's centroid to its points, m.

    Parameters
    ----------
    points : array_like, shape (N, 3)
        NED, m.
    parts : list of ndarray of int
        As returned by :func:`split_cluster`.

    Returns
    -------
    ndarray, shape (len(parts),)
    """
    p = np.asarray(points, dtype=float)
    return np.array([_radius(p[i]) for i in parts])


def voxel_centroids(
    points: np.ndarray, voxel_m: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centroids of the occupied cubic voxels of a point set.

    Parameters
    ----------
    points : ndarray, shape (N, 3)
        Points, NED world frame, m (N >= 1).
    voxel_m : float
        Voxel edge, m (> 0); the grid starts at the points' minimum corner.

    Returns
    -------
    reps : ndarray, shape (M, 3)
        Centroid of each occupied voxel, NED, m, in ascending voxel key order.
    inverse : ndarray, shape (N,)
        Voxel (row of ``reps``) of each point.
    counts : ndarray, shape (M,)
        Points per voxel.

    Raises
    ------
    ValueError
        If ``points`` is empty or not (N, 3), not finite, ``voxel_m`` is not
        positive, or an axis spans 2**61 voxels or more.
    """
    p = np.ascontiguousarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] == 0:
        raise ValueError(f"points must have shape (N, 3) with N >= 1, got {p.shape}")
    if not voxel_m > 0.0:
        raise ValueError(f"voxel_m must be > 0, got {voxel_m!r}")
    return _voxel_centroids(p, float(voxel_m))


@njit(cache=True)
def _voxel_centroids(p: np.ndarray, voxel_m: float):
    """:func:`voxel_centroids`, compiled, bit for bit numpy's former
    ``floor((p - min) / voxel)`` keys, ``unique`` ranks and ``bincount`` sums
    (each voxel's points added in row order, then divided by their count).
    The keys are ordered by the clustering's stable radix sort."""
    n = p.shape[0]
    lo = np.empty(3)
    hi = np.empty(3)
    for k in range(3):
        lo[k] = p[0, k]
        hi[k] = p[0, k]
    finite = True
    for i in range(n):
        for k in range(3):
            v = p[i, k]
            finite &= math.isfinite(v)
            lo[k] = min(lo[k], v)
            hi[k] = max(hi[k], v)
    if not finite:
        raise ValueError("points must be finite")
    for k in range(3):
        if (hi[k] - lo[k]) / voxel_m >= 2.0**61:
            raise ValueError("points: too many voxels per axis for int64 cell indices")
    cells = np.empty((n, 3), dtype=np.int64)
    span = np.zeros(3, dtype=np.int64)
    for i in range(n):
        for k in range(3):
            c = np.int64(np.floor((p[i, k] - lo[k]) / voxel_m))
            cells[i, k] = c
            span[k] = max(span[k], c + 1)
    key = np.empty(n, dtype=np.int64)
    for i in range(n):
        key[i] = (cells[i, 0] * span[1] + cells[i, 1]) * span[2] + cells[i, 2]
    if float(span[0]) * float(span[1]) * float(span[2]) < 2.0**62:
        order, skey = _radix_order(key, span[0] * span[1] * span[2])
    else:
        # A key space beyond int64 (a cloud spread over more than about 2e6
        # voxels per axis): the same order, lexicographic in (x, y, z) cells,
        # by stable sorts on z, then y, then x; the keys only mark the groups.
        order = np.arange(n)
        for k in (2, 1, 0):
            o, _ = _radix_order(np.ascontiguousarray(cells[order, k]), span[k])
            order = order[o]
        skey = np.empty(n, dtype=np.int64)
        g = 0
        for t in range(n):
            if t > 0:
                i, j = order[t], order[t - 1]
                g += (cells[i, 0] != cells[j, 0]) | (cells[i, 1] != cells[j, 1]) | (
                    cells[i, 2] != cells[j, 2])
            skey[t] = g
    inverse = np.empty(n, dtype=np.int64)
    m = 0
    for t in range(n):
        if t > 0 and skey[t] != skey[t - 1]:
            m += 1
        inverse[order[t]] = m
    m += 1
    reps = np.zeros((m, 3))
    counts = np.zeros(m, dtype=np.int64)
    for i in range(n):
        j = inverse[i]
        counts[j] += 1
        for k in range(3):
            reps[j, k] += p[i, k]
    for j in range(m):
        for k in range(3):
            reps[j, k] /= counts[j]
    return reps, inverse, counts


@njit(cache=True)
def group_rows(group_of: np.ndarray, n_groups: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows of each group, ascending: (row indices, group starts).

    Parameters
    ----------
    group_of : ndarray of int, shape (N,)
        Group (0 .. n_groups - 1) of each row.
    n_groups : int
        Number of groups.

    Returns
    -------
    rows : ndarray of int, shape (N,)
        Row indices, group after group, ascending within a group.
    starts : ndarray of int, shape (n_groups + 1,)
        Group g is ``rows[starts[g]:starts[g + 1]]``.
    """
    starts = np.zeros(n_groups + 1, dtype=np.int64)
    for i in range(group_of.size):
        starts[group_of[i] + 1] += 1
    for g in range(n_groups):
        starts[g + 1] += starts[g]
    pos = starts[:-1].copy()
    rows = np.empty(group_of.size, dtype=np.int64)
    for i in range(group_of.size):
        g = group_of[i]
        rows[pos[g]] = i
        pos[g] += 1
    return rows, starts
