"""Motion of structure clusters: a wall or a pole at rest, a lorry on the road not.

The onboard pipeline gives every part of a structure cluster (a cluster no
sphere fits, larger than ``StructureParams.max_part_radius_m``, standing on
the ground or thin: :func:`tubeavoid.perception.pipeline.perceive_scene`) to
guidance as a sphere. A part's centre is not a track: it moves from scan to
scan as the visible surface changes with the vehicle's own motion, so a
Kalman filter on it would read motion into a wall. :class:`StructureMotion`
instead registers each structure cluster of the scan onto the structure
points of the scan ``StructureParams.motion_lag_s`` earlier (both in the NED
world frame) and reads the cluster's velocity from the translation:

* Registration is translation-only ICP (iterated nearest neighbours on voxel
  centroids, trimmed to the closest fraction of the pairs), from zero
  translation. Surfaces that came into view since the earlier scan pair badly
  and are trimmed away; a face moving along itself is seen by its edges only.
* The registration is horizontal (north and east only). Structure that moves
  is a vehicle on the road; a pole's or a wall's edge whose visible length
  grows as the vehicle climbs would otherwise read as vertical motion (seen
  on an urban encounter: 2 m/s "down" for an edge at rest).
* A cluster is moving when the registered speed is at least
  ``motion_min_speed_mps``; its parts then carry that velocity (zero
  acceleration). Otherwise, and whenever the registration has too few pairs,
  too little overlap or no earlier scan, it is at rest: structure is static
  until seen to move, so a wall needs no convergence period before it is
  avoided, as before.

The threshold is set from measurement: on the scans of urban encounters the
registered speed of static structure stays well below it (``docs/SCENES.md``).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from tubeavoid.params import StructureParams
from tubeavoid.perception.split import voxel_centroids

__all__ = ["StructureMotion", "register_translation", "seen_through", "surface_normals"]

_ICP_ITERATIONS = 20
"""Most ICP iterations; a static cluster converges in 2-4, a cluster moving
3 m between the two scans in about 10."""
_ICP_TOLERANCE_M = 1e-3
"""ICP stops when the translation changes by less than this, m."""
_MIN_PAIRS = 8
"""Fewest voxel pairs for a registration to count (else: at rest)."""
_HORIZONTAL = np.array([1.0, 1.0, 0.0])
_NORMAL_NEIGHBOURS = 8
"""Neighbours of a voxel centroid whose least-variance axis is its normal."""
_OBSERVABLE = 0.05
"""A direction is constrained when the kept normals' scatter along it is at
least this fraction of the largest (a plane alone constrains one direction,
a corner three)."""


def surface_normals(points: np.ndarray, tree: cKDTree) -> np.ndarray:
    """Unit surface normal at each point: the least-variance axis of its neighbours.

    Parameters
    ----------
    points : ndarray, shape (M, 3)
        Voxel centroids, NED world frame, m (the data of ``tree``).
    tree : scipy.spatial.cKDTree
        Tree over ``points``.

    Returns
    -------
    ndarray, shape (M, 3)
        Unit normals (sign arbitrary), NED; from the ``_NORMAL_NEIGHBOURS``
        nearest points (fewer when there are fewer points).
    """
    k = min(_NORMAL_NEIGHBOURS, points.shape[0])
    _, idx = tree.query(points, k=k)
    nb = points[idx.reshape(points.shape[0], k)]
    d = nb - nb.mean(axis=1, keepdims=True)
    cov = np.einsum("mki,mkj->mij", d, d)
    return np.linalg.eigh(cov)[1][:, :, 0]


def register_translation(
    source: np.ndarray,
    target: cKDTree,
    normals: np.ndarray,
    max_pair_m: float,
    trim: float,
    initial: np.ndarray | None = None,
    horizontal: bool = False,
) -> tuple[np.ndarray, float] | None:
    """Translation that moves ``source`` onto ``target`` (trimmed point-to-plane ICP).

    Each step pairs every source point with its nearest target point, keeps
    the ``trim`` closest pairs and solves the least-squares translation
    along the target's normals. A direction that no kept normal constrains
    (a wall seen face-on only, sliding along itself) gets no translation:
    its motion is not observable, and it is left at rest.

    Parameters
    ----------
    source : ndarray, shape (N, 3)
        Points now (voxel centroids), NED world frame, m.
    target : scipy.spatial.cKDTree
        Tree over the earlier points, NED world frame, m.
    normals : ndarray, shape (M, 3)
        Unit normals of the target points (:func:`surface_normals`).
    max_pair_m : float
        Largest distance of a nearest-neighbour pair, m.
    trim : float
        Fraction of the closest pairs that each step uses, in (0, 1].
    initial : ndarray, shape (3,), optional
        Translation to start from, NED, m (default zero).
    horizontal : bool
        Fit the north and east components only (the down component stays
        that of ``initial``).

    Returns
    -------
    (ndarray, shape (3,), float) or None
        The translation (earlier minus now, NED, m) and its misfit: the mean
        distance from every moved source point to its nearest target point,
        each clipped at ``max_pair_m``, m. None when fewer than
        ``_MIN_PAIRS`` pairs lie within ``max_pair_m``.
    """
    shift = np.zeros(3) if initial is None else np.array(initial, dtype=float)
    tgt = target.data
    for _ in range(_ICP_ITERATIONS):
        moved = source + shift
        dist, idx = target.query(moved, distance_upper_bound=max_pair_m)
        ok = np.flatnonzero(np.isfinite(dist))
        if ok.size < _MIN_PAIRS:
            return None
        used = max(int(np.ceil(trim * ok.size)), _MIN_PAIRS)
        if used < ok.size:
            ok = ok[np.argpartition(dist[ok], used - 1)[:used]]
        n = normals[idx[ok]]
        r = np.einsum("ij,ij->i", n, tgt[idx[ok]] - moved[ok])
        if horizontal:
            n = n * _HORIZONTAL  # fit the north and east shift only
        a = n.T @ n
        b = n.T @ r
        w, u = np.linalg.eigh(a)
        inv = np.where(w > _OBSERVABLE * w[-1], 1.0 / np.maximum(w, 1e-300), 0.0)
        step = u @ (inv * (u.T @ b))
        shift = shift + step
        if float(np.sqrt(step @ step)) < _ICP_TOLERANCE_M:
            break
    dist = target.query(source + shift, distance_upper_bound=max_pair_m)[0]
    return shift, float(np.mean(np.minimum(dist, max_pair_m)))


def _bins(d: np.ndarray, az_res_deg: float, el_res_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Range and flat (elevation, azimuth) bin of each direction ``d`` (NED, m)."""
    r = np.sqrt(np.einsum("ij,ij->i", d, d))
    az = np.degrees(np.arctan2(d[:, 1], d[:, 0])) + 180.0
    el = np.degrees(np.arcsin(np.clip(-d[:, 2] / np.maximum(r, 1e-12), -1.0, 1.0))) + 90.0
    n_az = int(math.ceil(360.0 / az_res_deg))
    i_az = np.minimum((az / az_res_deg).astype(np.int64), n_az - 1)
    i_el = (el / el_res_deg).astype(np.int64)
    return r, i_el * n_az + i_az


