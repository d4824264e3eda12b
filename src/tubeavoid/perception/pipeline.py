"""Perception stage of the onboard pipeline: one scan's points -> clusters -> bounding spheres.

:func:`perceive` is the stage's public entry point (paper Sec. II-B1 and IV):
single-linkage clustering at d_ct (:func:`~tubeavoid.perception.cluster_points`),
a bounding sphere per cluster with the safety margin
(:mod:`tubeavoid.perception.bounding`), rim fragments merged back into the
sphere whose surface they lie on, and clusters smaller than
``min_cluster_points`` dropped. Its parameters are the perception fields of
:class:`~tubeavoid.params.TrackingParams` (``cluster_cutoff_m``,
``safety_margin_m``, ``center_estimator``, ``sphere_fit_*``,
``fragment_surface_tol_m``, ``min_cluster_points``), the ``[tracking]`` table
of a scenario file.

:func:`bound_point_sets` gives the bounding spheres of arbitrary point sets
with the same settings; the tracker uses it for the parts of a merged cloud
that association splits between tracks.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from tubeavoid.params import TrackingParams
from tubeavoid.perception.bounding import (
    BoundingSphere,
    _grouped_spheres,
    group_by_label,
    surface_fragment_groups,
)
from tubeavoid.perception.clustering import cluster_points

__all__ = ["PerceptionOutput", "bound_point_sets", "perceive"]


@dataclass(frozen=True)
class PerceptionOutput:
    """Clusters of one scan and their bounding spheres.

    Attributes
    ----------
    spheres : tuple of BoundingSphere
        One per cluster: centre (NED, m) and r_s (m, margin included).
    clusters : tuple of ndarray, each shape (N_k, 3)
        The points of each cluster, NED, m, in the order of ``spheres``.
    """

    spheres: tuple[BoundingSphere, ...]
    clusters: tuple[np.ndarray, ...]

    @property
    def n_clusters(self) -> int:
        """Number of clusters."""
        return len(self.spheres)


def _spheres_grouped(
    P: np.ndarray,
    starts: np.ndarray,
    g: np.ndarray,
    params: TrackingParams,
    sensor_origin: np.ndarray | None,
) -> list[BoundingSphere]:
    return _grouped_spheres(
        P,
        starts,
        g,
        params.safety_margin_m,
        sensor_origin,
        params.center_estimator,
        params.sphere_fit_min_points,
        params.sphere_fit_max_center_std_m,
        params.sphere_fit_max_rms_m,
        params.sphere_fit_max_radius_m,
    )


def bound_point_sets(
    sets: Sequence[np.ndarray],
    params: TrackingParams,
    sensor_origin: np.ndarray | None = None,
) -> list[BoundingSphere]:
    """Bounding sphere of each point set, with ``params``' fit settings and margin.

    Parameters
    ----------
    sets : sequence of ndarray, each shape (N_k, 3), N_k >= 1
        Finite points, NED world, m.
    params : TrackingParams
        Margin and sphere-fit settings.
    sensor_origin : ndarray, shape (3,), optional
        Sensor position at scan time, NED world, m.

    Returns
    -------
    list of BoundingSphere
        One per set, in order.
    """
    if not sets:
        return []
    sizes = np.array([s.shape[0] for s in sets], dtype=np.int64)
    g = np.repeat(np.arange(len(sets), dtype=np.int64), sizes)
    P = np.concatenate(sets).astype(np.float64, copy=False)
    if np.all(sizes > 0):
        # Already grouped in label order: what group_by_label would return.
        starts = np.concatenate([[0], np.cumsum(sizes[:-1])])
    else:
        P, starts, g = group_by_label(P, g)
    return _spheres_grouped(P, starts, g, params, sensor_origin)


def perceive(
    points: np.ndarray,
    params: TrackingParams | None = None,
    sensor_origin: np.ndarray | None = None,
) -> PerceptionOutput:
    """Cluster one scan and bound every cluster (the perception stage).

    Parameters
    ----------
    points : ndarray, shape (N, 3)
        LiDAR returns, NED world frame, m; N may be 0. Non-finite rows are
        ignored (the clustering labels them -1).
    params : TrackingParams, optional
        d_ct, margin, sphere-fit, fragment and minimum-size settings (defaults:
        the paper's).
    sensor_origin : ndarray, shape (3,), optional
        Sensor position at scan time, NED world, m: lets the sphere fit
        reject centres on the sensor's side of the points.

    Returns
    -------
    PerceptionOutput
        Clusters (rim fragments merged, those under ``min_cluster_points``
        dropped) with their bounding spheres.
    """
    p = params if params is not None else TrackingParams()
    points = np.asarray(points, dtype=np.float64)
    if points.size == 0:
        return PerceptionOutput((), ())
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {points.shape}")
    if points.shape[0] == 0:
        return PerceptionOutput((), ())
    labels = cluster_points(points, p.cluster_cutoff_m)
    # One sort by label serves the spheres and the per-cluster point sets.
    P, starts, g = group_by_label(points, labels)
    if starts.size == 0:
        return PerceptionOutput((), ())
    spheres = _spheres_grouped(P, starts, g, p, sensor_origin)
    groups = np.split(P, starts[1:])
    if p.center_estimator == "fit" and len(groups) > 1:
        merged = surface_fragment_groups(groups, spheres, p.fragment_surface_tol_m)
        if len(merged) < len(groups):
            groups = [np.concatenate([groups[m] for m in members]) for members in merged]
            multi = [k for k, members in enumerate(merged) if len(members) > 1]
            refit = bound_point_sets([groups[k] for k in multi], p, sensor_origin)
            spheres = [spheres[members[0]] for members in merged]
            for k, sph in zip(multi, refit, strict=True):
                spheres[k] = sph
    keep = [i for i, grp in enumerate(groups) if grp.shape[0] >= max(p.min_cluster_points, 1)]
    return PerceptionOutput(tuple(spheres[i] for i in keep), tuple(groups[i] for i in keep))
