"""Perception: single-linkage clustering of LiDAR points and bounding spheres.

:func:`perceive` is the stage's entry point (points -> clusters -> spheres).
"""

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
from tubeavoid.perception.ground import GroundSegmentation, segment_ground
from tubeavoid.perception.pipeline import PerceptionOutput, bound_point_sets, perceive
from tubeavoid.perception.split import split_cluster

__all__ = [
    "BoundingSphere",
    "GroundSegmentation",
    "PerceptionOutput",
    "bound_point_sets",
    "SphereFit",
    "bounding_sphere",
    "bounding_spheres",
    "cluster_points",
    "fit_sphere",
    "group_by_label",
    "perceive",
    "segment_ground",
    "split_cluster",
    "surface_fragment_groups",
]
