"""Spherical bounding box of a point cluster (paper Sec. II-B1).

A LiDAR sees only the sensor-facing cap of an obstacle, so the centroid of the
returns lies between the surface and the true centre, biased toward the sensor.
For a sphere of radius R at range D the visible cap has half-angle acos(R/D)
about the centre; far away (rays nearly parallel, returns uniform over the
projected disc) the centroid sits 2R/3 in front of the centre, and the bias
grows toward R as the sensor closes in and the cap flattens. Measured for a
0.5-degree scan (``tests/unit/test_perception_bounding.py``): 0.93 R at
D = 1.5 R, 0.84 R at 2.5 R, 0.76 R at 5 R, 0.72 R at 9.5 R. For R = 2 m that bias
changes by about 0.1 m per metre of range at D = 3 to 4 m, so a 5 m/s closing
speed puts about 0.5 m/s of spurious velocity into a filter fed with centroids.

The obstacles of this project are spheres, so the centre is estimated by a
least-squares sphere fit (algebraic, Kasa) when it is well conditioned, and by
the centroid otherwise; see :func:`bounding_spheres`. With noiseless returns the
fit recovers the centre to rounding error; with Gaussian range noise of 1, 2
and 5 cm the (algebraic, hence slightly biased) fit is within about 0.3, 1.2
and 7 cm of the centre for R = 2 m at 4 to 19 m. Whichever centre is used, the radius
is chosen so that the sphere encloses every point of the cluster plus the
safety margin: ``r_s = max(max_i |p_i - c|, R_fit) + margin``.

All clusters of a scan are fitted at once (moments in one compiled pass over
the sorted points and a batched 4x4 solve), so the cost is a few passes over
the points whatever the number of clusters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from tubeavoid.perception.numpy_order import reduceat_sum


@dataclass(frozen=True)
class SphereFit:
    """Least-squares sphere through a point set.

    Attributes
    ----------
    center : ndarray, shape (3,)
        Fitted centre, frame of the input points (NED world), m.
    radius : float
        Fitted radius, m.
    rms_residual_m : float
        Root-mean-square of |p - center| - radius over the points, m.
    center_std_m : float
        Standard error of the centre, m: sqrt of the trace of its covariance,
        estimated from the fit residuals (large for small, flat caps).
    """

    center: np.ndarray
    radius: float
    rms_residual_m: float
    center_std_m: float


@dataclass(frozen=True)
class BoundingSphere:
    """Spherical bounding box of one cluster.

    Attributes
    ----------
    center : ndarray, shape (3,)
        Centre, NED world, m.
    radius : float
        r_s, m: encloses every point of the cluster plus the safety margin.
    n_points : int
        Points in the cluster.
    method : str
        "fit" (sphere fit accepted) or "centroid".
    centroid : ndarray, shape (3,)
        Mean of the points, NED world, m.
    fit_radius : float
        Fitted obstacle radius (m) when ``method == "fit"``, else NaN.
    fit_rms_m : float
        RMS residual of the accepted fit (m), else NaN.
    extent_m : float
        Largest distance from ``center`` to a point of the cluster, m (no margin).
    """

    center: np.ndarray
    radius: float
    n_points: int
    method: str
    centroid: np.ndarray
    fit_radius: float
    fit_rms_m: float = float("nan")
    extent_m: float = float("nan")


_DEGENERATE_SPREAD = 1e-10
"""Smallest/largest eigenvalue ratio of a cluster's scatter below which the
points count as coplanar (or collinear) and no sphere is fitted."""




@njit(cache=True)
def _row_distances(P: np.ndarray, centers: np.ndarray, g: np.ndarray, rows: np.ndarray,
                   out: np.ndarray) -> None:  # fmt: skip
    """``out[i] = |P[i] - centers[g[i]]|`` for the rows whose group is in ``rows``
    (a per-group mask), compiled; the sum of squares is taken in the order of
    ``np.einsum("ij,ij->i")`` ((x^2 + z^2) + y^2), so the values are the same."""
    for i in range(P.shape[0]):
        k = g[i]
        if not rows[k]:
            continue
        d0, d1, d2 = P[i, 0] - centers[k, 0], P[i, 1] - centers[k, 1], P[i, 2] - centers[k, 2]
        out[i] = math.sqrt((d0 * d0 + d2 * d2) + d1 * d1)


@njit(cache=True)
def _fit_distances(P: np.ndarray, centers: np.ndarray, radius: np.ndarray, g: np.ndarray,
                   starts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Per row the distance to its group's fitted centre (as :func:`_row_distances`),
    per group the RMS of ``distance - radius``: (dist (N,), rms (K,)). The
    squares are summed as ``numpy.add.reduceat`` sums them, so the RMS is bit
    for bit ``sqrt(add.reduceat(geo * geo, starts) / n)``."""
    n_rows = P.shape[0]
    dist = np.empty(n_rows)
    geo2 = np.empty(n_rows)
    for i in range(n_rows):
        k = g[i]
        d0, d1, d2 = P[i, 0] - centers[k, 0], P[i, 1] - centers[k, 1], P[i, 2] - centers[k, 2]
        dist[i] = math.sqrt((d0 * d0 + d2 * d2) + d1 * d1)
        e = dist[i] - radius[k]
        geo2[i] = e * e
    rms = np.empty(starts.size)
    for k in range(starts.size):
        end = starts[k + 1] if k + 1 < starts.size else n_rows
        m = end - starts[k]
        rms[k] = math.sqrt(reduceat_sum(geo2, starts[k], m) / float(m))
    return dist, rms


