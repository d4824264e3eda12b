"""Perception: single-linkage clustering of LiDAR points and bounding spheres."""

from tubeavoid.perception.bounding import (
    BoundingSphere,
    SphereFit,
    bounding_sphere,
    bounding_spheres,
    fit_sphere,
    group_by_label,
    surface_fragment_groups,
)
from tubeavoid.perception.clustering import cluster_points

__all__ = [
    "BoundingSphere",
    "SphereFit",
    "bounding_sphere",
    "bounding_spheres",
    "cluster_points",
    "fit_sphere",
    "group_by_label",
    "surface_fragment_groups",
]
