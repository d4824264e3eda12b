"""Ground segmentation: split one scan's points into the ground and the rest.

From the points alone (NED world frame, m): a plane fitted by RANSAC with a
deterministic sampler, refined by total least squares, then every point at
most ``max_height_m`` above the plane (and every point below it) is ground.
The remaining points go to clustering; the plane is the floor for guidance.

1. Hypotheses, scored on a random subsample of ``sample_points`` points: the
   planes through ``ransac_hypotheses`` random point triplets whose normal
   lies within ``max_tilt_deg`` of the vertical, and two horizontal planes
   seeded from a height histogram (the densest bin and the lowest bin with
   at least a tenth of its count), so a flat ground is proposed even when
   it holds a minority of the points.
2. Score: points within ``fit_band_m`` of the plane minus four times the
   points farther than that below it (the ground supports the scene: nothing
   lies below it, whereas the top of a sphere or a roof has the rest of the
   scene below).
3. The best plane is refined by total least squares (the normal is the
   covariance's smallest eigenvector) on the points of a random subsample of
   ``refine_points`` within ``fit_band_m`` of it, ``refine_iterations`` times,
   then once on those within ``max_height_m``.
4. Accepted only if its normal is within ``max_tilt_deg`` of the vertical, at
   least ``min_points`` points lie within ``max_height_m`` of it, at most
   ``max_below_fraction`` of that number lie farther than ``max_height_m`` below
   it, and the sensor (when given) is above it. Otherwise: no ground.

The passes over the points are compiled (numba, cached), one loop each: the
hypotheses and the histogram seeds of step 1, the scores of step 2, the
gather of the refinement subsample and each band with its mean (numpy's
pairwise sum) of step 3, the mask of step 4. Each forms its values in the
order numpy forms them, and the random draws, the bin edges, the covariance
products and the eigenvectors stay numpy calls, so the result is bit for bit
that of the numpy formulation (``tests/unit/test_perception_ground.py``).

Randomness comes from a ``numpy.random.Generator`` seeded with
``params.seed`` at every call (or the one passed in): the same points give
the same result, and no global random state is touched.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from tubeavoid.params import GroundSegmentationParams
from tubeavoid.perception.numpy_order import pairwise_sum

__all__ = ["GroundSegmentation", "segment_ground"]

# Weight of the points below a hypothesis in its score (step 2).
_BELOW_WEIGHT = 4.0
_NO_SENSOR = np.zeros(0)


@dataclass(frozen=True)
class GroundSegmentation:
    """Ground points of one scan and the fitted ground plane.

    Attributes
    ----------
    mask : ndarray, shape (N,), bool
        True for ground points (all False when no ground was found).
    normal : ndarray, shape (3,), or None
        Unit normal of the plane, pointing up (NED: ``normal[2] < 0``); None
        when no ground was found.
    offset_m : float or None
        ``d`` in ``height = normal . p + d``: the signed height of a point p
        (NED, m) above the plane, m.
    inlier_count : int
        Points within ``max_height_m`` of the plane (the final fit's support);
        0 when no ground was found.
    """

    mask: np.ndarray
    normal: np.ndarray | None
    offset_m: float | None
    inlier_count: int

    @property
    def found(self) -> bool:
        """Whether a ground plane was found."""
        return self.normal is not None

    @property
    def tilt_deg(self) -> float | None:
        """Angle between the plane's normal and the vertical, degrees."""
        if self.normal is None:
            return None
        return math.degrees(math.acos(min(1.0, -float(self.normal[2]))))

    def height_above(self, points: np.ndarray) -> np.ndarray:
        """Signed height of points above the plane, m (negative below).

        Parameters
        ----------
        points : array_like, shape (N, 3) or (3,)
            NED, m.

        Raises
        ------
        ValueError
            When no ground was found.
        """
        if self.normal is None or self.offset_m is None:
            raise ValueError("no ground plane was found")
        p = np.asarray(points, dtype=float)
        return p @ self.normal + self.offset_m

    def floor_z(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray | float:
        """Ground z (NED, m) below the horizontal position(s) ``(x, y)``, m."""
        if self.normal is None or self.offset_m is None:
            raise ValueError("no ground plane was found")
        nx, ny, nz = self.normal
        return -(self.offset_m + np.multiply(x, nx) + np.multiply(y, ny)) / nz

    @property
    def n_ground(self) -> int:
        """Number of ground points."""
        return int(np.count_nonzero(self.mask))


def _no_ground(n: int) -> GroundSegmentation:
    return GroundSegmentation(np.zeros(n, dtype=bool), None, None, 0)


@njit(cache=True, inline="always")
def _height(x: float, y: float, z: float, n: np.ndarray, d: float) -> float:
    """``n . (x, y, z) + d`` summed in one fixed order (every pass uses it, so
    they agree bit for bit with each other and with the numpy formulation)."""
    h = x * n[0]
    h += y * n[1]
    h += z * n[2]
    h += d
    return h


@njit(cache=True)
def _best_hypothesis(s: np.ndarray, normals: np.ndarray, offsets: np.ndarray, band: float,
                     weight: float) -> int:  # fmt: skip
    """Step 2: index of the plane ``n_k . p + d_k`` (rows of ``normals``,
    ``offsets``) of largest score over the points ``s`` (M, 3): points within
    ``band`` minus ``weight`` times those farther below; the first on ties."""
    best, arg = -np.inf, 0
    for k in range(normals.shape[0]):
        n, d = normals[k], offsets[k]
        inl, below = 0, 0
        for i in range(s.shape[0]):
            h = _height(s[i, 0], s[i, 1], s[i, 2], n, d)
            if abs(h) <= band:
                inl += 1
            elif h < -band:
                below += 1
        score = inl - weight * below
        if score > best:
            best, arg = score, k
    return arg


@njit(cache=True)
def _ground_mask(p: np.ndarray, n: np.ndarray, d: float, h_max: float, o: np.ndarray,
                 h_o: float, max_residual: float) -> tuple[np.ndarray, int, int]:  # fmt: skip
    """Step 4 in one pass over the points ``p`` (N, 3; NED, m): the ground mask
    (height <= ``h_max``; with a sensor ``o`` of height ``h_o``, a point above
    the plane also at most ``max_residual`` before it along its ray), the
    inlier count (|height| <= ``h_max``) and the count farther below."""
    mask = np.empty(p.shape[0], dtype=np.bool_)
    inliers, below = 0, 0
    ray = o.shape[0] == 3
    for i in range(p.shape[0]):
        h = _height(p[i, 0], p[i, 1], p[i, 2], n, d)
        if abs(h) <= h_max:
            inliers += 1
        elif h < -h_max:
            below += 1
        g = h <= h_max
        if g and ray and h > 0.0:
            # Along the ray from the sensor, a point of height h > 0 lies
            # rho h / (h_o - h) before the plane (rho: its range).
            q0, q1, q2 = p[i, 0] - o[0], p[i, 1] - o[1], p[i, 2] - o[2]
            rho = np.sqrt(q0 * q0 + q1 * q1 + q2 * q2)
            g = rho * h <= max_residual * (h_o - h)
        mask[i] = g
    return mask, inliers, below


@njit(cache=True)
def _hypotheses(tri: np.ndarray, cos_tilt: float, seeds_z: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Step 1 in one pass: the planes ``n . p + d = 0`` through the point
    triplets ``tri`` (H, 3, 3; NED, m) whose unit normal, turned up
    (``n_z < 0``), is within ``acos(cos_tilt)`` of the vertical, then the
    horizontal planes at the heights ``seeds_z`` (NED z, m): (normals (K, 3),
    offsets (K,)). Each value is formed as numpy's ``cross``, ``einsum``
    ((x^2 + z^2) + y^2), division and sign flip form it, so the planes are
    bit for bit those of the numpy formulation."""
    h = tri.shape[0]
    normals = np.empty((h + seeds_z.size, 3))
    offsets = np.empty(h + seeds_z.size)
    k = 0
    for t in range(h):
        a0 = tri[t, 1, 0] - tri[t, 0, 0]
        a1 = tri[t, 1, 1] - tri[t, 0, 1]
        a2 = tri[t, 1, 2] - tri[t, 0, 2]
        b0 = tri[t, 2, 0] - tri[t, 0, 0]
        b1 = tri[t, 2, 1] - tri[t, 0, 1]
        b2 = tri[t, 2, 2] - tri[t, 0, 2]
        c0 = a1 * b2 - a2 * b1
        c1 = a2 * b0 - a0 * b2
        c2 = a0 * b1 - a1 * b0
        norm = math.sqrt((c0 * c0 + c2 * c2) + c1 * c1)
        if not norm > 1e-9:
            continue
        c0, c1, c2 = c0 / norm, c1 / norm, c2 / norm
        sign = -1.0 if c2 > 0.0 else 1.0
        c0, c1, c2 = c0 * sign, c1 * sign, c2 * sign
        if not -c2 >= cos_tilt:
            continue
        normals[k, 0], normals[k, 1], normals[k, 2] = c0, c1, c2
        offsets[k] = -((c0 * tri[t, 0, 0] + c2 * tri[t, 0, 2]) + c1 * tri[t, 0, 1])
        k += 1
    for j in range(seeds_z.size):
        normals[k, 0], normals[k, 1], normals[k, 2] = 0.0, 0.0, -1.0
        offsets[k] = seeds_z[j]  # height = -z + z_seed
        k += 1
    return normals[:k], offsets[:k]


@njit(cache=True)
def _height_seeds(z: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Heights (NED z, m) of the two horizontal seeds of step 1: the centres of
    the densest bin of the histogram of ``z`` over the bin ``edges`` and of
    the lowest bin (largest z) holding at least a tenth of its count. Bins
    are those of ``numpy.histogram`` with these edges (half-open, the last
    one closed)."""
    nb = edges.size - 1
    counts = np.zeros(nb, dtype=np.int64)
    last = edges[nb]
    for i in range(z.size):
        v = z[i]
        if v < edges[0] or v > last:
            continue
        # The bin: the last edge <= v (binary search), the last bin closed.
        lo, hi = 0, nb
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if edges[mid] <= v:
                lo = mid
            else:
                hi = mid
        counts[lo] += 1
    densest = 0
    for b in range(nb):
        if counts[b] > counts[densest]:
            densest = b
    lowest = densest
    for b in range(nb):
        if counts[b] >= 0.1 * counts[densest]:
            lowest = b
    out = np.empty(2)
    out[0] = 0.5 * (edges[densest] + edges[densest + 1])
    out[1] = 0.5 * (edges[lowest] + edges[lowest + 1])
    return out


@njit(cache=True)
def _gather_rows_t(p: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Rows ``idx`` of ``p`` (N, 3) as columns, (3, K): ``p[idx].T``, contiguous."""
    out = np.empty((3, idx.size))
    for j in range(idx.size):
        i = idx[j]
        out[0, j], out[1, j], out[2, j] = p[i, 0], p[i, 1], p[i, 2]
    return out


@njit(cache=True)
def _centred_band(r_t: np.ndarray, n: np.ndarray, d: float, width: float
                  ) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Step 3's band: the columns of ``r_t`` (rows x, y, z; NED, m) within
    ``width`` of the plane ``n . p + d = 0``, gathered in order, and their
    mean c (3,): (columns minus c (3, K), c). The mean is numpy's
    (``cols.mean(axis=1)``, pairwise), so the result is bit for bit that of
    the numpy formulation."""
    m = r_t.shape[1]
    n0, n1, n2 = n[0], n[1], n[2]
    x, y, z = r_t[0], r_t[1], r_t[2]
    keep = np.empty(m, dtype=np.int64)
    k = 0
    for i in range(m):
        # _height's order, on scalars; branch-free (a band keeps 15-35 % of
        # the subsample on the Sim II scans: the branch is unpredictable).
        h = x[i] * n0
        h += y[i] * n1
        h += z[i] * n2
        h += d
        keep[k] = i
        k += abs(h) <= width
    out = np.empty((3, k))
    for j in range(k):
        i = keep[j]
        out[0, j], out[1, j], out[2, j] = x[i], y[i], z[i]
    c = np.empty(3)
    if k == 0:
        return out, c
    for a in range(3):
        c[a] = pairwise_sum(out[a], np.int64(0), np.int64(k)) / k  # int64, not literals
    for a in range(3):
        ca = c[a]
        row = out[a]
        for j in range(k):
            row[j] -= ca
    return out, c
    for a in range(3):
        c[a] = pairwise_sum(out[a], np.int64(0), np.int64(k)) / k  # int64, not literals
    for a in range(3):
        for j in range(k):
            out[a, j] -= c[a]
    return out, c


def _tls_plane(q: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, float]:
    """Total-least-squares plane of points given as rows x, y, z centred on their
    mean ``c`` (``q``: shape (3, M)): (unit normal up, offset)."""
    rows = (q[0], q[1], q[2])
    cov = np.empty((3, 3))
    for i in range(3):
        for j in range(i, 3):
            cov[i, j] = cov[j, i] = np.dot(rows[i], rows[j])
    _, vecs = np.linalg.eigh(cov)
    n = vecs[:, 0]
    if n[2] > 0.0:
        n = -n
    return n, float(-n @ c)


def segment_ground(
    points: np.ndarray,
    params: GroundSegmentationParams = GroundSegmentationParams(),  # noqa: B008 (frozen)
    sensor_origin: np.ndarray | None = None,
    rng: np.random.Generator | None = None,
) -> GroundSegmentation:
    """Find the ground plane of one scan and the points that lie on it.

    Parameters
    ----------
    points : array_like, shape (N, 3)
        Scan points, NED world frame, m.
    params : GroundSegmentationParams
        Thresholds and sampler sizes (module docstring).
    sensor_origin : array_like, shape (3,), optional
        Sensor position, NED, m. When given, a plane is the ground only if
        the sensor is more than ``max_height_m`` above it, and a point above
        the plane is ground only if it lies at most ``max_range_residual_m``
        before the plane along its ray (range noise is along the ray).
    rng : numpy.random.Generator, optional
        Sampler; by default ``numpy.random.default_rng(params.seed)``, new at
        every call (deterministic).

    Returns
    -------
    GroundSegmentation
        The ground mask and plane, or "no ground" (``found`` False, mask all
        False).
    """
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {p.shape}")
    o = None
    if sensor_origin is not None:
        o = np.asarray(sensor_origin, dtype=float).reshape(-1)
        if o.shape != (3,) or not np.all(np.isfinite(o)):
            raise ValueError("sensor_origin must be a finite 3-vector")
    n = p.shape[0]
    if n < max(params.min_points, 3):
        return _no_ground(n)
    if rng is None:
        rng = np.random.default_rng(params.seed)
    band = float(params.fit_band_m)
    h_max = float(params.max_height_m)
    cos_tilt = math.cos(math.radians(params.max_tilt_deg))

    # 1. Hypotheses, scored on a subsample.
    s = p if n <= params.sample_points else p[rng.integers(0, n, params.sample_points)]
    s = np.ascontiguousarray(s)
    tri = s[rng.integers(0, s.shape[0], (params.ransac_hypotheses, 3))]
    # Height histogram (NED z) of the subsample: two horizontal seeds.
    z = s[:, 2]
    edges = np.arange(z.min(), z.max() + 4.0 * band, 2.0 * band)
    normals, offsets = _hypotheses(tri, cos_tilt, _height_seeds(z, edges))

    # 2. Scores: support minus a penalty for the points below.
    best = _best_hypothesis(s, normals, offsets, band, _BELOW_WEIGHT)
    nrm, off = normals[best], float(offsets[best])

    # 3. Refinement by total least squares.
    # Rows x, y, z (contiguous gathers); every point of a small scan.
    idx = np.arange(n) if n <= params.refine_points else rng.integers(0, n, params.refine_points)
    r_t = _gather_rows_t(p, idx)
    for k in range(params.refine_iterations + 1):
        width = band if k < params.refine_iterations else h_max
        q, c = _centred_band(r_t, np.ascontiguousarray(nrm), off, width)
        if q.shape[1] < 3:
            return _no_ground(n)
        nrm, off = _tls_plane(q, c)

    # 4. Acceptance, then the ground points.
    if -nrm[2] < cos_tilt:
        return _no_ground(n)
    h_o = 0.0
    if o is not None:
        h_o = float(o @ nrm + off)  # sensor height above the plane, m
        if not h_o > h_max:
            return _no_ground(n)
    mask, inliers, n_below = _ground_mask(
        np.ascontiguousarray(p), np.ascontiguousarray(nrm), off, h_max,
        _NO_SENSOR if o is None else o, h_o, float(params.max_range_residual_m),
    )
    if inliers < params.min_points or n_below > params.max_below_fraction * inliers:
        return _no_ground(n)
    nrm = nrm.copy()
    nrm.flags.writeable = False
    return GroundSegmentation(mask, nrm, off, inliers)