@njit(cache=True)
def _label_order(points: np.ndarray, labels: np.ndarray, n_labels: int):
    """Stable counting sort of the rows of ``points`` (N, 3) by label, rows
    labelled < 0 dropped: (sorted rows, starts, g) as :func:`group_by_label`
    returns them (the rows gathered in the same pass)."""
    counts = np.zeros(n_labels + 1, dtype=np.int64)
    for lab in labels:
        if lab >= 0:
            counts[lab + 1] += 1
    group = np.full(n_labels, -1, dtype=np.int64)
    n_groups = 0
    for lab in range(n_labels):
        if counts[lab + 1] > 0:
            group[lab] = n_groups
            n_groups += 1
        counts[lab + 1] += counts[lab]
    P = np.empty((counts[n_labels], 3))
    g = np.empty(counts[n_labels], dtype=np.int64)
    starts = np.empty(n_groups, dtype=np.int64)
    pos = counts[:n_labels].copy()
    for lab in range(n_labels):
        if group[lab] >= 0:
            starts[group[lab]] = pos[lab]
    for i in range(labels.size):
        lab = labels[i]
        if lab >= 0:
            j = pos[lab]
            P[j, 0], P[j, 1], P[j, 2] = points[i, 0], points[i, 1], points[i, 2]
            g[j] = group[lab]
            pos[lab] = j + 1
    return P, starts, g


def _gram_moments(P: np.ndarray, ref: np.ndarray, starts: np.ndarray):
    """Moments of each group about its reference point, q = p - ref:
    sums of q, q q^T, q |q|^2, |q|^2 and |q|^4, in one compiled pass
    (:func:`_gram_pass`)."""
    ends = np.append(starts[1:], P.shape[0])
    return _gram_pass(P, ref, starts, ends)


