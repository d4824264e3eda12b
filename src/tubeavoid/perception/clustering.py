"""Single-linkage (distance-connectivity) clustering of LiDAR points (paper Sec. IV).

The partition is exactly that of ``scipy.cluster.hierarchy.fcluster(linkage(X,
"single"), t=cutoff, criterion="distance")``: two points share a cluster when a
chain of points joins them in which every hop has a Euclidean distance <= cutoff
(``<=`` is fcluster's tie rule). Distances are computed with the same
floating-point formula as ``scipy.spatial.distance.pdist``, so ties at exactly
the cutoff are decided identically.

No N^2 distance matrix is formed. Two exact strategies, chosen by density:

* sparse clouds: ``cKDTree.query_pairs`` on the points, then connected
  components of the pair graph;
* dense clouds (LiDAR returns on a surface put tens to hundreds of points within
  the cutoff of each point, so the pair count, not N, would dominate): points
  are binned into cubic cells of side slightly below ``cutoff / sqrt(3)``, so
  every cell is a clique of the graph and is contracted to one node. Cells at
  most two apart per axis (the only ones that can hold a linked pair) are joined
  when their representative points are within the cutoff; only the cell pairs
  still in different components after that cheap pass are tested point by
  point. Skipping a cell pair whose cells are already connected cannot change
  the components, so the result is exact.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

_CELL_SLACK = 1e-6
"""Relative shrink of the cell side below cutoff/sqrt(3): keeps every in-cell
distance strictly below the cutoff despite rounding in the binning."""
_PAIR_INFLATE = 1e-9
"""Relative inflation of kd-tree search radii; candidates are then filtered by
the exact pdist formula."""
_EXHAUSTIVE_CHUNK = 1_000_000
"""Point pairs evaluated at once in the point-by-point pass (bounds memory)."""
_FILTERED_PAIR_MIN = 16_384
"""Point pairs of a cell pair from which its points are first narrowed to those
near the other cell's bounding box (dense close-range returns: cells of
hundreds of points, of which only a face layer can link)."""
_LOOKUP_TABLE_MAX = 1 << 23
"""Largest padded cell-key space (entries) for which a dense lookup table is built."""
_UNION_FIND_ROUNDS = 40
"""Hook-and-shortcut rounds before handing over to scipy's connected_components."""

_DENSE_POINTS_PER_CLIQUE = 1.5
"""Mean points per occupied clique cell from which the contraction is used;
sparser clouds use the plain cell list (all point pairs in adjacent cells)."""
_CELL_LIST_MAX_PAIRS_PER_POINT = 64
"""Candidate pairs per point above which the cell list gives way to contraction."""


def _half_rows(reach: int) -> list[tuple[int, int, int, int]]:
    """Rows (di, dj, dk_min, dk_max) of the lexicographically positive half of
    the neighbourhood {-reach..reach}^3: each row is a contiguous run of keys."""
    rows = [(0, 0, 1, reach)]
    rows += [(0, dj, -reach, reach) for dj in range(1, reach + 1)]
    rows += [
        (di, dj, -reach, reach) for di in range(1, reach + 1) for dj in range(-reach, reach + 1)
    ]
    return rows


_ROWS_1 = _half_rows(1)


def _dist(c: tuple[np.ndarray, np.ndarray, np.ndarray], ia: np.ndarray, ib: np.ndarray):
    """Distance between rows ia and ib of the column arrays c, bit-identical to pdist."""
    dx = c[0][ia] - c[0][ib]
    dy = c[1][ia] - c[1][ib]
    dz = c[2][ia] - c[2][ib]
    # Same summation order as scipy's pdist kernel: ((dx^2 + dy^2) + dz^2).
    return np.sqrt(dx * dx + dy * dy + dz * dz)


