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

import numpy as np

__all__ = ["part_radii", "split_cluster", "voxel_centroids"]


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
        Indices into ``points`` of each part, ascending within a part; the
        parts are disjoint and cover every point. One part (all indices) when
        the cluster is already within the bound.
    """
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {p.shape}")
    if not max_radius_m > 0.0:
        raise ValueError(f"max_radius_m must be > 0, got {max_radius_m!r}")
    if isinstance(min_points, bool) or not isinstance(min_points, int) or min_points < 1:
        raise ValueError(f"min_points must be an integer >= 1, got {min_points!r}")
    n = p.shape[0]
    if n == 0:
        return []
    done: list[np.ndarray] = []
    todo = [np.arange(n)]
    while todo:
        idx = todo.pop()
        q = p[idx]
        c = q.mean(axis=0)
        d = q - c
        if idx.size < 2 * min_points or np.max(np.einsum("ij,ij->i", d, d)) <= max_radius_m**2:
            done.append(idx)
            continue
        _, vecs = np.linalg.eigh(d.T @ d)
        s = d @ vecs[:, 2]  # along the principal axis
        lo, hi = float(s.min()), float(s.max())
        left = s < 0.5 * (lo + hi)
        k = int(np.count_nonzero(left))
        if k < min_points or idx.size - k < min_points:
            order = np.argsort(s, kind="stable")
            left = np.zeros(idx.size, dtype=bool)
            left[order[: idx.size // 2]] = True
        todo.append(idx[~left])
        todo.append(idx[left])
    done.sort(key=lambda a: int(a[0]))
    return done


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
    """
    cells = np.floor((points - points.min(axis=0)) / voxel_m).astype(np.int64)
    span = cells.max(axis=0) + 1
    key = (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]
    _, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    reps = np.column_stack(
        [np.bincount(inverse, weights=points[:, k]) for k in range(3)]
    ) / counts[:, None]
    return reps, inverse, counts