@njit(cache=True)
def _gram_pass(P, ref, starts, ends):
    """:func:`_gram_moments`: per group, sequential sums over its rows in order.

    They replace, for few groups, the 5 x 5 Gram matrix A A^T of the rows
    (q, |q|^2, 1) that a BLAS product gave, whose summation order and fused
    multiply-adds depended on the BLAS kernel (and whose speed depended on
    the slice's layout: 0.3-0.6 ms for 12-18k points on the contact scans of
    Sim II), and for many groups a pairwise reduceat of 14 moment columns.
    The sums are the same to rounding (relative 1e-12 for 20k points); the
    order is now the same on every machine."""
    k = starts.size
    s1 = np.zeros((k, 3))
    s2 = np.zeros((k, 3, 3))
    sqb = np.zeros((k, 3))
    sb = np.zeros(k)
    sbb = np.zeros(k)
    for j in range(k):
        r0, r1, r2 = ref[j, 0], ref[j, 1], ref[j, 2]
        a0 = a1 = a2 = 0.0
        c00 = c01 = c02 = c11 = c12 = c22 = 0.0
        e0 = e1 = e2 = 0.0
        f = h = 0.0
        for i in range(starts[j], ends[j]):
            q0, q1, q2 = P[i, 0] - r0, P[i, 1] - r1, P[i, 2] - r2
            b = q0 * q0 + q1 * q1 + q2 * q2
            a0 += q0
            a1 += q1
            a2 += q2
            c00 += q0 * q0
            c01 += q0 * q1
            c02 += q0 * q2
            c11 += q1 * q1
            c12 += q1 * q2
            c22 += q2 * q2
            e0 += q0 * b
            e1 += q1 * b
            e2 += q2 * b
            f += b
            h += b * b
        s1[j, 0], s1[j, 1], s1[j, 2] = a0, a1, a2
        s2[j, 0, 0], s2[j, 1, 1], s2[j, 2, 2] = c00, c11, c22
        s2[j, 0, 1] = s2[j, 1, 0] = c01
        s2[j, 0, 2] = s2[j, 2, 0] = c02
        s2[j, 1, 2] = s2[j, 2, 1] = c12
        sqb[j, 0], sqb[j, 1], sqb[j, 2] = e0, e1, e2
        sb[j], sbb[j] = f, h
    return s1, s2, sqb, sb, sbb


@njit(cache=True, inline="always")
def _np_maximum(a: float, b: float) -> float:
    """``numpy.maximum`` of two floats (NaN propagates, ties give ``a``)."""
    return a if (a >= b or a != a) else b


@njit(cache=True)
def _kasa_system(ref: np.ndarray, s1: np.ndarray, s2: np.ndarray, sqb: np.ndarray,
                 sb: np.ndarray, n: np.ndarray):  # fmt: skip
    """Per group (K of them, moments about ``ref``): the centroid (K, 3), the
    normal equations M (K, 4, 4) and right-hand side (K, 4) of
    ``|q|^2 = 2 q.c + k`` in (c, k), and the scatter matrix (K, 3, 3)."""
    k_groups = n.size
    centroid = np.empty((k_groups, 3))
    M = np.empty((k_groups, 4, 4))
    rhs = np.empty((k_groups, 4))
    scatter = np.empty((k_groups, 3, 3))
    for k in range(k_groups):
        nk = n[k]
        for i in range(3):
            centroid[k, i] = ref[k, i] + s1[k, i] / nk
            for j in range(3):
                M[k, i, j] = 4.0 * s2[k, i, j]
                scatter[k, i, j] = s2[k, i, j] - s1[k, i] * s1[k, j] / nk
            M[k, i, 3] = M[k, 3, i] = 2.0 * s1[k, i]
            rhs[k, i] = 2.0 * sqb[k, i]
        M[k, 3, 3] = nk
        rhs[k, 3] = sb[k]
    return centroid, M, rhs, scatter