def _components(n: int, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Component id (a node index in it) of each of n nodes, undirected edges (i, j).

    Vectorised union-find (hook larger root onto smaller, then pointer-jump);
    an order of magnitude cheaper than building a scipy sparse graph for the
    graph sizes met here. Falls back to scipy for pathological inputs.
    """
    parent = np.arange(n)
    for _ in range(_UNION_FIND_ROUNDS):
        pu = parent[i]
        pv = parent[j]
        differ = pu != pv
        if not differ.any():
            return parent
        i, j, pu, pv = i[differ], j[differ], pu[differ], pv[differ]
        np.minimum.at(parent, np.maximum(pu, pv), np.minimum(pu, pv))
        while True:
            jumped = parent[parent]
            if np.array_equal(jumped, parent):
                break
            parent = jumped
    # Finish on the graph of current roots, then compose with the hooks so far.
    graph = csr_matrix((np.ones(i.size, dtype=np.int8), (parent[i], parent[j])), shape=(n, n))
    _, comp = connected_components(graph, directed=False)
    return comp[parent]


def _sparse_components(c: tuple[np.ndarray, ...], pts: np.ndarray, cutoff: float):
    tree = cKDTree(pts)
    pairs = tree.query_pairs(cutoff * (1.0 + _PAIR_INFLATE), output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    keep = _dist(c, i, j) <= cutoff
    return _components(pts.shape[0], i[keep], j[keep])


def _neighbour_cell_pairs(ukey: np.ndarray, stride: tuple[int, int], n_keys: int, rows):
    """Pairs (a, b) of distinct occupied cells within the row set, each pair once.

    ``ukey`` are the sorted padded keys of the occupied cells and ``n_keys`` the
    size of the padded key space. A dense lookup table is used when it is small
    (one gather per neighbour offset); otherwise sorted-key searches.
    """
    if n_keys <= _LOOKUP_TABLE_MAX:
        offs = np.array(
            [
                di * stride[0] + dj * stride[1] + dk
                for di, dj, k0, k1 in rows
                for dk in range(k0, k1 + 1)
            ]
        )
        # Zero-initialised (calloc: untouched pages cost nothing); entry = cell + 1.
        table = np.zeros(n_keys, dtype=np.int32)
        table[ukey] = np.arange(1, ukey.size + 1, dtype=np.int32)
        nb = table[ukey[:, None] + offs[None, :]].ravel()
        flat = np.flatnonzero(nb)
        return flat // offs.size, nb[flat].astype(np.int64) - 1
    sa, sb = [], []
    for di, dj, k0, k1 in rows:
        off = di * stride[0] + dj * stride[1]
        lo = np.searchsorted(ukey, ukey + off + k0, side="left")
        hi = np.searchsorted(ukey, ukey + off + k1, side="right")
        cnt = hi - lo
        if not cnt.any():
            continue
        a = np.repeat(np.arange(ukey.size), cnt)
        sa.append(a)
        sb.append(np.arange(a.size) - np.repeat(np.cumsum(cnt) - cnt - lo, cnt))
    if not sa:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty
    return np.concatenate(sa), np.concatenate(sb)


_FAR_OFFSETS = np.array(
    [
        (di, dj, dk)
        for di in range(-2, 3)
        for dj in range(-2, 3)
        for dk in range(-2, 3)
        if max(abs(di), abs(dj), abs(dk)) == 2
    ]
)
"""Cell offsets two apart on some axis (and at most two on every axis)."""


_BOX_FILTER_MAX = 1_000_000
"""Largest (cells x components) table for the component bounding-box filter."""


def _near_other_components(cells: np.ndarray, comp: np.ndarray, cell_ijk: np.ndarray):
    """The ``cells`` within two cells (per axis) of the cell-index bounding box
    of a component other than their own: the only ones that can have a
    partner two apart in another component."""
    uc, inv = np.unique(comp, return_inverse=True)
    if uc.size * cells.size > _BOX_FILTER_MAX:
        return cells
    o = np.argsort(inv, kind="stable")
    first = np.flatnonzero(np.concatenate(([True], inv[o][1:] != inv[o][:-1])))
    box_lo = np.minimum.reduceat(cell_ijk[o], first, axis=0)
    box_hi = np.maximum.reduceat(cell_ijk[o], first, axis=0)
    ci = cell_ijk[cells]
    # Chebyshev gap (in cells) from each cell to each component's box.
    gap = None
    for k in range(3):
        c = ci[:, k : k + 1]
        g_k = np.maximum(box_lo[None, :, k] - c, c - box_hi[None, :, k])
        gap = g_k if gap is None else np.maximum(gap, g_k, out=gap)
    gap[np.arange(cells.size), inv[cells]] = 3  # own component: not a partner
    return cells[(gap <= 2).any(axis=1)]


def _far_cell_pairs(
    ukey: np.ndarray, cells: np.ndarray, comp: np.ndarray, stride, cell_ijk: np.ndarray
):
    """Pairs (a, b), each once, of occupied cells two apart with a in ``cells``
    and a, b in different components ``comp``.

    ``ukey`` are the sorted padded keys of the occupied cells (padding 2, so
    no offset wraps into another row of the key space) and ``cell_ijk`` their
    integer cell coordinates.
    """
    cells = _near_other_components(cells, comp, cell_ijk)
    offs = _FAR_OFFSETS @ np.array([stride[0], stride[1], 1])
    want = ukey[cells][:, None] + offs[None, :]
    idx = np.minimum(np.searchsorted(ukey, want), ukey.size - 1)
    hit = ukey[idx] == want
    a = np.repeat(cells, offs.size).reshape(want.shape)[hit]
    b = idx[hit]
    keep = comp[a] != comp[b]
    a, b = a[keep], b[keep]
    # A pair with both cells in ``cells`` was found from each side: keep one.
    in_cells = np.zeros(ukey.size, dtype=bool)
    in_cells[cells] = True
    keep = ~in_cells[b] | (a < b)
    return a[keep], b[keep]


def _dense_components(c, cutoff: float, binned, side: float):
    """Point component ids by cell contraction (see module docstring)."""
    ijk, lo, order, skey, starts, stride = binned
    n = order.size
    n_cells = starts.size
    is_start = np.zeros(n, dtype=bool)
    is_start[starts] = True
    cell_sorted = np.cumsum(is_start) - 1
    counts = np.diff(np.append(starts, n))
    cs = tuple(col[order] for col in c)

    # Representative: the point nearest its cell centre, so that face-adjacent
    # cells of a dense surface pass the cheap test.
    dc = sum((c[k] - (lo[k] + (ijk[:, k] + 0.5) * side)) ** 2 for k in range(3))[order]
    best = np.minimum.reduceat(dc, starts)
    is_best = dc <= best[cell_sorted]
    cand = np.flatnonzero(is_best)
    first = np.ones(cand.size, dtype=bool)
    first[1:] = cell_sorted[cand[1:]] != cell_sorted[cand[:-1]]
    rep = cand[first]

    # Adjacent cells first (one apart per axis), then cells two apart, which
    # matter only between different components of the first pass: they are
    # enumerated from the cells outside its largest component (a dense cap is
    # mostly one component; rim fragments are the few cells outside).
    ukey = skey[starts]
    ca, cb = _neighbour_cell_pairs(ukey, stride[:2], stride[2], _ROWS_1)
    linked = _dist(cs, rep[ca], rep[cb]) <= cutoff
    comp = _components(n_cells, ca[linked], cb[linked])
    outside = np.flatnonzero(comp != np.argmax(np.bincount(comp, minlength=n_cells)))
    if outside.size:
        fa, fb = _far_cell_pairs(ukey, outside, comp, stride[:2], ijk[order[starts]])
        far_linked = _dist(cs, rep[fa], rep[fb]) <= cutoff
        if far_linked.any():
            comp = _components(n_cells, comp[fa[far_linked]], comp[fb[far_linked]])[comp]
        ca, cb = np.concatenate([ca, fa]), np.concatenate([cb, fb])

    todo = comp[ca] != comp[cb]
    if todo.any():
        ta, tb = ca[todo], cb[todo]
        # Drop pairs whose point bounding boxes are farther apart than the cutoff.
        gap2 = np.zeros(ta.size)
        for k in range(3):
            bmin = np.minimum.reduceat(cs[k], starts)
            bmax = np.maximum.reduceat(cs[k], starts)
            g = np.maximum(0.0, np.maximum(bmin[tb] - bmax[ta], bmin[ta] - bmax[tb]))
            gap2 += g * g
        near = gap2 <= (cutoff * (1.0 + _PAIR_INFLATE)) ** 2
        ta, tb = ta[near], tb[near]
        if ta.size:
            found = _cell_pairs_linked(cs, starts, counts, ta, tb, cutoff)
            if found.any():
                # Merge the components so far (ids are node indices) along the new links.
                comp = _components(n_cells, comp[ta[found]], comp[tb[found]])[comp]

    out = np.empty(n, dtype=np.int64)
    out[order] = comp[cell_sorted]
    return out


def _cell_pairs_linked(cs, starts, counts, ca, cb, cutoff: float) -> np.ndarray:
    """Per cell pair (ca, cb): does some point pair lie within the cutoff?"""
    na, nb = counts[ca], counts[cb]
    sizes = na * nb
    found = np.zeros(ca.size, dtype=bool)
    big = sizes > _FILTERED_PAIR_MIN
    # Large pairs (dense close-range returns, or degenerate input such as
    # thousands of near-duplicates): narrow each side to the points near the
    # other's bounding box, then test the rest.
    pts = np.column_stack(cs)
    for k in np.flatnonzero(big):
        a = pts[starts[ca[k]] : starts[ca[k]] + na[k]]
        b = pts[starts[cb[k]] : starts[cb[k]] + nb[k]]
        found[k] = _boxed_sets_linked(a, b, cutoff)
    small = np.flatnonzero(~big)
    csum = np.cumsum(sizes[small])
    lo = 0
    while lo < small.size:
        base = csum[lo] - sizes[small[lo]]
        hi = max(int(np.searchsorted(csum, base + _EXHAUSTIVE_CHUNK, side="right")), lo + 1)
        sel = small[lo:hi]
        s = sizes[sel]
        pair = np.repeat(sel, s)
        local = np.arange(pair.size) - np.repeat(np.cumsum(s) - s, s)
        ia = starts[ca[pair]] + local // nb[pair]
        ib = starts[cb[pair]] + local % nb[pair]
        found[pair[_dist(cs, ia, ib) <= cutoff]] = True
        lo = hi
    return found


def _boxed_sets_linked(a: np.ndarray, b: np.ndarray, cutoff: float) -> bool:
    """:func:`_sets_linked` after dropping the points of each set farther than
    the cutoff from the other set's bounding box (they cannot be in a linked
    pair); small remainders are tested pair by pair."""
    r = cutoff * (1.0 + _PAIR_INFLATE)
    a_lo, a_hi = a.min(axis=0) - r, a.max(axis=0) + r
    b_lo, b_hi = b.min(axis=0) - r, b.max(axis=0) + r
    a = a[((a >= b_lo) & (a <= b_hi)).all(axis=1)]
    b = b[((b >= a_lo) & (b <= a_hi)).all(axis=1)]
    if a.shape[0] == 0 or b.shape[0] == 0:
        return False
    if a.shape[0] * b.shape[0] > _FILTERED_PAIR_MIN:
        return _sets_linked(a, b, cutoff)
    cols = tuple(np.concatenate([a[:, k], b[:, k]]) for k in range(3))
    ia = np.repeat(np.arange(a.shape[0]), b.shape[0])
    ib = a.shape[0] + np.tile(np.arange(b.shape[0]), a.shape[0])
    return bool(np.any(_dist(cols, ia, ib) <= cutoff))


def _sets_linked(a: np.ndarray, b: np.ndarray, cutoff: float) -> bool:
    """True if some a-b point pair has pdist distance <= cutoff (exact)."""
    tree = cKDTree(b)
    r = cutoff * (1.0 + _PAIR_INFLATE)
    dist, idx = tree.query(a, k=1, distance_upper_bound=r)
    close = np.flatnonzero(np.isfinite(dist))
    if close.size == 0:
        return False
    cols = tuple(np.concatenate([a[:, k], b[:, k]]) for k in range(3))
    if np.any(_dist(cols, close, a.shape[0] + idx[close]) <= cutoff):
        return True
    # The tree's nearest may differ from pdist's by rounding: check all
    # candidates of the (few) points with a neighbour near the cutoff.
    for i in close:
        cand = np.asarray(tree.query_ball_point(a[i], r), dtype=np.int64)
        if np.any(_dist(cols, np.full(cand.size, i), a.shape[0] + cand) <= cutoff):
            return True
    return False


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
        If ``points`` is not (N, 3) (or empty), or ``cutoff`` is not a positive
        finite number.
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
        p = pts
    else:
        finite = np.isfinite(pts).all(axis=1)
        p = pts[finite]
    if p.shape[0] == 0:
        return labels
    comp = _components_of(p, cutoff)

    # Number clusters in order of their first row: map each component to its
    # smallest row, then rank the distinct smallest rows.
    n = p.shape[0]
    first = np.full(n, n)
    np.minimum.at(first, comp, np.arange(n))
    root_row = first[comp]
    is_root = np.zeros(n, dtype=bool)
    is_root[root_row] = True
    labels[finite] = (np.cumsum(is_root) - 1)[root_row]
    return labels


def _bin(p: np.ndarray, lo: np.ndarray, hi: np.ndarray, side: float, pad: int):
    """Bin points into cubic cells of ``side`` (m); None if keys would overflow.

    ``lo`` and ``hi`` are the per-axis minimum and maximum of ``p``.

    Returns (ijk, lo, order, skey, starts, strides): cell index per point
    (unpadded, relative to ``lo``, the cloud's minimum corner), the sort order of
    the padded keys, the sorted keys, the first sorted position of each occupied
    cell, and (i stride, j stride, size of the padded key space).
    """
    pdims = np.floor((hi - lo) / side) + 1.0 + 2 * pad
    if np.prod(pdims) > 2.0**62:
        return None
    ijk = np.floor((p - lo) / side).astype(np.int64)
    stride = (int(pdims[1] * pdims[2]), int(pdims[2]))
    key = (ijk[:, 0] + pad) * stride[0] + (ijk[:, 1] + pad) * stride[1] + (ijk[:, 2] + pad)
    order = np.argsort(key)
    skey = key[order]
    starts = np.flatnonzero(np.concatenate(([True], skey[1:] != skey[:-1])))
    return ijk, lo, order, skey, starts, (stride[0], stride[1], int(np.prod(pdims)))


def _cell_list_components(c, cutoff: float, binned):
    """Components from all point pairs in the same or adjacent cutoff-sized cells.

    Returns None when that would enumerate too many pairs (clustered input).
    """
    _, _, order, skey, starts, stride = binned
    n = order.size
    counts = np.diff(np.append(starts, n))
    ca, cb = _neighbour_cell_pairs(skey[starts], stride[:2], stride[2], _ROWS_1)
    n_pairs = np.sum(counts[ca] * counts[cb]) + np.sum(counts * (counts - 1))
    if n_pairs > _CELL_LIST_MAX_PAIRS_PER_POINT * n:
        return None
    cs = tuple(col[order] for col in c)
    # Same-cell pairs: enumerate the full n_a x n_a block, keep i < j.
    multi = np.flatnonzero(counts > 1)
    ia_list, ib_list = [], []
    for a_cells, b_cells, same in ((ca, cb, False), (multi, multi, True)):
        na, nb = counts[a_cells], counts[b_cells]
        sizes = na * nb
        pair = np.repeat(np.arange(a_cells.size), sizes)
        local = np.arange(pair.size) - np.repeat(np.cumsum(sizes) - sizes, sizes)
        la, lb = local // nb[pair], local % nb[pair]
        if same:
            keep = la < lb
            pair, la, lb = pair[keep], la[keep], lb[keep]
        ia_list.append(starts[a_cells[pair]] + la)
        ib_list.append(starts[b_cells[pair]] + lb)
    ia = np.concatenate(ia_list)
    ib = np.concatenate(ib_list)
    keep = _dist(cs, ia, ib) <= cutoff
    comp = _components(n, ia[keep], ib[keep])
    out = np.empty(n, dtype=np.int64)
    out[order] = comp
    return out


def _components_of(p: np.ndarray, cutoff: float) -> np.ndarray:
    """Component id (in [0, N), arbitrary) of each row of a finite (N, 3) cloud."""
    n = p.shape[0]
    if n == 1:
        return np.zeros(1, dtype=np.int64)
    c = (p[:, 0].copy(), p[:, 1].copy(), p[:, 2].copy())
    lo = np.array([col.min() for col in c])
    hi = np.array([col.max() for col in c])
    # The cell arguments need binning rounding far below the slack; for absurd
    # coordinates (or keys overflowing int64) use the kd-tree path.
    if max(np.abs(lo).max(), np.abs(hi).max()) * 1e-12 > cutoff * _CELL_SLACK * 1e-2:
        return _sparse_components(c, p, cutoff)
    side = cutoff / np.sqrt(3.0) * (1.0 - _CELL_SLACK)
    cliques = _bin(p, lo, hi, side, pad=2)
    if cliques is None:
        return _sparse_components(c, p, cutoff)
    if n / cliques[4].size < _DENSE_POINTS_PER_CLIQUE:
        # Sparse: cutoff-sized cells, every linked pair in the same or adjacent cells.
        comp = _cell_list_components(c, cutoff, _bin(p, lo, hi, cutoff * (1.0 + _CELL_SLACK), 1))
        if comp is not None:
            return comp
    return _dense_components(c, cutoff, cliques, side)
