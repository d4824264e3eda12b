"""Motion of structure clusters: a wall or a pole at rest, a lorry on the road not.

The onboard pipeline gives every part of a structure cluster (a cluster no
sphere fits, larger than ``StructureParams.max_part_radius_m``, standing on
the ground or thin: :func:`tubeavoid.perception.pipeline.perceive_scene`) to
guidance as a sphere. A part's centre is not a track: it moves from scan to
scan as the visible surface changes with the vehicle's own motion, so a
Kalman filter on it would read motion into a wall. :class:`StructureMotion`
compares each structure cluster with the scan ``StructureParams.motion_lag_s``
earlier (both in the NED world frame):

1. **Free space.** A structure that moved stands now where the earlier scan
   saw through (its rays went on to the ground behind); one at rest stands
   where the earlier rays ended on it. A cluster goes on only when enough of
   its points lie more than ``motion_free_tolerance_m`` in front of the
   nearest earlier return in their direction and the 8 directions around it
   (:func:`seen_through`). This test is cheap, and structure at rest rarely
   passes it, so it rarely pays for step 2.
2. **Registration.** Translation-only, point-to-plane ICP of the cluster's
   voxel centroids onto the earlier scan's structure, in the horizontal plane
   (a structure that moves is a vehicle on the road; a pole's edge whose
   visible length grows as the vehicle climbs would otherwise read as
   vertical motion). It starts from rest and from every velocity found on the
   previous scan and keeps the start of least misfit: a lorry's side slides
   along itself and pairs equally well at rest, its front face shows the
   motion. A direction that no visible face constrains gets no motion.
3. A registered speed within ``motion_min_speed_mps`` to
   ``motion_max_speed_mps`` is the cluster's velocity; its parts carry it
   (zero acceleration). Everything else is at rest: structure is static until
   seen to move, so a wall needs no convergence period before it is avoided.

Step 1 is needed: registration alone gave 1-8 m/s to static walls and poles
on urban encounters, as their visible ends moved at the range limit or
behind occluders (``docs/SCENES.md``).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from scipy.spatial import cKDTree

from tubeavoid.params import StructureParams
from tubeavoid.perception.split import voxel_centroids

__all__ = ["StructureMotion", "register_translation", "seen_through", "surface_normals"]

_ICP_ITERATIONS = 10
"""Most ICP iterations: a cap; starting from the previous scan's velocity a
moving lorry needs a few, from rest a shift of metres more."""
_ICP_TOLERANCE_M = 5e-3
"""ICP stops when the translation changes by less than this, m (0.01 m/s
over the 0.5 s lag)."""
_FAST = {"nsz", "arcp", "contract", "afn", "reassoc"}
"""numba fastmath flags of the depth-image kernels: reciprocal, contraction and
reassociation (about twice as fast), but not "ninf"/"nnan": the test compares
with inf (a bin without a return)."""
_MAX_SOURCE = 300
"""Most voxel centroids of a cluster that the registration moves (every k-th
beyond): its cost per iteration is one tree query of these."""
_MAX_VOXEL_POINTS = 8000
"""Most points of a cluster that are voxelised (every k-th beyond): a lorry
close by returns 30-40k, a few per 0.3 m voxel already fill its surface."""
_MAX_FREE_POINTS = 4000
"""Most points of a cluster that the free-space test looks at (every k-th
beyond; ``motion_min_free_points`` counts among these)."""
_MIN_PAIRS = 8
"""Fewest voxel pairs for a registration to count (else: at rest)."""
_HORIZONTAL = np.array([1.0, 1.0, 0.0])
_NORMAL_NEIGHBOURS = 8
"""Neighbours of a voxel centroid whose least-variance axis is its normal."""
_OBSERVABLE = 0.05
"""A direction is constrained when the kept normals' scatter along it is at
least this fraction of the number of pairs (a plane alone constrains one
direction, a corner three; a roof seen from above no horizontal one)."""


def surface_normals(points: np.ndarray, tree: cKDTree,
                    which: np.ndarray | None = None) -> np.ndarray:
    """Unit surface normal at each point: the least-variance axis of its neighbours.

    Parameters
    ----------
    points : ndarray, shape (M, 3)
        Voxel centroids, NED world frame, m (the data of ``tree``).
    tree : scipy.spatial.cKDTree
        Tree over ``points``.
    which : ndarray of int, optional
        Rows of ``points`` to compute (default: all).

    Returns
    -------
    ndarray, shape (M, 3) or (len(which), 3)
        Unit normals (sign arbitrary), NED; from the ``_NORMAL_NEIGHBOURS``
        nearest points (fewer when there are fewer points).
    """
    at = points if which is None else points[which]
    k = min(_NORMAL_NEIGHBOURS, points.shape[0])
    _, idx = tree.query(at, k=k)
    nb = points[idx.reshape(at.shape[0], k)]
    d = nb - nb.mean(axis=1, keepdims=True)
    cov = np.einsum("mki,mkj->mij", d, d)
    return np.linalg.eigh(cov)[1][:, :, 0]


def _thinned(points: np.ndarray, most: int) -> np.ndarray:
    """Every k-th row of ``points``, with k the least that keeps at most ``most``."""
    n = points.shape[0]
    return points if n <= most else points[:: -(-n // most)]


class _LazyNormals:
    """Normals of a tree's points, computed for the rows asked for and kept."""

    def __init__(self, points: np.ndarray, tree: cKDTree) -> None:
        self.points, self.tree = points, tree
        self.normals = np.zeros((points.shape[0], 3))
        self.done = np.zeros(points.shape[0], dtype=bool)

    def __getitem__(self, idx: np.ndarray) -> np.ndarray:
        missing = np.unique(idx[~self.done[idx]])
        if missing.size:
            self.normals[missing] = surface_normals(self.points, self.tree, missing)
            self.done[missing] = True
        return self.normals[idx]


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
    normals : ndarray, shape (M, 3), or indexable like one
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
        # Constrained: a scatter of at least _OBSERVABLE of the pairs' count (the
        # trace of the unprojected n n^T), absolute: a roof seen from above has
        # near-vertical normals, whose horizontal parts are only noise.
        inv = np.where(w > _OBSERVABLE * ok.size, 1.0 / np.maximum(w, 1e-300), 0.0)
        step = u @ (inv * (u.T @ b))
        norm = float(np.sqrt(step @ step))
        if norm > max_pair_m:
            step = step * (max_pair_m / norm)
        shift = shift + step
        if norm < _ICP_TOLERANCE_M:
            break
    dist = target.query(source + shift, distance_upper_bound=max_pair_m)[0]
    return shift, float(np.mean(np.minimum(dist, max_pair_m)))


