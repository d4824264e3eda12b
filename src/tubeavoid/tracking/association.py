"""Cluster-to-track association and the CL1..CL6 cases (paper Sec. IV, Table 2).

Two stages, as the paper describes:

1. Converged tracks (past the convergence period). The track's predicted
   centre path between its last state and the current scan is sampled with
   eq. (2), and "the cluster that merges with the samples" when single linkage
   at cutoff d_ct is run again belongs to the track. The samples are obstacle
   centres while the returns lie on the surface, about a radius away, so a
   literal merge would only happen for obstacles smaller than d_ct. The
   samples are therefore taken as the track's predicted sphere (its body
   radius rho about each sample): a cluster merges with the track when one of
   its points lies within rho + d_ct of a sample, i.e. within d_ct of the
   swept predicted surface. Three refinements keep tracks through encounters
   the paper does not discuss: a track takes only the points within that
   reach (the rest of a cluster it merges with, e.g. a new obstacle touching
   its own, is re-clustered at d_ct and competes as a separate cluster); a
   cluster that merges with several converged tracks (the clouds of two
   obstacles closer than d_ct form one cluster) is split between them, each
   point going to the track whose predicted surface at the current time is
   nearest; a track that merges with several clusters (its cloud cut in pieces
   by an occluding obstacle, or rim returns split off) takes all of them.
2. Tracks still in their transient phase: eq. (15), the cluster whose measured
   centre is nearest the track's previous measured centre, within a gate,
   among the clusters (and pieces) no converged track took.

No point goes to two tracks; stage-2 conflicts are settled greedily in order
of increasing distance, so the closest pair wins. Clusters left over start new
tracks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from tubeavoid.perception.clustering import cluster_points
from tubeavoid.tracking.kalman import predict_positions


def classify_cl(n_prev: int, n_now: int) -> str:
    """Table 2 case from the numbers of clusters at the previous and current scan.

    Parameters
    ----------
    n_prev, n_now : int
        Cluster counts n_k and n_{k+1}.

    Returns
    -------
    str
        "CL1": more clusters, none before; "CL2": more clusters, some before;
        "CL3": fewer, none now; "CL4": fewer, some now; "CL5": same, nonzero;
        "CL6": none before or now.
    """
    if n_now > n_prev:
        return "CL1" if n_prev == 0 else "CL2"
    if n_now < n_prev:
        return "CL3" if n_now == 0 else "CL4"
    return "CL5" if n_now != 0 else "CL6"


def trajectory_samples(x: np.ndarray, dt: float, n_samples: int) -> np.ndarray:
    """Points on a track's predicted centre path over [0, dt] after its last state, eq. (2).

    Parameters
    ----------
    x : ndarray, shape (9,)
        Track state at its last update, NED world, SI units.
    dt : float
        Time from that state to the current scan, s.
    n_samples : int
        Number of samples (at least 2), evenly spaced in time.

    Returns
    -------
    ndarray, shape (n_samples, 3)
        Centre positions, NED world, m; the last one is the predicted centre now.
    """
    return predict_positions(x, np.linspace(0.0, dt, max(int(n_samples), 2)))


@dataclass(frozen=True)
class Association:
    """Result of :func:`associate`.

    Cluster indices 0..C-1 are the input clusters; C + e is ``pieces[e]``, a
    part of an input cluster that no converged track's predicted sphere
    reached (re-clustered at d_ct), e.g. a new obstacle touching a tracked one.

    Attributes
    ----------
    rows : tuple of tuple of (int, ndarray)
        Per track, the (cluster index, row indices into that cluster) parts it
        takes; empty for a track that got nothing.
    pieces : tuple of (int, ndarray)
        (input cluster, row indices) of each piece.
    new_clusters : ndarray, int
        Cluster indices (input clusters or pieces) no track took, ascending.
    n_input : int
        C, the number of input clusters.
    """

    rows: tuple[tuple[tuple[int, np.ndarray], ...], ...]
    pieces: tuple[tuple[int, np.ndarray], ...]
    new_clusters: np.ndarray
    n_input: int

    def cluster(self, index: int, clusters: list[np.ndarray]) -> np.ndarray:
        """Points (NED, m) of an input cluster or of a piece, shape (N, 3)."""
        if index < self.n_input:
            return clusters[index]
        j, r = self.pieces[index - self.n_input]
        return clusters[j][r]

    def points(self, track: int, clusters: list[np.ndarray]) -> np.ndarray:
        """Points (NED, m) a track takes, shape (N, 3); read-only use (may be
        a view of a cluster's points)."""
        parts = []
        for j, r in self.rows[track]:
            pts = self.cluster(j, clusters)
            # r is sorted and unique: as long as the cluster, it is all of it.
            parts.append(pts if r.size == pts.shape[0] else pts[r])
        if len(parts) == 1:
            return parts[0]
        return np.concatenate(parts) if parts else np.zeros((0, 3))

    def whole_cluster(self, track: int, clusters: list[np.ndarray]) -> int | None:
        """The input cluster index if the track took exactly one whole input
        cluster, else None."""
        parts = self.rows[track]
        if len(parts) == 1 and parts[0][0] < self.n_input:
            j, r = parts[0]
            if r.size == clusters[j].shape[0]:
                return j
        return None


_REACH_SLACK = 1e-9
"""Relative slack of the samples' bounding ball in the reach test: far above
the rounding of the squared distances (a few 1e-16), so a point the ball
test skips is out of reach in the pairwise test too."""


@njit(cache=True)
def _within_reach_kernel(points: np.ndarray, samples: np.ndarray, r2: float) -> np.ndarray:
    n, m = points.shape[0], samples.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    # Bounding ball of the samples (their mean, radius rs): a point farther
    # than reach + rs from its centre is out of every sample's reach
    # (triangle inequality, with _REACH_SLACK over the rounding), so only
    # the points inside it are tested sample by sample.
    c0, c1, c2 = 0.0, 0.0, 0.0
    for s in range(m):
        c0 += samples[s, 0]
        c1 += samples[s, 1]
        c2 += samples[s, 2]
    c0, c1, c2 = c0 / m, c1 / m, c2 / m
    rs = 0.0
    for s in range(m):
        dx, dy, dz = samples[s, 0] - c0, samples[s, 1] - c1, samples[s, 2] - c2
        rs = max(rs, math.sqrt(dx * dx + dy * dy + dz * dz))
    ball = (math.sqrt(r2) + rs) * (1.0 + _REACH_SLACK) + _REACH_SLACK
    ball2 = ball * ball
    for i in range(n):
        px, py, pz = points[i, 0], points[i, 1], points[i, 2]
        dx, dy, dz = px - c0, py - c1, pz - c2
        if dx * dx + dy * dy + dz * dz > ball2:
            continue
        for s in range(m):
            dx, dy, dz = px - samples[s, 0], py - samples[s, 1], pz - samples[s, 2]
            if (dx * dx + dz * dz) + dy * dy <= r2:
                out[i] = True
                break
    return out


def _within_reach(points: np.ndarray, samples: np.ndarray, reach: float) -> np.ndarray:
    """Rows of ``points`` (N, 3) within ``reach`` of some row of ``samples`` (S, 3):
    ``min_s |p - s|^2 <= reach^2``, pair by pair (compiled, cached), stopping
    at the first sample in reach."""
    if points.shape[0] == 0 or samples.shape[0] == 0:
        return np.zeros(points.shape[0], dtype=bool)
    return _within_reach_kernel(
        np.ascontiguousarray(points, dtype=np.float64),
        np.ascontiguousarray(samples, dtype=np.float64),
        float(reach) * float(reach),
    )


@njit(cache=True)
def _nearest_surface(points, now, rho, within) -> tuple[np.ndarray, np.ndarray]:
    """Per point, the owner (column) whose predicted surface ``|p - now_k| = rho_k``
    is nearest among those reaching it (``within``), first on ties, and
    whether any reaches it."""
    n, k_own = points.shape[0], now.shape[0]
    pick = np.zeros(n, dtype=np.int64)
    reached = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        best = np.inf
        for k in range(k_own):
            if not within[i, k]:
                continue
            reached[i] = True
            dx = points[i, 0] - now[k, 0]
            dy = points[i, 1] - now[k, 1]
            dz = points[i, 2] - now[k, 2]
            surf = abs(math.sqrt(dx * dx + dy * dy + dz * dz) - rho[k])
            if surf < best:
                best, pick[i] = surf, k
    return pick, reached


@njit(cache=True)
def _rows_by_owner(pick: np.ndarray, reached: np.ndarray, k_own: int):
    """Rows of a shared cluster grouped by owner, each group ascending:
    ``order[bounds[k]:bounds[k + 1]]`` is ``flatnonzero(reached & (pick == k))``
    and ``order[bounds[k_own]:]`` is ``flatnonzero(~reached)``, in one pass."""
    bounds = np.zeros(k_own + 2, dtype=np.int64)
    for i in range(pick.size):
        bounds[(pick[i] if reached[i] else k_own) + 1] += 1
    for k in range(k_own + 1):
        bounds[k + 1] += bounds[k]
    pos = bounds[:-1].copy()
    order = np.empty(pick.size, dtype=np.int64)
    for i in range(pick.size):
        k = pick[i] if reached[i] else k_own
        order[pos[k]] = i
        pos[k] += 1
    return order, bounds


def _greedy(cost: np.ndarray, gate: float) -> list[tuple[int, int]]:
    """Greedy one-to-one matching on cost <= gate, cheapest first."""
    if cost.size == 0:
        return []
    flat = np.argsort(cost, axis=None, kind="stable")
    rows, cols = np.unravel_index(flat, cost.shape)
    used_r = np.zeros(cost.shape[0], dtype=bool)
    used_c = np.zeros(cost.shape[1], dtype=bool)
    pairs = []
    for r, c in zip(rows, cols, strict=True):
        if not cost[r, c] <= gate:
            break
        if used_r[r] or used_c[c]:
            continue
        used_r[r] = used_c[c] = True
        pairs.append((int(r), int(c)))
    return pairs


def associate(
    samples: np.ndarray,
    body_radii: np.ndarray,
    prev_centers: np.ndarray,
    converged: np.ndarray,
    clusters: list[np.ndarray],
    centers: np.ndarray,
    extents: np.ndarray,
    cutoff_m: float,
    gate_m: float,
    min_points: int = 1,
) -> Association:
    """Assign the current clusters (or parts of them) to existing tracks.

    See the module docstring for the rules.

    Parameters
    ----------
    samples : ndarray, shape (T, S, 3)
        Each track's predicted centre path from its last state to now, eq. (2)
        (:func:`trajectory_samples`), NED world, m. The last sample is the
        predicted centre now.
    body_radii : ndarray, shape (T,)
        Radius of each track's obstacle without the safety margin, m.
    prev_centers : ndarray, shape (T, 3)
        Measured centre at each track's last update, NED world, m (eq. 15).
    converged : ndarray, shape (T,), bool
        Track is past its convergence period (stage 1); others use stage 2.
    clusters : list of ndarray, each shape (N_j, 3)
        Points of each current cluster, NED world, m.
    centers : ndarray, shape (C, 3)
        Measured bounding-sphere centres of the clusters, NED world, m.
    extents : ndarray, shape (C,)
        Largest distance from each centre to a point of its cluster, m.
    cutoff_m : float
        Single-linkage cutoff d_ct, m.
    gate_m : float
        Largest centre displacement accepted by eq. (15), m.
    min_points : int
        Smallest piece of a partly claimed cluster kept as a cluster.

    Returns
    -------
    Association
    """
    samples = np.asarray(samples, dtype=np.float64)
    n_t = samples.shape[0] if samples.ndim == 3 else 0
    n_c = len(clusters)
    rows: list[list[tuple[int, np.ndarray]]] = [[] for _ in range(n_t)]
    if n_t == 0 or n_c == 0:
        return Association(tuple(tuple(r) for r in rows), (), np.arange(n_c), n_c)
    centers = np.asarray(centers, dtype=np.float64).reshape(n_c, 3)
    extents = np.asarray(extents, dtype=np.float64).reshape(n_c)
    body_radii = np.asarray(body_radii, dtype=np.float64)
    converged = np.asarray(converged, dtype=bool)
    taken = np.zeros(n_c, dtype=bool)

    # Stage 1: merge test against each converged track's swept predicted sphere.
    # Cluster j's points lie within extents[j] of its centre, so the centre's
    # distance to the path bounds every point's: often all points are in reach.
    claims: dict[int, list[tuple[int, np.ndarray | None]]] = {}
    conv = np.flatnonzero(converged)
    if conv.size:
        reach = body_radii[conv] + cutoff_m
        diff = centers[None, :, None, :] - samples[conv][:, None, :, :]
        dc = np.sqrt(np.min(np.einsum("tcsk,tcsk->tcs", diff, diff), axis=2))
        for a, j in zip(*np.nonzero(dc - extents[None, :] <= reach[:, None]), strict=True):
            i = int(conv[a])
            if dc[a, j] + extents[j] <= reach[a]:
                claims.setdefault(int(j), []).append((i, None))
                continue
            within = _within_reach(clusters[j], samples[i], float(reach[a]))
            if within.any():
                claims.setdefault(int(j), []).append((i, within))

    leftovers: list[tuple[int, np.ndarray]] = []
    for j, claim in sorted(claims.items()):
        taken[j] = True
        n_j = clusters[j].shape[0]
        owners = [i for i, _ in claim]
        if len(owners) == 1:
            m = claim[0][1]
            r = np.arange(n_j) if m is None else np.flatnonzero(m)
            if r.size:
                rows[owners[0]].append((j, r))
            if r.size < n_j:
                leftovers.append((j, np.flatnonzero(~m)))
            continue
        # Several obstacles in one cluster: each point to the nearest
        # predicted surface (at the current time) among the tracks reaching it.
        within = np.column_stack([np.ones(n_j, bool) if m is None else m for _, m in claim])
        pick, reached = _nearest_surface(
            np.ascontiguousarray(clusters[j], dtype=np.float64),
            np.ascontiguousarray(samples[owners, -1]),
            np.ascontiguousarray(body_radii[owners]),
            within,
        )
        order, bounds = _rows_by_owner(pick, reached, len(owners))
        for k, i in enumerate(owners):
            if bounds[k + 1] > bounds[k]:
                rows[i].append((j, order[bounds[k] : bounds[k + 1]]))
        if bounds[-1] > bounds[-2]:
            leftovers.append((j, order[bounds[-2] :]))

    # Points no predicted sphere reached: re-clustered, they compete as clusters.
    pieces: list[tuple[int, np.ndarray]] = []
    for j, r in leftovers:
        lab = cluster_points(clusters[j][r], cutoff_m)
        for k in range(int(lab.max()) + 1):
            sub = r[lab == k]
            if sub.size >= min_points:
                pieces.append((j, sub))
    cand_centers = np.concatenate(
        [centers, np.array([clusters[j][r].mean(axis=0) for j, r in pieces]).reshape(-1, 3)]
    )
    cand_sizes = [c.shape[0] for c in clusters] + [r.size for _, r in pieces]
    taken = np.concatenate([taken, np.zeros(len(pieces), dtype=bool)])

    # Stage 2: eq. (15) for transient tracks, among the clusters left.
    trans = np.flatnonzero(~converged)
    free = np.flatnonzero(~taken)
    if trans.size and free.size:
        prev = np.asarray(prev_centers, dtype=np.float64)[trans]
        cost = np.linalg.norm(prev[:, None, :] - cand_centers[free][None, :, :], axis=2)  # eq. (15)
        for a, b in _greedy(np.where(np.isfinite(cost), cost, np.inf), gate_m):
            j = int(free[b])
            rows[int(trans[a])].append((j, np.arange(cand_sizes[j])))
            taken[j] = True
    return Association(tuple(tuple(r) for r in rows), tuple(pieces), np.flatnonzero(~taken), n_c)
