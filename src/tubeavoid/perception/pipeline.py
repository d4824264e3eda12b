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

:func:`perceive_scene` is the stage for a scene with the ground and static
structure (issue 17): the ground is segmented from the points alone
(:func:`tubeavoid.perception.ground.segment_ground`) and leaves the
clustering; then :func:`perceive` runs on the rest, and every cluster that is
structure (no sphere fits it, it reaches beyond
``StructureParams.max_part_radius_m``, and it stands on the ground or is
thin: a pole, a wall, a building; see :class:`~tubeavoid.params.StructureParams`) is cut
into parts of bounded radius (:func:`tubeavoid.perception.split.split_cluster`)
that are bounded as static spheres. On a scan without ground returns and
without structure it returns exactly :func:`perceive`'s output.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from tubeavoid.params import GroundSegmentationParams, StructureParams, TrackingParams
from tubeavoid.perception.bounding import (
    BoundingSphere,
    _grouped_spheres,
    group_by_label,
    surface_fragment_groups,
)
from tubeavoid.perception.clustering import cluster_points
from tubeavoid.perception.ground import GroundSegmentation, segment_ground
from tubeavoid.perception.numpy_order import centred
from tubeavoid.perception.split import _split_segments, group_rows, part_geometry, voxel_centroids

__all__ = ["PerceptionOutput", "SceneOutput", "bound_point_sets", "perceive", "perceive_scene"]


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


@dataclass(frozen=True)
class SceneOutput:
    """One scan split into the ground, static structure and sphere clusters.

    Attributes
    ----------
    ground : GroundSegmentation or None
        The ground mask (over the scan's points) and fitted plane; None when
        segmentation is switched off.
    moving : PerceptionOutput
        Clusters that are sphere obstacles (tracked as in the paper).
    static : PerceptionOutput
        Parts of the structure clusters: each sphere (``method`` "centroid")
        is centred on its part's centroid (for a cluster of more than 3000
        points, the centroid of the part's voxel centroids) with r_s =
        farthest point plus the safety margin, at most ``max_part_radius_m``
        plus the margin.
    structure : tuple of ndarray, shape (N_k, 3)
        The whole structure clusters (NED, m) that the parts were cut from,
        in the order of their parts.
    part_structure : tuple of int
        Index into ``structure`` of each part of ``static``.
    """

    ground: GroundSegmentation | None
    moving: PerceptionOutput
    static: PerceptionOutput
    structure: tuple[np.ndarray, ...] = ()
    part_structure: tuple[int, ...] = ()

    @property
    def floor_found(self) -> bool:
        """A ground plane was fitted on this scan."""
        return self.ground is not None and self.ground.found


_SPLIT_DIRECT_POINTS = 3000
"""Structure clusters up to this many points are split point by point; larger
ones (a wall a few metres away returns tens of thousands) on the centroids of
their occupied voxels (``_SPLIT_VOXEL_M``), which bounds the cost per scan."""
_SPLIT_VOXEL_M = 0.15
"""Voxel edge of the split of large structure clusters, m: a point lies within
the voxel diagonal (0.26 m) of its voxel's centroid, so the voxels are split
at ``max_part_radius_m`` minus that and the bound holds for every point."""


def _part_sphere(points: np.ndarray, center: np.ndarray, margin_m: float,
                 centroid: np.ndarray, extent_m: float) -> BoundingSphere:
    """Sphere of a static part about ``center``: encloses every point (its
    largest distance from the centre is ``extent_m``), plus the margin."""
    return BoundingSphere(center, extent_m + margin_m, int(points.shape[0]), "centroid",
                          centroid, float("nan"), float("nan"), extent_m)