@njit(cache=True, inline="always", fastmath=_FAST)
def _atan2_deg(y: float, x: float) -> float:  # pragma: no cover - numba
    """atan2 in degrees, within 1e-3 degrees (a polynomial: 4x cheaper than libm
    here). The bins of the earlier and the current points use the same one."""
    ax, ay = abs(x), abs(y)
    if ax == 0.0 and ay == 0.0:
        return 0.0
    swap = ay > ax
    z = ax / ay if swap else ay / ax
    z2 = z * z
    a = z * (0.99997726 + z2 * (-0.33262347 + z2 * (0.19354346 + z2 * (
        -0.11643287 + z2 * (0.05265332 + z2 * -0.01172120)))))
    if swap:
        a = 0.5 * math.pi - a
    if x < 0.0:
        a = math.pi - a
    if y < 0.0:
        a = -a
    return a * (180.0 / math.pi)


@njit(cache=True, inline="always", fastmath=_FAST)
def _ray(points, i, origin, az_res_deg, el_res_deg, n_az, n_el) -> tuple:  # pragma: no cover
    """Range (m; 0 at the origin) and (elevation row, azimuth column) of point i from origin."""
    dx = points[i, 0] - origin[0]
    dy = points[i, 1] - origin[1]
    dz = points[i, 2] - origin[2]
    h2 = dx * dx + dy * dy
    r = math.sqrt(h2 + dz * dz)
    # Bins centred on the sensor's rays (azimuth k * res from -180, elevation
    # -90 + j * res, tubeavoid.world.lidar): a ray on a bin edge would fall in
    # either bin by rounding and leave holes.
    ia = int(math.floor((_atan2_deg(dy, dx) + 180.0) * (1.0 / az_res_deg) + 0.5))
    # ``ia % n_az`` without an integer division: |atan2| <= 180 degrees puts
    # ia in [0, round(360 / res) + 1], below 2 n_az (n_az >= 8 at the
    # LiDAR's coarsest 45 degrees), where the two agree. (A non-finite point
    # gives a meaningless index here: the callers skip it by its range.)
    ia = ia - n_az if ia >= n_az else ia
    ie = int(math.floor((_atan2_deg(-dz, math.sqrt(h2)) + 90.0) * (1.0 / el_res_deg) + 0.5))
    return r, min(max(ie, 0), n_el - 1), ia


