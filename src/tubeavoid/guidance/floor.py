"""The floor constraint: guidance never aims below the fitted ground plus a margin.

The ground fitted on a scan (:func:`tubeavoid.perception.ground.segment_ground`)
is a plane ``height(p) = n . p + d`` (n the unit normal pointing up, NED: n_z
< 0; p NED, m). Guidance may not aim at a point whose height is below the
margin m, nor fly a straight path to one.

Choice: one projection of the final setpoint, applied by the Avoider after
every law (tube, tube-safe, cone, vo, orca, and the goal itself), rather than
a floor test inside each law's candidate generation:

* It is exact for the straight path. The admissible set ``height >= m`` is a
  half-space, hence convex: from a vehicle inside it, the straight path to a
  projected setpoint never leaves it; from a vehicle below the floor (too
  low already), the height along the path rises linearly to m, so the path
  never goes lower than the vehicle already is.
* It is the least change. A setpoint above the floor is returned bit for
  bit (a scene without ground flies exactly as before); one below it is
  moved up along n onto the plane ``height = m``, keeping the horizontal
  component of the avoidance the law chose (sideways around a sphere still
  goes sideways; "down and left" becomes "left").
* It holds for every law without touching them (``tube_safe.py`` included),
  and costs one dot product per decision.

What the projection alone does not do is re-check the lifted point against
the obstacles: a law that avoids a sphere by diving under it, pressed onto
the floor, keeps choosing "down" and is flattened onto the floor in front of
the sphere (an urban campaign encounter collided so). So when a law's
avoiding decision lies below the floor, the Avoider decides once more with
the floor as one more obstacle at rest (:func:`floor_sphere`): a sphere whose
top touches the floor right below the vehicle. Every law then sees "down" as
blocked and chooses sideways or over; the projection still bounds the result.
A decision above the floor is never taken twice, so flight away from the
ground is unchanged.
"""

from __future__ import annotations

import numpy as np

from tubeavoid.types import ObstacleEstimate

__all__ = ["FLOOR_SPHERE_DEPTH_M", "floor_height", "floor_setpoint", "floor_sphere"]

FLOOR_SPHERE_DEPTH_M = 5.0
"""Depth of the floor sphere's centre below the ground, m (:func:`floor_sphere`).
Its top touches the floor right below the vehicle; deeper is flatter (closer
to the plane) but larger: the 5 km sphere of issue 17 paralysed the tube,
a 7 m one (with the 2 m margin) is one more obstacle of the campaign's size."""


def floor_height(point: np.ndarray, normal: np.ndarray, offset_m: float) -> float:
    """Height of ``point`` (NED, m) above the plane ``n . p + d = 0``, m (negative below)."""
    p = np.asarray(point, dtype=float)
    return float(p[0] * normal[0] + p[1] * normal[1] + p[2] * normal[2] + offset_m)


def floor_setpoint(
    setpoint: np.ndarray, normal: np.ndarray, offset_m: float, margin_m: float
) -> np.ndarray:
    """The setpoint, moved up onto ``height = margin_m`` if it lies below it.

    Parameters
    ----------
    setpoint : ndarray, shape (3,)
        Desired position from guidance (aiming point or goal), NED, m.
    normal : ndarray, shape (3,)
        Unit normal of the fitted ground, pointing up (NED: ``normal[2] < 0``).
    offset_m : float
        ``d`` in ``height = normal . p + d``, m.
    margin_m : float
        Least height of an admissible setpoint above the ground, m (>= 0).

    Returns
    -------
    ndarray, shape (3,)
        ``setpoint`` itself when its height is at least ``margin_m``, else
        its projection along ``normal`` onto the plane at ``margin_m``.
    """
    h = floor_height(setpoint, normal, offset_m)
    if h >= margin_m:
        return setpoint
    return np.asarray(setpoint, dtype=float) + (margin_m - h) * np.asarray(normal, dtype=float)


def floor_sphere(
    position: np.ndarray,
    normal: np.ndarray,
    offset_m: float,
    margin_m: float,
    depth_m: float = FLOOR_SPHERE_DEPTH_M,
) -> ObstacleEstimate:
    """The floor below the vehicle as an obstacle at rest for any guidance law.

    Parameters
    ----------
    position : ndarray, shape (3,)
        Vehicle position, NED, m.
    normal, offset_m :
        The fitted ground plane (:func:`floor_setpoint`).
    margin_m : float
        Floor height above the ground, m.
    depth_m : float
        Depth of the sphere's centre below the ground, m.

    Returns
    -------
    ObstacleEstimate
        Centre ``depth_m`` below the ground point under the vehicle (along
        the normal), r_s = ``depth_m + margin_m``: its top is the floor right
        below the vehicle, and a vehicle above the floor is outside it. Zero
        velocity and acceleration.
    """
    p = np.asarray(position, dtype=float)
    n = np.asarray(normal, dtype=float)
    h = floor_height(p, n, offset_m)
    centre = p - (h + depth_m) * n
    zero = np.zeros(3)
    return ObstacleEstimate(centre, zero, zero.copy(), float(depth_m + margin_m))