@njit(cache=True)
def _kasa_guard(n: np.ndarray, ev: np.ndarray, M: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Groups with enough non-coplanar points (eigenvalues ``ev`` of the
    scatter, ascending); the system of every other group is replaced by
    ``I x = 0`` in place, so that the batched inverse is defined."""
    valid = np.empty(n.size, dtype=np.bool_)
    for k in range(n.size):
        valid[k] = n[k] >= 5 and ev[k, 0] > _DEGENERATE_SPREAD * _np_maximum(ev[k, 2], 1e-300)
        if not valid[k]:
            for i in range(4):
                for j in range(4):
                    M[k, i, j] = 1.0 if i == j else 0.0
                rhs[k, i] = 0.0
    return valid


@njit(cache=True)
def _kasa_solution(P, g, starts, ref, M_inv, rhs, s1, s2, sqb, sb, sbb, n, valid):
    """Solution of the normal equations and its statistics, per group: (valid,
    center (K, 3), radius, center_std, dist (N,), rms). Every value is formed
    as the numpy formulation forms it, so the result is bit for bit the same.
    numpy's ``einsum`` orders: ``kij,kj->ki`` adds (0 + 2) + (1 + 3);
    ``ki,kij,kj->k`` term after term; ``ki,ki->k`` (0 + 2) + 1 (the rows of
    s1 and sqb have unit stride)."""
    k_groups = n.size
    center = np.empty((k_groups, 3))
    radius = np.empty(k_groups)
    center_std = np.empty(k_groups)
    c = np.empty(4)
    for k in range(k_groups):
        for i in range(4):
            c[i] = ((M_inv[k, i, 0] * rhs[k, 0] + M_inv[k, i, 2] * rhs[k, 2])
                    + (M_inv[k, i, 1] * rhs[k, 1] + M_inv[k, i, 3] * rhs[k, 3]))  # fmt: skip
        kk = c[3]
        r2 = kk + ((c[0] * c[0] + c[2] * c[2]) + c[1] * c[1])
        valid[k] = valid[k] and math.isfinite(r2) and r2 > 0.0
        radius[k] = math.sqrt(r2 if valid[k] else 1.0)
        for i in range(3):
            center[k, i] = ref[k, i] + c[i]
        # Sum of squared algebraic residuals (2 q.c + k - |q|^2)^2, from the moments.
        quad = 0.0
        for i in range(3):
            for j in range(3):
                quad += (c[i] * s2[k, i, j]) * c[j]
        e1 = (c[0] * s1[k, 0] + c[2] * s1[k, 2]) + c[1] * s1[k, 1]
        e2 = (c[0] * sqb[k, 0] + c[2] * sqb[k, 2]) + c[1] * sqb[k, 1]
        rss = 4.0 * quad + n[k] * kk * kk + sbb[k] + 4.0 * kk * e1 - 4.0 * e2 - 2.0 * kk * sb[k]
        s2_res = _np_maximum(rss, 0.0) / _np_maximum(n[k] - 4.0, 1.0)
        trace = (M_inv[k, 0, 0] + M_inv[k, 1, 1]) + M_inv[k, 2, 2]
        center_std[k] = math.sqrt(_np_maximum(s2_res * trace, 0.0))
    dist, rms = _fit_distances(P, center, radius, g, starts)
    return valid, center, radius, center_std, dist, rms


def _fit_groups(P: np.ndarray, starts: np.ndarray, g: np.ndarray):
    """Batched Kasa fits of the groups of sorted points P.

    Returns (valid, center, radius, rms, center_std, dist, centroid): per
    group, a flag (enough non-coplanar points), the fitted centre (K, 3),
    radius, RMS geometric residual and centre standard error; per row, the
    distance to its group's fitted centre; per group, the centroid. The
    small per-group algebra is compiled (:func:`_kasa_system`,
    :func:`_kasa_guard`, :func:`_kasa_solution`); the eigenvalues and the
    inverse stay numpy's (LAPACK), so given the moments the result is bit for
    bit that of the numpy formulation. The moments are sequential sums
    (:func:`_gram_pass`).
    """
    n = np.diff(np.append(starts, P.shape[0])).astype(np.float64)
    # Per-group reference point (its first row) keeps the moments well scaled.
    ref = P[starts]
    s1, s2, sqb, sb, sbb = _gram_moments(P, ref, starts)
    centroid, M, rhs, scatter = _kasa_system(ref, s1, s2, sqb, sb, n)
    valid = _kasa_guard(n, np.linalg.eigvalsh(scatter), M, rhs)
    valid, center, radius, center_std, dist, rms = _kasa_solution(
        P, g, starts, ref, np.linalg.inv(M), rhs, s1, s2, sqb, sb, sbb, n, valid
    )
    return valid, center, radius, rms, center_std, dist, centroid


def bounding_spheres(
    points: np.ndarray,
    labels: np.ndarray,
    margin_m: float = 2.0,
    sensor_origin: np.ndarray | None = None,
    method: str = "fit",
    fit_min_points: int = 10,
    fit_max_center_std_m: float = 0.05,
    fit_max_rms_m: float = 0.05,
    fit_max_radius_m: float = 10.0,
) -> list[BoundingSphere]:
    """Bounding sphere of every cluster of a scan: centre and r_s (points plus margin).

    With ``method="fit"`` a cluster's centre is its least-squares sphere fit
    when all of these hold, else its centroid: at least ``fit_min_points``
    points; centre standard error <= ``fit_max_center_std_m`` (rejects small or
    flat caps whose depth is poorly observed); RMS residual <= ``fit_max_rms_m``
    (rejects non-spherical clusters, e.g. two merged obstacles); fitted radius
    <= ``fit_max_radius_m``; and, if ``sensor_origin`` is given, the fitted
    centre lies beyond the centroid as seen from the sensor (a cap seen from
    outside bulges toward the sensor). ``method="centroid"`` always uses the
    centroid.

    Parameters
    ----------
    points : ndarray, shape (N, 3)
        Finite points, NED world, m.
    labels : ndarray, shape (N,), int
        Cluster label per row (0..K-1, every label present); rows with -1 are
        ignored.
    margin_m : float
        Safety margin added to the radius, m.
    sensor_origin : ndarray, shape (3,), optional
        Sensor position at scan time, NED world, m.
    method : {"fit", "centroid"}
        Centre estimator.
    fit_min_points, fit_max_center_std_m, fit_max_rms_m, fit_max_radius_m
        Acceptance tests of the sphere fit (count, m, m, m).

    Returns
    -------
    list of BoundingSphere
        One per label in label order; r_s >= max distance from the centre to
        any point of the cluster + margin.
    """
    if method not in ("fit", "centroid"):
        raise ValueError(f"method must be 'fit' or 'centroid', got {method!r}")
    pts = np.asarray(points, dtype=np.float64)
    labels = np.asarray(labels)
    if pts.ndim != 2 or pts.shape[1] != 3 or labels.shape != (pts.shape[0],):
        raise ValueError(f"points (N, 3) and labels (N,) expected, got {pts.shape}, {labels.shape}")
    P, starts, g = group_by_label(pts, labels)
    return _grouped_spheres(
        P, starts, g, margin_m, sensor_origin, method,
        fit_min_points, fit_max_center_std_m, fit_max_rms_m, fit_max_radius_m,
    )  # fmt: skip


def group_by_label(points: np.ndarray, labels: np.ndarray):
    """Rows of ``points`` (N, 3) sorted by cluster label, rows labelled -1 dropped.

    Parameters
    ----------
    points : ndarray, shape (N, 3)
        Finite points, NED world, m.
    labels : ndarray, shape (N,), int
        Cluster label per row (0..K-1, every label present), -1 to drop.

    Returns
    -------
    P : ndarray, shape (M, 3)
        The kept rows, stably sorted by label.
    starts : ndarray, shape (K,)
        First row of each label in ``P``.
    g : ndarray, shape (M,)
        Label of each row of ``P``.
    """
    points, labels = np.asarray(points, dtype=np.float64), np.asarray(labels)
    top = int(labels.max()) + 1 if labels.size else 0
    if top <= 4 * labels.size + 16:
        return _label_order(points, labels.astype(np.int64, copy=False), top)
    # Sparse labels (far above N): a comparison sort.
    keep = np.flatnonzero(labels >= 0)
    order = keep[np.argsort(labels[keep], kind="stable")]
    lab = labels[order]
    is_start = np.ones(lab.size, dtype=bool)
    is_start[1:] = lab[1:] != lab[:-1]
    starts = np.flatnonzero(is_start)
    return points.take(order, axis=0), starts, np.cumsum(is_start) - 1


def _grouped_spheres(
    P, starts, g, margin_m, sensor_origin, method,
    fit_min_points, fit_max_center_std_m, fit_max_rms_m, fit_max_radius_m,
) -> list[BoundingSphere]:  # fmt: skip
    """:func:`bounding_spheres` of points already grouped by :func:`group_by_label`
    (validated arguments, positional)."""
    if starts.size == 0:
        return []
    n = np.diff(np.append(starts, P.shape[0]))
    if method == "fit":
        valid, center, radius, rms, std, dist, centroid = _fit_groups(P, starts, g)
        accept = valid & (n >= fit_min_points) & (std <= fit_max_center_std_m)
        accept &= (rms <= fit_max_rms_m) & (radius <= fit_max_radius_m)
        if sensor_origin is not None:
            view = centroid - np.asarray(sensor_origin, dtype=np.float64)
            accept &= np.einsum("ki,ki->k", view, center - centroid) > 0.0
    else:
        centroid = np.add.reduceat(P, starts, axis=0) / n[:, None]
        center, radius, rms = centroid, np.full(n.size, np.nan), np.full(n.size, np.nan)
        dist = np.empty(P.shape[0])
        accept = np.zeros(n.size, dtype=bool)
    # Distances to the centroid only for the clusters that fall back to it.
    if not accept.all():
        _row_distances(P, centroid, g, ~accept, dist)
    extent = np.maximum.reduceat(dist, starts)
    reach = np.where(accept, np.maximum(extent, radius), extent)
    out = []
    for k in range(starts.size):
        fit_k = bool(accept[k])
        out.append(
            BoundingSphere(
                center=center[k].copy() if fit_k else centroid[k].copy(),
                radius=float(reach[k]) + float(margin_m),
                n_points=int(n[k]),
                method="fit" if fit_k else "centroid",
                centroid=centroid[k].copy(),
                fit_radius=float(radius[k]) if fit_k else float("nan"),
                fit_rms_m=float(rms[k]) if fit_k else float("nan"),
                extent_m=float(extent[k]),
            )
        )
    return out


def bounding_sphere(
    points: np.ndarray,
    margin_m: float = 2.0,
    sensor_origin: np.ndarray | None = None,
    method: str = "fit",
    fit_min_points: int = 10,
    fit_max_center_std_m: float = 0.05,
    fit_max_rms_m: float = 0.05,
    fit_max_radius_m: float = 10.0,
) -> BoundingSphere:
    """Bounding sphere of one cluster; see :func:`bounding_spheres` for the rules.

    Parameters
    ----------
    points : ndarray, shape (N, 3)
        Finite points of one cluster, NED world, m; N >= 1.
    margin_m, sensor_origin, method, fit_min_points, fit_max_center_std_m,
    fit_max_rms_m, fit_max_radius_m
        As in :func:`bounding_spheres`.

    Returns
    -------
    BoundingSphere
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] == 0:
        raise ValueError(f"points must have shape (N, 3) with N >= 1, got {p.shape}")
    return bounding_spheres(
        p,
        np.zeros(p.shape[0], dtype=np.int64),
        margin_m,
        sensor_origin,
        method,
        fit_min_points,
        fit_max_center_std_m,
        fit_max_rms_m,
        fit_max_radius_m,
    )[0]


