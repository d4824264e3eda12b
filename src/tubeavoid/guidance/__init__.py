"""Guidance: collision test, bounding-tube aiming point, collision-cone baseline, peers.

Pure functions of the current UAV state, the goal and the obstacle estimates
(NED world frame, SI units); no simulator state::

    from tubeavoid.guidance import ObstacleEstimate, TubeParams, tube_aiming_point
    decision = tube_aiming_point(uav_position, uav_velocity, goal, obstacles,
                                 params=TubeParams())

``decision.aiming_point`` is None when no obstacle is on a collision course
(the caller then flies to the goal). The "none" algorithm (no avoidance) has no
function here: the simulator simply flies to the goal.
"""

from tubeavoid.guidance.cone import cone_aiming_point, short_term_clearance, tangent_circle
from tubeavoid.guidance.orca import orca_aiming_point
from tubeavoid.guidance.prediction import (
    first_collision_times,
    predict_obstacle_position,
    predict_obstacle_velocity,
    predict_uav_position,
)
from tubeavoid.guidance.selection import path_clearances
from tubeavoid.guidance.tube import nominal_circle, tube_aiming_point, tube_candidates
from tubeavoid.guidance.vo import vo_aiming_point
from tubeavoid.params import ConeParams, ORCAParams, TubeParams, VOParams
from tubeavoid.types import GuidanceDecision, ObstacleEstimate

__all__ = [
    "ObstacleEstimate",
    "GuidanceDecision",
    "TubeParams",
    "ConeParams",
    "VOParams",
    "ORCAParams",
    "vo_aiming_point",
    "orca_aiming_point",
    "tube_aiming_point",
    "cone_aiming_point",
    "first_collision_times",
    "predict_obstacle_position",
    "predict_obstacle_velocity",
    "predict_uav_position",
    "nominal_circle",
    "tube_candidates",
    "tangent_circle",
    "path_clearances",
    "short_term_clearance",
]
