"""Single-linkage (distance-connectivity) clustering of LiDAR points (paper Sec. IV).

The partition is exactly that of ``scipy.cluster.hierarchy.fcluster(linkage(X,
"single"), t=cutoff, criterion="distance")``: two points share a cluster when a
chain of points joins them in which every hop has a Euclidean distance <= cutoff
(``<=`` is fcluster's tie rule). Distances are computed with the same
floating-point formula as ``scipy.spatial.distance.pdist``, ``sqrt((dx*dx +
dy*dy) + dz*dz)``, so ties at exactly the cutoff are decided identically.

Algorithm: one compiled path (numba), no N^2 distance matrix.

1. Points are binned into fine cubic cells of side ``h = cutoff / 2 * (1 +
   _CELL_SLACK)``. A fine cell's diagonal (0.87 cutoff) is below the cutoff, so
   every fine cell is a clique of the linkage graph: fine cells, not points,
   are the nodes of a union-find. Since ``cutoff / h < 2``, a pair within the
   cutoff lies in fine cells at most two apart per axis. Coarse cells are the
   2 x 2 x 2 blocks of fine cells (side just above the cutoff), so a linked
   pair lies in the same or neighbouring coarse cells. Points are ordered by
   (coarse cell, fine cell) with an LSD radix sort of integer keys.
2. Neighbouring coarse cells are found by a merge join of the sorted coarse
   keys with themselves shifted by the offset of each of the 5 forward rows
   (di, dj) of the 3 x 3 x 3 neighbourhood: sequential, no hashing, branch-free
   advance. A pair is kept only when the point bounding boxes of its two
   coarse cells are within the cutoff (in sparse clouds most are not).
3. Fine cells of one coarse cell are joined first; then, per neighbouring
   coarse pair, fine cell pairs in reach (one apart first, then two apart)
   whose point bounding boxes are within the cutoff. Two coarse cells of one
   point each are linked at once (their box test was pdist's own). Otherwise
   a pair is joined when some point pair is within the cutoff (points of one
   cell farther than the cutoff from the other's box skipped; the larger
   cell's distances counted in vectorised chunks, the first chunk with a link
   ends the search). A
   pair already in one component is skipped; so is a whole coarse pair whose
   two coarse cells are each one component (all fine cells one root) and
   already joined. Tests of dense fine cells two apart wait until all other
   candidates are done (by then they mostly share a component). Box gaps use
   the pdist formula on per-axis gaps: every floating-point step is monotone,
   so a gap above the cutoff proves every pair distance above it (exact
   pruning); comparisons use the largest double whose square root is <= the
   cutoff, which is exactly pdist's ``sqrt(...) <= cutoff``.

Cost: O(N) binning and radix passes, O(C) merge steps for C occupied coarse
cells, and point-pair tests only between fine cells not yet connected. Dense
close-range returns (hundreds of points per cell) cost less per point than
sparse clouds. The worst case is two dense, unconnected surfaces a little
farther apart than the cutoff (facing cells pass the box test and are decided
point by point).

Exactness of the binning: a computed cell boundary is off its ideal place by
at most about ``2.2e-16 * M`` (M the largest coordinate offset from the
cloud's minimum corner), while the clique and reach arguments above have a
margin of ``_CELL_SLACK`` of the cell side or more. The documented bounds keep
the rounding more than ten times below that margin: finite coordinates must
satisfy ``|x| <= COORD_MAX_M`` and ``|x| <= COORD_PER_CUTOFF_MAX * cutoff``
(ValueError otherwise). Where the integer key space of the padded grid would
not fit in int64 (clouds spread over more than about 1.6 million coarse cells
per axis), the fine cell indices of each axis are first compressed to their
ranks with gaps capped at 3 (differences below 3, the only ones that matter,
are kept exactly), which changes no result.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

COORD_MAX_M = 1.0e6
"""Largest accepted |coordinate|, m: 1000 km, far beyond any sensor range; past
it a finite row is a ValueError (it is a unit or frame error, not a return)."""
COORD_PER_CUTOFF_MAX = 1.0e12
"""Largest accepted |coordinate| / cutoff: keeps the rounding of the cell
binning (about 2.2e-16 of the coordinates, 4.4e-4 cutoff at this bound) more
than ten times below the cell slack (module docstring), so that the
partition stays exactly scipy's."""