def fit_sphere(points: np.ndarray) -> SphereFit | None:
    """Algebraic (Kasa) least-squares sphere fit.

    Minimises sum (|p - c|^2 - R^2)^2, linear in (c, R^2 - |c|^2); exact for
    noiseless points on a sphere, no iteration.

    Parameters
    ----------
    points : ndarray, shape (N, 3)
        Finite points, any Cartesian frame (NED world), m.

    Returns
    -------
    SphereFit or None
        None with fewer than 5 points or coplanar points.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {p.shape}")
    if p.shape[0] < 5:
        return None
    P, starts, g = group_by_label(p, np.zeros(p.shape[0], dtype=np.int64))
    valid, center, radius, rms, std, _, _ = _fit_groups(P, starts, g)
    if not valid[0]:
        return None
    return SphereFit(center[0].copy(), float(radius[0]), float(rms[0]), float(std[0]))


@njit(cache=True)
def _on_shell(points: np.ndarray, center: np.ndarray, radius: float, tol: float) -> bool:
    """Every point (N, 3) within ``tol`` of the sphere surface ``|p - center| =
    radius`` (NED, m): ``all(|sqrt(einsum("ij,ij->i", d, d)) - radius| <= tol)``
    with numpy's order of the squares, stopping at the first point off it."""
    for i in range(points.shape[0]):
        d0 = points[i, 0] - center[0]
        d1 = points[i, 1] - center[1]
        d2 = points[i, 2] - center[2]
        if not abs(math.sqrt((d0 * d0 + d2 * d2) + d1 * d1) - radius) <= tol:
            return False
    return True


