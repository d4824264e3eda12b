"""How close the vehicle could possibly get to an obstacle: a reachability bound.

Used to say whether the paper's baseline collision (Sim I, 5.37 s) is within
reach of our vehicle at all. From the logged state at a decision, a point mass
flies every constant acceleration direction (a Fibonacci sphere) at the
vehicle's tilt-limited acceleration ``g tan(max_tilt)``, its speed held at or
below the cruise speed (the position loop's limit), and the closest approach
to the obstacle's true surface over a time window is taken over all
directions. The controller's own lags are left out, so the true vehicle can
only do worse: the figure is a lower bound on the separation it can reach.
"""

from __future__ import annotations

import math

import numpy as np

from tubeavoid.guidance.tube_safe import sphere_directions
from tubeavoid.params import GRAVITY_MPS2, ControllerParams
from tubeavoid.sim.result import RunResult

__all__ = ["closest_reachable_separation"]


def closest_reachable_separation(
    result: RunResult,
    t_from_s: float,
    t_until_s: float,
    obstacle: int = 0,
    control: ControllerParams | None = None,
    n_directions: int = 4000,
    step_s: float = 0.005,
) -> tuple[float, float]:
    """Least separation (centre to true surface, m) any tilt-limited flight from
    the logged state at ``t_from_s`` reaches by ``t_until_s``.

    Parameters
    ----------
    result : RunResult
        The run: its logged state and obstacle centres (NED, SI).
    t_from_s, t_until_s : float
        The window, s.
    obstacle : int
        Obstacle index.
    control : ControllerParams, optional
        Tilt limit and cruise speed (default: the defaults).
    n_directions : int
        Acceleration directions tried.
    step_s : float
        Integration step, s (the log's tick).

    Returns
    -------
    separation_m : float
        The least separation reached, m (below the body radius: a collision
        was reachable).
    time_s : float
        When it is reached, s.
    """
    c = control if control is not None else ControllerParams()
    a_max = GRAVITY_MPS2 * math.tan(math.radians(c.max_tilt_deg))
    k0 = int(round(t_from_s / result.dt))
    k1 = min(int(round(t_until_s / result.dt)), result.t.size - 1)
    p = np.repeat(result.state[k0, 0:3][None], n_directions, axis=0)
    v = np.repeat(result.state[k0, 3:6][None], n_directions, axis=0)
    acc = a_max * sphere_directions(n_directions)
    best, best_t = math.inf, float(result.t[k0])
    stride = max(int(round(step_s / result.dt)), 1)
    radius = float(result.radii[obstacle])
    for k in range(k0, k1 + 1, stride):
        sep = np.linalg.norm(p - result.obstacle_centers[k, obstacle], axis=1) - radius
        i = int(np.argmin(sep))
        if sep[i] < best:
            best, best_t = float(sep[i]), float(result.t[k])
        v = v + acc * (stride * result.dt)
        speed = np.linalg.norm(v, axis=1)
        over = speed > c.cruise_speed_mps
        v[over] *= (c.cruise_speed_mps / speed[over])[:, None]
        p = p + v * (stride * result.dt)
    return best, best_t