_CELL_SLACK = 1e-2
"""Relative growth of the fine cell side above cutoff/2: keeps every linked
pair within two fine cells per axis despite rounding in the binning (bound in
the module docstring); 1 % larger cells cost nothing measurable."""
_KEY_SPACE_MAX = float(2**62)
"""Largest padded key space (cells) kept as plain int64 keys before the
per-axis cell indices are rank-compressed."""
_DEFER_PAIRS = 64
"""Point pairs (n_a * n_b) of two fine cells two apart above which their test
waits until all other candidate pairs are done: by then dense surfaces are
mostly one component and the test is skipped."""
_LINK_CHUNK = 64
"""Points of the inner cell whose distances :func:`_cells_linked` counts
together before it looks for a link (one vectorised pass)."""
_RADIX_BITS = 12
"""Widest digit of the LSD radix sort (4096 buckets: fits in L1 cache)."""

# Forward half of the 3 x 3 (di, dj) coarse neighbourhood: the own row (dk = +1
# only), then rows (0, 1) and (1, -1..1), each a run of dk in [-1, 1].
_ROW_DI = np.array([0, 0, 1, 1, 1], dtype=np.int64)
_ROW_DJ = np.array([0, 1, -1, 0, 1], dtype=np.int64)


def _fine_masks() -> np.ndarray:
    """Bit masks of the fine cells sb (0..7) of the coarse cell at offset ``code``
    (row r, dk: r * 3 + dk + 1) that are one apart (``[0]``) or two apart
    (``[1]``, Chebyshev, in fine cells) from fine cell sa: ``[far, code, sa]``.
    Fine cells three apart cannot hold a linked pair."""
    masks = np.zeros((2, 3 * _ROW_DI.size, 8), dtype=np.int64)
    bits = np.array([[(s >> 2) & 1, (s >> 1) & 1, s & 1] for s in range(8)])
    for r in range(_ROW_DI.size):
        for dk in (-1, 0, 1):
            coarse = 2 * np.array([_ROW_DI[r], _ROW_DJ[r], dk])
            reach = np.abs(coarse[None, None, :] + bits[None, :, :] - bits[:, None, :]).max(axis=2)
            for far, want in ((0, reach <= 1), (1, reach == 2)):
                masks[far, r * 3 + dk + 1] = (want * (1 << np.arange(8))[None, :]).sum(axis=1)
    return masks


_FINE_MASK = _fine_masks()