def surface_fragment_groups(
    clusters: list[np.ndarray], spheres: list[BoundingSphere], tol_m: float = 0.03
) -> list[list[int]]:
    """Group clusters lying on the fitted sphere surface of another cluster.

    Near the silhouette of a sphere the LiDAR rays meet the surface at grazing
    incidence, so neighbouring returns there can be farther apart than d_ct and
    single linkage splits rim returns off the main cap as small separate
    clusters (measured: 1 to 45 points for a 0.5-degree scan, most below 10).
    They are returns from the same obstacle: every one of their points lies on
    the sphere fitted to the main cap. A cluster is attached to the first host
    (hosts taken by decreasing size, only clusters with an accepted fit) on
    whose fitted surface all its points lie within ``max(tol_m, 4 rms)``; a
    different obstacle's cloud is off that surface unless the two touch.

    Parameters
    ----------
    clusters : list of ndarray, each shape (N_i, 3)
        Points of each cluster, NED world, m.
    spheres : list of BoundingSphere
        Bounding sphere of each cluster (same order).
    tol_m : float
        Smallest surface tolerance, m.

    Returns
    -------
    list of list of int
        Groups of cluster indices, host first; every index appears once. Groups
        are ordered by their smallest index.
    """
    n = len(clusters)
    host_of = np.arange(n)
    hosts = [i for i in range(n) if spheres[i].method == "fit"]
    hosts.sort(key=lambda i: -clusters[i].shape[0])
    if not hosts:
        return [[i] for i in range(n)]
    centers = np.array([sph.center for sph in spheres]).reshape(-1, 3)
    extent = np.array([sph.extent_m for sph in spheres])
    hc = centers[hosts]
    hr = np.array([spheres[h].fit_radius for h in hosts])
    htol = np.maximum(tol_m, 4.0 * np.array([spheres[h].fit_rms_m for h in hosts]))
    # Necessary: cluster k's bounding ball (centre, extent) meets host h's shell.
    gap = np.abs(np.linalg.norm(centers[None, :, :] - hc[:, None, :], axis=2) - hr[:, None])
    near = gap <= extent[None, :] + htol[:, None]
    near[np.arange(len(hosts)), hosts] = False
    for a in np.flatnonzero(near.any(axis=1)):
        h = hosts[a]
        if host_of[h] != h:
            continue
        for k in np.flatnonzero(near[a]):
            if host_of[k] != k:
                continue
            if _on_shell(np.ascontiguousarray(clusters[k], dtype=np.float64), hc[a],
                         float(hr[a]), float(htol[a])):  # fmt: skip
                host_of[k] = h
    # A host attached to a later, larger host carries its own fragments along.
    while True:
        up = host_of[host_of]
        if np.array_equal(up, host_of):
            break
        host_of = up
    groups: dict[int, list[int]] = {}
    for i in range(n):
        groups.setdefault(int(host_of[i]), []).append(i)
    out = []
    for h, members in groups.items():
        out.append([h] + [m for m in members if m != h])
    out.sort(key=min)
    return out