@njit(cache=True, fastmath=_FAST)
def _depth_image(points, origin, az_res_deg, el_res_deg, n_az, n_el):  # pragma: no cover - numba
    """Nearest return per (elevation, azimuth) bin seen from ``origin`` (inf: none), m."""
    img = np.full(n_el * n_az, np.inf)
    for i in range(points.shape[0]):
        r, ie, ia = _ray(points, i, origin, az_res_deg, el_res_deg, n_az, n_el)
        if not 0.0 < r < np.inf:  # at the origin, or a non-finite point
            continue
        k = ie * n_az + ia
        if r < img[k]:
            img[k] = r
    return img


@njit(cache=True, fastmath=_FAST)
def _free_count(points, origin, img, az_res_deg, el_res_deg, n_az, n_el,
                tolerance_m):  # pragma: no cover - numba
    """(free, known) of ``points`` against a depth image (see :func:`seen_through`)."""
    free = 0
    known = 0
    for i in range(points.shape[0]):
        r, ie, ia = _ray(points, i, origin, az_res_deg, el_res_deg, n_az, n_el)
        if not 0.0 < r < np.inf:  # at the origin, or a non-finite point
            continue
        if img[ie * n_az + ia] == np.inf:
            continue
        known += 1
        passed = True
        for de in range(-1, 2):
            e = min(max(ie + de, 0), n_el - 1)
            for da in range(-1, 2):
                # Every ray around must have returned from beyond the point: a
                # ray without a return may have been blocked by the point's own
                # surface at grazing incidence (no return, but no pass either).
                v = img[e * n_az + (ia + da) % n_az]
                if v == np.inf or v <= r + tolerance_m:
                    passed = False
        if passed:
            free += 1
    return free, known


@dataclass
class _Scan:
    time_s: float
    clusters: tuple[np.ndarray, ...]
    origin: np.ndarray | None = None
    voxel_m: float = 0.0  # the voxel edge of ``voxels``; unused without clusters
    reps: np.ndarray | None = field(default=None)
    cluster_reps: dict = field(default_factory=dict)
    tree: cKDTree | None = field(default=None)
    normals: _LazyNormals | None = field(default=None)
    image: np.ndarray | None = field(default=None)

    def surface(self) -> tuple[np.ndarray, cKDTree, _LazyNormals]:
        """Voxel centroids, their tree and normals of the scan's structure, built on first use."""
        if self.tree is None:
            self.reps = np.concatenate(
                [self.voxels(k) for k in range(len(self.clusters))])
            self.tree = cKDTree(self.reps)
            self.normals = _LazyNormals(self.reps, self.tree)
        return self.reps, self.tree, self.normals

    def voxels(self, k: int) -> np.ndarray:
        """Voxel centroids of cluster ``k`` (computed once: as the source of this
        scan's registration, and again as a later scan's target)."""
        if k not in self.cluster_reps:
            c = _thinned(self.clusters[k], _MAX_VOXEL_POINTS)
            self.cluster_reps[k] = voxel_centroids(c, self.voxel_m)[0]
        return self.cluster_reps[k]


def _grid_size(az_res_deg: float, el_res_deg: float) -> tuple[int, int]:
    """(azimuth columns, elevation rows) of the depth image, as the LiDAR's ray grid."""
    return max(int(round(360.0 / az_res_deg)), 1), int(round(180.0 / el_res_deg)) + 1