def cluster_points(points: np.ndarray, cutoff: float = 0.4) -> np.ndarray:
    """Single-linkage clustering with a distance cutoff (paper Sec. IV, d_ct).

    Parameters
    ----------
    points : ndarray, shape (N, 3)
        Points, any Cartesian frame (NED world in the pipeline), m. Rows
        containing NaN or inf are ignored. An empty array (shape (0, 3) or (0,))
        is an empty cloud.
    cutoff : float
        Linkage cutoff d_ct, m, > 0. Points closer than or exactly at the cutoff
        are linked (scipy fcluster ``criterion="distance"`` semantics).

    Returns
    -------
    ndarray, shape (N,), int64
        Cluster label per row: 0..K-1 numbered in order of each cluster's first
        row; -1 for rows with non-finite values.

    Raises
    ------
    ValueError
        If ``points`` is not (N, 3) (or empty), ``cutoff`` is not a positive
        finite number, or a finite coordinate exceeds ``COORD_MAX_M`` (1e6 m)
        or ``COORD_PER_CUTOFF_MAX`` (1e12) times the cutoff in magnitude.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.size == 0 and (pts.ndim == 1 or (pts.ndim == 2 and pts.shape[1] in (0, 3))):
        return np.zeros(pts.shape[0] if pts.ndim == 2 else 0, dtype=np.int64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
    cutoff = float(cutoff)
    if not np.isfinite(cutoff) or cutoff <= 0.0:
        raise ValueError(f"cutoff must be a positive finite distance, got {cutoff}")

    labels = np.full(pts.shape[0], -1, dtype=np.int64)
    # A flat reduction first: the per-row test is only needed with bad rows.
    if np.isfinite(pts).all():
        finite = slice(None)
        p = np.ascontiguousarray(pts)
    else:
        finite = np.isfinite(pts).all(axis=1)
        p = np.ascontiguousarray(pts[finite])
    if p.shape[0] == 0:
        return labels
    biggest = float(np.abs(p).max())
    if biggest > COORD_MAX_M:
        raise ValueError(
            f"points: |coordinate| {biggest!r} m exceeds the bound COORD_MAX_M = "
            f"{COORD_MAX_M:g} m (a unit or frame error?)"
        )
    if biggest > COORD_PER_CUTOFF_MAX * cutoff:
        raise ValueError(
            f"points: |coordinate| {biggest!r} m exceeds COORD_PER_CUTOFF_MAX = "
            f"{COORD_PER_CUTOFF_MAX:g} times the cutoff {cutoff:g} m (exact binning bound)"
        )
    if p.shape[0] >= 2**31:  # cell and pair indices are int32 in places
        raise ValueError(f"points: at most 2**31 - 1 finite rows, got {p.shape[0]}")
    labels[finite] = _single_linkage(p, cutoff, _squared_limit(cutoff))
    return labels


def _squared_limit(cutoff: float) -> float:
    """Largest double s with sqrt(s) <= cutoff (IEEE sqrt, correctly rounded).

    sqrt is monotone, so ``s <= _squared_limit(c)`` holds exactly when
    ``sqrt(s) <= c``: pdist's test without a square root per pair."""
    s = cutoff * cutoff
    while math.sqrt(s) > cutoff:
        s = math.nextafter(s, 0.0)
    while math.sqrt(math.nextafter(s, math.inf)) <= cutoff:
        s = math.nextafter(s, math.inf)
    return s


@njit(cache=True, inline="always")
def _find(parent: np.ndarray, a: int) -> int:
    """Root of node a, halving the path on the way."""
    while parent[a] != a:
        parent[a] = parent[parent[a]]
        a = parent[a]
    return a


@njit(cache=True, inline="always")
def _union(parent: np.ndarray, a: int, b: int, ra: int, rb: int) -> int:
    """Join the components of nodes a and b (roots ra != rb); returns the new
    root, the smaller of the two. a and b then point at it directly. A node's
    parent is never above the node (true of roots, of halved paths and of
    these links), so roots can be read in one pass in index order."""
    root = min(ra, rb)
    parent[max(ra, rb)] = root
    parent[a] = root
    parent[b] = root
    return root


@njit(cache=True)
def _radix_order(key: np.ndarray, n_keys: int):
    """Stable sort of non-negative int64 keys below ``n_keys``: (order, sorted keys)."""
    n = key.size
    bits = 1
    while bits < 63 and (1 << bits) < n_keys:  # 1 << 63 would wrap
        bits += 1
    passes = (bits + _RADIX_BITS - 1) // _RADIX_BITS
    width = (bits + passes - 1) // passes
    mask = (1 << width) - 1
    order = np.arange(n)
    k = key.copy()
    order2 = np.empty(n, dtype=np.int64)
    k2 = np.empty(n, dtype=np.int64)
    count = np.empty((1 << width) + 1, dtype=np.int64)
    shift = 0
    for _ in range(passes):
        count[:] = 0
        for i in range(n):
            count[((k[i] >> shift) & mask) + 1] += 1
        for d in range(1, count.size):
            count[d] += count[d - 1]
        for i in range(n):
            d = (k[i] >> shift) & mask
            pos = count[d]
            count[d] = pos + 1
            order2[pos] = order[i]
            k2[pos] = k[i]
        order, order2 = order2, order
        k, k2 = k2, k
        shift += width
    return order, k


