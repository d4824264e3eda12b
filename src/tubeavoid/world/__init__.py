"""World truth: obstacle motion, the static world (ground, poles, boxes) and the
simulated LiDAR (NED, SI units)."""

from tubeavoid.world.lidar import lidar_scan, ray_directions, ray_grid
from tubeavoid.world.obstacles import ObstacleMotion, obstacle_positions, obstacle_radii
from tubeavoid.world.static import (
    CLUTTER_HIT,
    GROUND_HIT,
    Box,
    Cylinder,
    GroundPlane,
    StaticPrimitive,
    any_moving,
    ground_from_world,
    static_distances,
    static_from_table,
    static_hit_code,
    static_index,
    static_separation,
    statics_at,
)

__all__ = [
    "CLUTTER_HIT",
    "GROUND_HIT",
    "Box",
    "Cylinder",
    "GroundPlane",
    "ObstacleMotion",
    "StaticPrimitive",
    "lidar_scan",
    "obstacle_positions",
    "obstacle_radii",
    "ray_directions",
    "ray_grid",
    "any_moving",
    "ground_from_world",
    "static_distances",
    "static_from_table",
    "static_hit_code",
    "static_index",
    "static_separation",
    "statics_at",
]