@dataclass
class _Scan:
    time_s: float
    reps: np.ndarray
    points: np.ndarray | None = None
    origin: np.ndarray | None = None
    tree: cKDTree | None = field(default=None)
    normals: np.ndarray | None = field(default=None)
    depth: dict | None = field(default=None)

    def surface(self) -> tuple[cKDTree, np.ndarray]:
        """Tree and normals of the scan's structure points, built on first use."""
        if self.tree is None:
            self.tree = cKDTree(self.reps)
            self.normals = surface_normals(self.reps, self.tree)
        return self.tree, self.normals

    def ranges(self, az_res_deg: float, el_res_deg: float) -> tuple[np.ndarray, np.ndarray]:
        """Sorted occupied bins and the nearest return in each, of every point of the scan."""
        if self.depth is None:
            r, b = _bins(self.points - self.origin, az_res_deg, el_res_deg)
            order = np.lexsort((r, b))
            b, r = b[order], r[order]
            first = np.concatenate([[True], b[1:] != b[:-1]]) if b.size else b.astype(bool)
            self.depth = {"bins": b[first], "range": r[first]}
        return self.depth["bins"], self.depth["range"]


def seen_through(points: np.ndarray, earlier: _Scan, az_res_deg: float, el_res_deg: float,
                 tolerance_m: float) -> tuple[int, int]:
    """How many of ``points`` lay in free space on an earlier scan.

    A point was in free space when the earlier scan's nearest return in its
    direction and the 8 directions around it (seen from the earlier sensor
    origin, binned at the sensor's resolution) lies more than
    ``tolerance_m`` beyond it: rays passed through where the point is now.
    A direction without an earlier return (beyond range, or hidden) tells
    nothing.

    Parameters
    ----------
    points : ndarray, shape (N, 3)
        Points now, NED world frame, m.
    earlier : _Scan
        The earlier scan, with all its points and its sensor origin.
    az_res_deg, el_res_deg : float
        Bin size, degrees (the sensor's resolution).
    tolerance_m : float
        Range beyond the point from which the earlier ray passed it, m.

    Returns
    -------
    (int, int)
        Points in free space earlier, and points whose direction had an
        earlier return.
    """
    if earlier.points is None or earlier.points.shape[0] == 0 or points.shape[0] == 0:
        return 0, 0
    bins, near = earlier.ranges(az_res_deg, el_res_deg)
    r, b = _bins(points - earlier.origin, az_res_deg, el_res_deg)
    n_az = int(math.ceil(360.0 / az_res_deg))
    j = np.minimum(np.searchsorted(bins, b), bins.size - 1)
    known = bins[j] == b
    # The nearest earlier return over the bin and its 8 neighbours: a ray of
    # the next bin that passed just beside a pole's silhouette is no evidence
    # (measured: 16 of 140 voxels of a static pole "free" on one bin only).
    nearest = np.where(known, near[j], np.inf)
    for d_el in (-1, 0, 1):
        for d_az in (-1, 0, 1):
            if d_el == 0 and d_az == 0:
                continue
            q = b + d_el * n_az + d_az
            jq = np.minimum(np.searchsorted(bins, q), bins.size - 1)
            hit = bins[jq] == q
            nearest = np.where(hit, np.minimum(nearest, near[jq]), nearest)
    free = known & (nearest > r + tolerance_m)
    return int(np.count_nonzero(free)), int(np.count_nonzero(known))