@njit(cache=True)
def _cell_key(ci: int, cj: int, ck: int, s0: int, s1: int) -> int:
    """Sort key of fine cell (ci, cj, ck): padded coarse cell key * 8 + sub-cell."""
    coarse = ((ci >> 1) + 1) * s0 + ((cj >> 1) + 1) * s1 + (ck >> 1) + 1
    return coarse * 8 + ((ci & 1) << 2) + ((cj & 1) << 1) + (ck & 1)


@njit(cache=True)
def _compress_axis(idx: np.ndarray) -> int:
    """Replace cell indices by ranks with gaps capped at 3, in place; returns the
    largest new index. Differences below 3 are kept, larger ones stay >= 3."""
    # The radix sort already compiled for the cell keys (numba's own argsort
    # would add seconds of first-run compilation for a rare path).
    top = 0
    for t in range(idx.size):
        top = max(top, idx[t])
    o, _ = _radix_order(idx, top + 1)
    prev = idx[o[0]]
    cur = 0
    for t in range(o.size):
        v = idx[o[t]]
        if v != prev:
            cur += min(v - prev, 3)
            prev = v
        idx[o[t]] = cur
    return cur


@njit(cache=True)
def _boxes_near(box: np.ndarray, a: int, b: int, lim2: float) -> bool:
    """Are the point bounding boxes of fine cells a and b within the cutoff?

    The pdist formula on per-axis gaps: rounding is monotone, so a box gap
    above the cutoff proves every point pair distance above it (exact).
    ``lim2`` is :func:`_squared_limit` of the cutoff."""
    gx = max(box[b, 0] - box[a, 3], box[a, 0] - box[b, 3], 0.0)
    gy = max(box[b, 1] - box[a, 4], box[a, 1] - box[b, 4], 0.0)
    gz = max(box[b, 2] - box[a, 5], box[a, 2] - box[b, 5], 0.0)
    return gx * gx + gy * gy + gz * gz <= lim2


@njit(cache=True)
def _cells_linked(sx, sy, sz, start: np.ndarray, box: np.ndarray, a: int, b: int, lim2):
    """Is some point pair of fine cells a and b within the cutoff (pdist formula)?

    ``sx, sy, sz``: the sorted points' coordinates. The larger cell is the
    inner loop, counted in chunks of :data:`_LINK_CHUNK` points (an integer
    count vectorises, an early exit per pair does not); points of the outer
    cell farther than the cutoff from the inner one's box are skipped
    (exact, as in :func:`_boxes_near`); the first chunk with a pair in reach
    ends the search."""
    if start[a + 1] - start[a] > start[b + 1] - start[b]:
        a, b = b, a
    j0 = start[b]
    j1 = start[b + 1]
    for i in range(start[a], start[a + 1]):
        x, y, z = sx[i], sy[i], sz[i]
        gx = max(box[b, 0] - x, x - box[b, 3], 0.0)
        gy = max(box[b, 1] - y, y - box[b, 4], 0.0)
        gz = max(box[b, 2] - z, z - box[b, 5], 0.0)
        if gx * gx + gy * gy + gz * gz > lim2:
            continue
        for c0 in range(j0, j1, _LINK_CHUNK):
            n_in = 0
            for j in range(c0, min(c0 + _LINK_CHUNK, j1)):
                dx = x - sx[j]
                dy = y - sy[j]
                dz = z - sz[j]
                # Summation order of scipy's pdist kernel: ((dx^2 + dy^2) +
                # dz^2); <= lim2 is exactly sqrt(...) <= cutoff.
                n_in += dx * dx + dy * dy + dz * dz <= lim2
            if n_in > 0:
                return True
    return False