def seen_through(
    points: np.ndarray,
    earlier_points: np.ndarray,
    earlier_origin: np.ndarray,
    az_res_deg: float,
    el_res_deg: float,
    tolerance_m: float,
) -> tuple[int, int]:
    """How many of ``points`` lay in free space on an earlier scan.

    A point was in free space when the earlier rays in its direction and in
    the 8 directions around it (seen from the earlier sensor origin, bins of
    the sensor's resolution centred on its rays) all returned from more than
    ``tolerance_m`` beyond it: rays passed through where the point is now.
    A point whose own direction had no earlier return is not known; a
    neighbour without a return makes a known point not free (the ray may
    have been blocked without a return, at grazing incidence).

    Parameters
    ----------
    points : ndarray, shape (N, 3)
        Points now, NED world frame, m.
    earlier_points : ndarray, shape (M, 3)
        Every return of the earlier scan, NED world frame, m.
    earlier_origin : ndarray, shape (3,)
        Sensor position of the earlier scan, NED, m.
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
    n_az, n_el = _grid_size(az_res_deg, el_res_deg)
    pts = np.ascontiguousarray(points, dtype=np.float64)
    org = np.asarray(earlier_origin, dtype=np.float64).reshape(3)
    img = _depth_image(np.ascontiguousarray(earlier_points, dtype=np.float64), org,
                       float(az_res_deg), float(el_res_deg), n_az, n_el)
    return _free_count(pts, org, img, float(az_res_deg), float(el_res_deg), n_az, n_el,
                       float(tolerance_m))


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
        self._grid = _grid_size(az_res_deg, el_res_deg)  # (azimuth columns, elevation rows)
        self._history: deque[_Scan] = deque()
        self._moving: list[np.ndarray] = []

    def reset(self) -> None:
        """Forget every earlier scan."""
        self._history.clear()
        self._moving = []

    def _reference(self, time_s: float) -> _Scan | None:
        """The kept scan with structure whose age is closest to the lag, if at least half of it."""
        lag = self.params.motion_lag_s
        best, best_err = None, np.inf
        for scan in self._history:
            age = time_s - scan.time_s
            if scan.image is not None and age >= 0.5 * lag - 1e-9 and abs(age - lag) < best_err:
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

        :meth:`measure` then :meth:`commit`; see :meth:`measure` for the
        parameters. Returns the velocities, shape (len(clusters), 3), NED, m/s.
        """
        velocities, pending = self.measure(time_s, clusters, points, origin)
        self.commit(pending)
        return velocities

    def commit(self, pending: tuple) -> None:
        """Remember a measured scan (the second value of :meth:`measure`).

        Parameters
        ----------
        pending : tuple
            As returned by :meth:`measure`; nothing changes before this call,
            so a caller whose own update fails afterwards can drop it.
        """
        now, velocities = pending
        if not self.params.track_motion:
            return
        self._moving = [v for v in velocities if v.any()]
        keep_from = now.time_s - 1.5 * self.params.motion_lag_s
        while self._history and self._history[0].time_s < keep_from:
            self._history.popleft()
        self._history.append(now)

    def measure(
        self,
        time_s: float,
        clusters: Sequence[np.ndarray],
        points: np.ndarray | None = None,
        origin: np.ndarray | None = None,
    ) -> tuple[np.ndarray, tuple]:
        """Velocity of each structure cluster of a scan, without remembering it.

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
        velocities : ndarray, shape (len(clusters), 3)
            Velocity of each cluster, NED, m/s: zero when it is at rest or
            its motion cannot be told.
        pending : tuple
            The scan to remember, for :meth:`commit`.
        """
        p = self.params
        out = np.zeros((len(clusters), 3))
        if not p.track_motion:
            return out, (_Scan(time_s, ()), out)
        ref = self._reference(time_s)
        if clusters and points is not None and origin is not None:
            # The scan is kept as its depth image (built now, from the caller's
            # buffer: no copy of every return) and copies of its clusters.
            org = np.array(origin, dtype=np.float64).reshape(3)
            image = _depth_image(np.ascontiguousarray(points, dtype=np.float64), org,
                                 float(self._res[0]), float(self._res[1]), *self._grid)
            now = _Scan(time_s, tuple(np.array(c, dtype=np.float64) for c in clusters),
                        org, p.motion_voxel_m, image=image)
        else:
            now = _Scan(time_s, ())
        if ref is not None and now.clusters:  # a reference always has its depth image
            dt = time_s - ref.time_s
            az, el = self._res
            n_az, n_el = self._grid
            img = ref.image
            max_pair = p.motion_max_speed_mps * dt + 2.0 * p.motion_voxel_m
            # Start from rest, and from every velocity measured on the previous
            # scan: a face sliding along itself pairs at rest as well as at its
            # true shift, and the best misfit over all points tells them apart.
            starts = [None] + [-v * dt for v in self._moving]
            for k, cluster in enumerate(now.clusters):
                # A structure that moved stands now where the earlier scan saw
                # through; one at rest stands where the earlier rays ended on it.
                # This test comes first: it is cheap, and structure at rest rarely
                # reaches the registration (never, on the urban flights measured).
                free, known = _free_count(_thinned(cluster, _MAX_FREE_POINTS), ref.origin, img,
                                          az, el, n_az, n_el, p.motion_free_tolerance_m)
                if free < p.motion_min_free_points or free < p.motion_free_fraction * known:
                    continue
                src = _thinned(now.voxels(k), _MAX_SOURCE)
                _, tree, normals = ref.surface()
                if src.shape[0] < _MIN_PAIRS or tree.n < _MIN_PAIRS:
                    continue
                best = None
                for start in starts:
                    reg = register_translation(src, tree, normals, max_pair, p.motion_trim,
                                               start, horizontal=True)
                    if reg is not None and (best is None or reg[1] < best[1]):
                        best = reg
                if best is None:
                    continue
                # Registration also "moves" a wall whose visible end shifts at
                # the range limit or behind an occluder; the free-space test
                # above has already ruled that out.
                velocity = -best[0] / dt
                speed = float(np.sqrt(velocity @ velocity))
                if p.motion_min_speed_mps <= speed <= p.motion_max_speed_mps:
                    out[k] = velocity
        return out, (now, out)