class StructureMotion:
    """Velocity of each structure cluster from the scans of the last ``motion_lag_s``.

    Parameters
    ----------
    params : StructureParams
        ``track_motion`` and the ``motion_*`` settings.
    az_res_deg, el_res_deg : float
        The LiDAR's angular resolution, degrees (the free-space test bins
        the earlier scan's returns at it).
    """

    def __init__(self, params: StructureParams, az_res_deg: float = 0.5,
                 el_res_deg: float = 0.5) -> None:
        self.params = params
        self._res = (az_res_deg, el_res_deg)
        self._history: deque[_Scan] = deque()
        self._moving: list[np.ndarray] = []

    def reset(self) -> None:
        """Forget every earlier scan."""
        self._history.clear()
        self._moving = []

    def _reference(self, time_s: float) -> _Scan | None:
        """The kept scan whose age is closest to the lag, if at least half of it."""
        lag = self.params.motion_lag_s
        best, best_err = None, np.inf
        for scan in self._history:
            age = time_s - scan.time_s
            if age >= 0.5 * lag - 1e-9 and abs(age - lag) < best_err:
                best, best_err = scan, abs(age - lag)
        return best

    def update(
        self,
        time_s: float,
        clusters: Sequence[np.ndarray],
        points: np.ndarray | None = None,
        origin: np.ndarray | None = None,
    ) -> np.ndarray:
        """Velocity of each structure cluster of a scan, then remember the scan.

        Parameters
        ----------
        time_s : float
            Scan time, s (increasing from call to call).
        clusters : sequence of ndarray, shape (N_k, 3)
            The scan's structure clusters, NED world frame, m (may be empty).
        points : ndarray, shape (N, 3), optional
            Every finite return of the scan, NED, m (ground included): the
            free-space test of later scans looks through them. Without them
            no later scan can confirm a motion, and every cluster is at rest.
        origin : ndarray, shape (3,), optional
            Sensor position of the scan, NED, m (needed with ``points``).

        Returns
        -------
        ndarray, shape (len(clusters), 3)
            Velocity of each cluster, NED, m/s: zero when it is at rest or
            its motion cannot be told.
        """
        p = self.params
        out = np.zeros((len(clusters), 3))
        if not p.track_motion:
            return out
        reps = [voxel_centroids(c, p.motion_voxel_m)[0] for c in clusters]
        ref = self._reference(time_s)
        if ref is not None and ref.reps.shape[0] >= _MIN_PAIRS and ref.points is not None:
            dt = time_s - ref.time_s
            tree, normals = ref.surface()
            max_pair = p.motion_max_speed_mps * dt + 2.0 * p.motion_voxel_m
            # Start from rest, and from every velocity measured on the previous
            # scan: a face sliding along itself pairs at rest as well as at its
            # true shift, and the best misfit over all points tells them apart.
            starts = [None] + [-v * dt for v in self._moving]
            for k, src in enumerate(reps):
                if src.shape[0] < _MIN_PAIRS:
                    continue
                best = None
                for start in starts:
                    reg = register_translation(src, tree, normals, max_pair, p.motion_trim,
                                               start, horizontal=True)
                    if reg is not None and (best is None or reg[1] < best[1]):
                        best = reg
                if best is None:
                    continue
                velocity = -best[0] / dt
                speed = float(np.sqrt(velocity @ velocity))
                if not p.motion_min_speed_mps <= speed <= p.motion_max_speed_mps:
                    continue
                # Registration also "moves" a wall whose visible end shifts at
                # the range limit or behind an occluder. A structure that moved
                # stands now where the earlier scan saw through: confirm it.
                free, known = seen_through(src, ref, *self._res, p.motion_free_tolerance_m)
                if free >= p.motion_min_free_voxels and free >= p.motion_free_fraction * known:
                    out[k] = velocity
        self._moving = [v for v in out if v.any()]
        keep_from = time_s - 1.5 * p.motion_lag_s
        while self._history and self._history[0].time_s < keep_from:
            self._history.popleft()
        if reps and points is not None and origin is not None:
            # A copy: the caller may reuse its buffer for the next scan.
            self._history.append(_Scan(time_s, np.concatenate(reps),
                                       np.array(points, dtype=float),
                                       np.array(origin, dtype=float).reshape(3)))
        else:
            self._history.append(_Scan(time_s, np.zeros((0, 3))))
        return out