@njit(cache=True)
def _single_linkage(p: np.ndarray, cutoff: float, lim2: float) -> np.ndarray:
    """Labels (0..K-1, in order of first row) of a finite (N, 3) cloud;
    ``lim2`` is :func:`_squared_limit` of the cutoff."""
    n = p.shape[0]
    side = 0.5 * cutoff * (1.0 + _CELL_SLACK)
    lo = np.empty(3)
    hi = np.empty(3)
    # Plain loops, not the arrays' min/max: numba compiles its reductions on
    # first use (about a second of a fresh install's first run).
    for ax in range(3):
        lo[ax] = p[0, ax]
        hi[ax] = p[0, ax]
    for i in range(1, n):
        for ax in range(3):
            v = p[i, ax]
            lo[ax] = min(lo[ax], v)
            hi[ax] = max(hi[ax], v)

    # 1. Fine cell indices per axis; coarse cells are 2 x 2 x 2 fine cells,
    # padded by one coarse cell so that no neighbour offset wraps.
    top = np.empty(3, dtype=np.int64)
    space = 8.0
    for ax in range(3):
        top[ax] = int(math.floor((hi[ax] - lo[ax]) / side))
        space *= top[ax] // 2 + 3.0
    key = np.empty(n, dtype=np.int64)
    if space <= _KEY_SPACE_MAX:
        s1 = top[2] // 2 + 3
        s0 = (top[1] // 2 + 3) * s1
        for i in range(n):
            key[i] = _cell_key(
                int(math.floor((p[i, 0] - lo[0]) / side)),
                int(math.floor((p[i, 1] - lo[1]) / side)),
                int(math.floor((p[i, 2] - lo[2]) / side)),
                s0,
                s1,
            )
    else:
        idx = np.empty((3, n), dtype=np.int64)
        for i in range(n):
            for ax in range(3):
                idx[ax, i] = int(math.floor((p[i, ax] - lo[ax]) / side))
        space = 8.0
        for ax in range(3):
            top[ax] = _compress_axis(idx[ax])
            space *= top[ax] // 2 + 3.0
        if space > _KEY_SPACE_MAX:
            raise ValueError("points: cloud too large and too spread for the cell grid")
        s1 = top[2] // 2 + 3
        s0 = (top[1] // 2 + 3) * s1
        for i in range(n):
            key[i] = _cell_key(idx[0, i], idx[1, i], idx[2, i], s0, s1)
    # Exact key-space size (the float product above only guards overflow).
    order, skey = _radix_order(key, 8 * (top[0] // 2 + 3) * s0)

    # Fine cells (first sorted point, sub-cell code, point bounding box) and
    # coarse cells (first fine cell, key).
    n_fine = 1
    n_coarse = 1
    for t in range(1, n):
        if skey[t] != skey[t - 1]:
            n_fine += 1
            if skey[t] >> 3 != skey[t - 1] >> 3:
                n_coarse += 1
    start = np.empty(n_fine + 1, dtype=np.int64)
    fsub = np.empty(n_fine, dtype=np.int64)
    box = np.empty((n_fine, 6))
    cstart = np.empty(n_coarse + 1, dtype=np.int64)
    ckey = np.empty(n_coarse, dtype=np.int64)
    cell_of = np.empty(n, dtype=np.int64)
    sx = np.empty(n)
    sy = np.empty(n)
    sz = np.empty(n)
    f = -1
    c = -1
    for t in range(n):
        i = order[t]
        if t == 0 or skey[t] != skey[t - 1]:
            f += 1
            start[f] = t
            fsub[f] = skey[t] & 7
            if t == 0 or skey[t] >> 3 != skey[t - 1] >> 3:
                c += 1
                cstart[c] = f
                ckey[c] = skey[t] >> 3
            for ax in range(3):
                box[f, ax] = p[i, ax]
                box[f, 3 + ax] = p[i, ax]
        cell_of[i] = f
        sx[t] = p[i, 0]
        sy[t] = p[i, 1]
        sz[t] = p[i, 2]
        for ax in range(3):
            v = p[i, ax]
            box[f, ax] = min(box[f, ax], v)
            box[f, 3 + ax] = max(box[f, 3 + ax], v)
    start[n_fine] = n
    cstart[n_coarse] = n_fine
    # Point bounding boxes of the coarse cells.
    cbox = np.empty((n_coarse, 6))
    for c in range(n_coarse):
        f0 = cstart[c]
        for ax in range(6):
            cbox[c, ax] = box[f0, ax]
        for f in range(f0 + 1, cstart[c + 1]):
            for ax in range(3):
                cbox[c, ax] = min(cbox[c, ax], box[f, ax])
                cbox[c, 3 + ax] = max(cbox[c, 3 + ax], box[f, 3 + ax])

    # 2. Neighbouring coarse cell pairs whose boxes are within the cutoff:
    # merge join of the sorted coarse keys with themselves shifted by each
    # forward row's offset. The advance is branch-free and candidates are
    # written unconditionally (counted only when in the window and near): the
    # sparse case is bound by this loop (in sparse clouds most neighbouring
    # coarse cells are farther apart than the cutoff).
    # At most 13 forward neighbours per coarse cell (untouched capacity is free).
    pair_a = np.empty(13 * n_coarse, dtype=np.int32)
    pair_b = np.empty(13 * n_coarse, dtype=np.int32)
    pair_d = np.empty(13 * n_coarse, dtype=np.int8)
    n_pairs = 0
    win_a = np.empty(n_coarse + 1, dtype=np.int64)
    win_q = np.empty(n_coarse + 1, dtype=np.int64)
    for r in range(_ROW_DI.size):
        off = _ROW_DI[r] * s0 + _ROW_DJ[r] * s1
        d_lo = 1 if r == 0 else -1
        width = 1 - d_lo
        a = 0
        q = 0
        m = 0
        while a < n_coarse and q < n_coarse:
            x = ckey[a] + off + d_lo
            y = ckey[q]
            behind = y < x
            win_a[m] = a
            win_q[m] = q
            m += (not behind) & (y - x <= width)
            q += behind
            a += 1 - behind
        for t in range(m):
            a = win_a[t]
            x = ckey[a] + off + d_lo
            q = win_q[t]
            while q < n_coarse and ckey[q] - x <= width:
                pair_a[n_pairs] = a
                pair_b[n_pairs] = q
                pair_d[n_pairs] = r * 3 + ckey[q] - x + d_lo + 1
                n_pairs += _boxes_near(cbox, a, q, lim2)
                q += 1

    # 3. Union-find over fine cells (cliques): fine cells one apart first (within
    # a coarse cell, then across coarse pairs), then two apart, which by then
    # mostly share a component and are skipped.
    parent = np.arange(n_fine)
    for c in range(n_coarse):
        for fa in range(cstart[c], cstart[c + 1]):
            ra = _find(parent, fa)
            for fb in range(fa + 1, cstart[c + 1]):
                if not _boxes_near(box, fa, fb, lim2):
                    continue
                rb = _find(parent, fb)
                if ra != rb and _cells_linked(sx, sy, sz, start, box, fa, fb, lim2):
                    ra = _union(parent, fa, fb, ra, rb)
    # A coarse cell all of whose fine cells share a root is "unified" (uni =
    # one of them): a pair of unified coarse cells in one component is
    # skipped whole, and one link joins it whole.
    uni = np.empty(n_coarse, dtype=np.int64)
    for c in range(n_coarse):
        f0 = cstart[c]
        r0 = _find(parent, f0)
        uni[c] = f0
        for f in range(f0 + 1, cstart[c + 1]):
            if _find(parent, f) != r0:
                uni[c] = -1
                break
    cand_a = np.empty(128, dtype=np.int64)
    cand_b = np.empty(128, dtype=np.int64)
    def_a = np.empty(16, dtype=np.int64)  # grows by doubling (tests reach it)
    def_b = np.empty(16, dtype=np.int64)
    n_def = 0
    for t in range(n_pairs):
        a = pair_a[t]
        b = pair_b[t]
        fa = cstart[a]
        fb = cstart[b]
        if (cstart[a + 1] - fa == 1 and cstart[b + 1] - fb == 1
                and start[fa + 1] - start[fa] == 1 and start[fb + 1] - start[fb] == 1):
            # Two single points: their boxes are the points, and the box
            # test that kept the pair is then pdist's own (|g| = |d|, the
            # same sum): linked.
            ra = _find(parent, fa)
            rb = _find(parent, fb)
            if ra != rb:
                _union(parent, fa, fb, ra, rb)
            continue
        whole = uni[a] >= 0 and uni[b] >= 0
        several = (cstart[a + 1] - cstart[a]) * (cstart[b + 1] - cstart[b]) > 1
        if several and whole and _find(parent, uni[a]) == _find(parent, uni[b]):
            continue
        # Fine cell pairs in reach and with boxes within the cutoff, kept
        # branch-free (in sparse clouds both outcomes are coin flips, and a
        # mispredicted branch costs more than the test): those one apart
        # (from 0), then those two apart (from 64), then joined in that order.
        # A pair of single fine cells costs no find unless its boxes are near.
        code = pair_d[t]
        m_near = 0
        m_far = 64
        for fa in range(cstart[a], cstart[a + 1]):
            near_mask = _FINE_MASK[0, code, fsub[fa]]
            far_mask = _FINE_MASK[1, code, fsub[fa]]
            for fb in range(cstart[b], cstart[b + 1]):
                close = _boxes_near(box, fa, fb, lim2)
                bit = fsub[fb]
                cand_a[m_near] = fa
                cand_b[m_near] = fb
                m_near += ((near_mask >> bit) & 1) * close
                cand_a[m_far] = fa
                cand_b[m_far] = fb
                m_far += ((far_mask >> bit) & 1) * close
        for j in range(m_near + m_far - 64):
            k = j if j < m_near else j - m_near + 64
            fa = cand_a[k]
            fb = cand_b[k]
            ra = _find(parent, fa)
            rb = _find(parent, fb)
            if ra == rb:
                continue
            if k >= 64 and (start[fa + 1] - start[fa]) * (start[fb + 1] - start[fb]) > _DEFER_PAIRS:
                # Dense cells two apart: test after every cheaper link is in.
                if n_def == def_a.size:
                    def_a = np.concatenate((def_a, def_a))
                    def_b = np.concatenate((def_b, def_b))
                def_a[n_def] = fa
                def_b[n_def] = fb
                n_def += 1
            elif _cells_linked(sx, sy, sz, start, box, fa, fb, lim2):
                _union(parent, fa, fb, ra, rb)
                if whole:
                    break
    for t in range(n_def):
        ra = _find(parent, def_a[t])
        rb = _find(parent, def_b[t])
        if ra != rb and _cells_linked(sx, sy, sz, start, box, def_a[t], def_b[t], lim2):
            _union(parent, def_a[t], def_b[t], ra, rb)

    # Roots in one pass (a parent never follows its child: see _union), then
    # labels in order of each cluster's first row.
    for f in range(n_fine):
        parent[f] = parent[parent[f]]
    lab_of_root = np.full(n_fine, -1, dtype=np.int64)
    out = np.empty(n, dtype=np.int64)
    n_lab = 0
    for i in range(n):
        r = parent[cell_of[i]]
        if lab_of_root[r] < 0:
            lab_of_root[r] = n_lab
            n_lab += 1
        out[i] = lab_of_root[r]
    return out
