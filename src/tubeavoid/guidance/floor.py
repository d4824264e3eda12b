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

What it does not do: re-check the projected point against the obstacles.
The laws re-plan at every scan (20 Hz) from the vehicle's real state, and
only an aiming point that wanted to pass BELOW an obstacle is changed; one
that passes above or beside it is not. Rejecting candidates below the floor
inside each law (so that the law picks its best admissible candidate) would
be tighter; it needs the floor in every law's signature.
"""

from __future__ import annotations

import numpy as np

__all__ = ["floor_height", "floor_setpoint"]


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