def _split_structure(
    cluster: np.ndarray, max_radius_m: float, min_points: int
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, float]]:
    """Parts of a structure cluster as (points, centre, centroid, extent):
    every point of a part lies within ``max_radius_m`` of its centre (NED, m),
    and at most ``extent`` from it."""
    c = np.ascontiguousarray(cluster, dtype=np.float64)
    if c.shape[0] <= _SPLIT_DIRECT_POINTS:
        rows, starts = _split_segments(c, float(max_radius_m) ** 2, min_points)
        centres, centroids, extents = part_geometry(c, rows, starts, c, rows, starts)
    else:
        v = _SPLIT_VOXEL_M
        reps, inverse, _ = voxel_centroids(c, v)
        # |p - c| <= |p - rep| + |rep - c| <= sqrt(3) v + (max_radius - sqrt(3) v),
        # with c the part's centroid of voxel centroids.
        inner = max(max_radius_m - np.sqrt(3.0) * v, 0.5 * max_radius_m)
        vrows, vstarts = _split_segments(reps, float(inner) ** 2, 1)
        part_of_voxel = np.empty(reps.shape[0], dtype=np.int64)
        for k in range(vstarts.size - 1):
            part_of_voxel[vrows[vstarts[k]:vstarts[k + 1]]] = k
        rows, starts = group_rows(part_of_voxel[inverse], vstarts.size - 1)
        centres, centroids, extents = part_geometry(c, rows, starts, reps, vrows, vstarts)
    return [(c[rows[starts[k]:starts[k + 1]]], centres[k], centroids[k], float(extents[k]))
            for k in range(starts.size - 1)]


def _is_structure(
    cluster: np.ndarray, floor: GroundSegmentation | None, st: StructureParams
) -> bool:
    """The cluster stands on the fitted ground, or is thin (a wall, a pole)."""
    if floor is not None and float(np.min(floor.height_above(cluster))) <= st.ground_contact_m:
        return True
    d, _ = centred(np.ascontiguousarray(cluster))  # cluster - cluster.mean(axis=0), compiled
    smallest = float(np.linalg.eigvalsh(d.T @ d)[0]) / cluster.shape[0]
    return smallest <= st.thin_std_m**2


def perceive_scene(
    points: np.ndarray,
    params: TrackingParams | None = None,
    sensor_origin: np.ndarray | None = None,
    ground: GroundSegmentationParams | None = None,
    structure: StructureParams | None = None,
) -> SceneOutput:
    """Ground, static structure and sphere clusters of one scan.

    Parameters
    ----------
    points : ndarray, shape (N, 3)
        Finite LiDAR returns, NED world frame, m; N may be 0.
    params : TrackingParams, optional
        Clustering and bounding settings of :func:`perceive`.
    sensor_origin : ndarray, shape (3,), optional
        Sensor position at scan time, NED world, m (the ground test uses it:
        the sensor must be above the plane, and a point is ground only close
        to the plane along its own ray).
    ground : GroundSegmentationParams, optional
        Defaults if omitted; ``enabled=False`` skips the segmentation.
    structure : StructureParams, optional
        Defaults if omitted; ``enabled=False`` tracks every cluster as a sphere.

    Returns
    -------
    SceneOutput
        With no ground found and no structure cluster, ``moving`` is exactly
        ``perceive(points, params, sensor_origin)``.
    """
    p = params if params is not None else TrackingParams()
    g = ground if ground is not None else GroundSegmentationParams()
    st = structure if structure is not None else StructureParams()
    pts = np.asarray(points, dtype=np.float64)
    seg = None
    if g.enabled and pts.ndim == 2 and pts.shape[0] > 0:
        seg = segment_ground(pts, g, sensor_origin)
        if seg.found and seg.n_ground:
            pts = pts[~seg.mask]
    out = perceive(pts, p, sensor_origin)
    empty = PerceptionOutput((), ())
    if not st.enabled or not out.spheres:
        return SceneOutput(seg, out, empty)
    limit = st.max_part_radius_m
    floor = seg if seg is not None and seg.found else None
    structure_idx = [
        k for k, sph in enumerate(out.spheres)
        if sph.method != "fit" and sph.extent_m > limit
        and _is_structure(out.clusters[k], floor, st)
    ]
    if not structure_idx:
        return SceneOutput(seg, out, empty)
    min_pts = max(p.min_cluster_points, 1)
    parts, part_spheres, part_structure = [], [], []
    for j, k in enumerate(structure_idx):
        for q, centre, centroid, extent in _split_structure(out.clusters[k], limit, min_pts):
            parts.append(q)
            part_spheres.append(_part_sphere(q, centre, p.safety_margin_m, centroid, extent))
            part_structure.append(j)
    keep = [k for k in range(out.n_clusters) if k not in set(structure_idx)]
    moving = PerceptionOutput(
        tuple(out.spheres[k] for k in keep), tuple(out.clusters[k] for k in keep)
    )
    return SceneOutput(seg, moving, PerceptionOutput(tuple(part_spheres), tuple(parts)),
                       tuple(out.clusters[k] for k in structure_idx), tuple(part_structure))
