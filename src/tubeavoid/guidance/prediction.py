"""Input validation, trajectory prediction and the collision test (eqs. 2-4, 7).

Obstacles follow the constant-acceleration model of eq. (2), the UAV the
constant-velocity model of eq. (3). All vectors are NED world frame, SI units
(m, m/s, m/s^2); times are seconds relative to the decision time t0.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numba import njit

from tubeavoid.types import ObstacleEstimate

__all__ = [
    "GUIDANCE_INPUT_LIMIT",
    "MAX_DETECT_HORIZON_S",
    "MAX_DETECT_SAMPLES",
    "as_vector3",
    "stack_obstacles",
    "predict_obstacle_position",
    "predict_obstacle_velocity",
    "predict_uav_position",
    "time_grid",
    "first_collision_times",
    "screen_threats",
]

GUIDANCE_INPUT_LIMIT = 1e6
"""Largest magnitude of any component of a guidance call's positions (m),
velocities (m/s) and accelerations (m/s^2), and of a radius (m), in the shared
input screen of the tube and cone methods. Far beyond any UAV encounter (the
scenario limits are 10 km, 50 m/s, 50 m/s^2 and 100 m), it keeps the
arithmetic finite: over a horizon of at most ``MAX_DETECT_HORIZON_S`` a
predicted relative coordinate is at most 1e6 (2 + 2e3 + 5e5) < 1e12 m, so the
squared distances of eq. (4) stay below 1e25 and the quartic coefficients of
the flight check of eqs. (12)-(14) (products of at most four such terms,
divided by powers of v_avg >= 1e-6 m/s) far below the float limit of 1.8e308.
Without it a radius of 1e155 overflowed r_s^2 to inf and gave a NaN aiming
point (issue 11). The limit is for finite arithmetic, not for cost: the flight
check samples every candidate's flight at t_d, so a call whose candidates lie
1e6 m away at v_avg = 3.4 m/s is slow (measured: a 9.9e5 m sphere 20 m ahead,
14 s and 560 MB for the tube)."""
MAX_DETECT_HORIZON_S = 1000.0
"""Longest collision-test horizon T_d accepted by the screen, s (the paper uses
20 s; constant-acceleration prediction means nothing over many minutes)."""
MAX_DETECT_SAMPLES = 100_000
"""Most samples of the collision test's grid 0:t_d:T_d (Table 1 has 401): the
test holds one float per sample and obstacle."""


def as_vector3(value: Any, name: str, limit: float | None = None) -> np.ndarray:
    """Return ``value`` as a finite float array of shape (3,).

    Parameters
    ----------
    value : array_like
        A 3-vector (NED, SI).
    name : str
        Argument name used in the error message.
    limit : float, optional
        Largest accepted magnitude of each component (SI); none by default.

    Returns
    -------
    ndarray, shape (3,)
        A float64 copy.

    Raises
    ------
    ValueError
        Wrong shape, non-numeric or non-finite value; the message names ``name``.
    """
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a numeric 3-vector, got {value!r}") from None
    if arr.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    if limit is not None and not np.all(np.abs(arr) <= limit):
        raise ValueError(f"{name} must have components within +-{limit:g}, got {arr.tolist()}")
    return arr


def _radius(value: Any, name: str, limit: float | None = None) -> float:
    try:
        r = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(r):
        raise ValueError(f"{name} must be finite, got {r}")
    if r <= 0.0:
        raise ValueError(f"{name} must be positive, got {r}")
    if limit is not None and r > limit:
        raise ValueError(f"{name} must be at most {limit:g}, got {r}")
    return r


def stack_obstacles(
    obstacles: Sequence[ObstacleEstimate],
    limit: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Validate obstacle estimates and stack them into arrays.

    Parameters
    ----------
    obstacles : sequence of ObstacleEstimate
        Estimated centre position (m), velocity (m/s), acceleration (m/s^2),
        NED, and radius r_s (m, margin included). May be empty.
    limit : float, optional
        Largest accepted magnitude of every component and radius (SI).

    Returns
    -------
    P, V, A : ndarray, shape (n, 3)
        Positions, velocities, accelerations, NED, SI.
    R : ndarray, shape (n,)
        Radii r_s, m.

    Raises
    ------
    ValueError
        A vector of the wrong shape, a NaN/inf anywhere, a non-positive
        radius or a value beyond ``limit``, named as e.g. ``obstacles[1].radius``.
    """
    n = len(obstacles)
    if n:
        # Fast path: the whole stack at once; anything unusual is left to the
        # item-by-item checks below, which name the offending value.
        try:
            P = np.array([ob.position for ob in obstacles], dtype=float)
            V = np.array([ob.velocity for ob in obstacles], dtype=float)
            A = np.array([ob.acceleration for ob in obstacles], dtype=float)
            R = np.array([float(ob.radius) for ob in obstacles])
        except (AttributeError, TypeError, ValueError):
            P = None
        if (
            P is not None
            and P.shape == V.shape == A.shape == (n, 3)
            and np.isfinite(P).all() and np.isfinite(V).all() and np.isfinite(A).all()
            and np.isfinite(R).all() and (R > 0.0).all()
            and (limit is None or (
                (np.abs(P) <= limit).all() and (np.abs(V) <= limit).all()
                and (np.abs(A) <= limit).all() and (R <= limit).all()
            ))
        ):  # fmt: skip
            return P, V, A, R
    P = np.empty((n, 3))
    V = np.empty((n, 3))
    A = np.empty((n, 3))
    R = np.empty(n)
    for i, ob in enumerate(obstacles):
        for attr, out in (("position", P), ("velocity", V), ("acceleration", A)):
            if not hasattr(ob, attr):
                raise ValueError(f"obstacles[{i}] has no attribute {attr!r}")
            out[i] = as_vector3(getattr(ob, attr), f"obstacles[{i}].{attr}", limit)
        if not hasattr(ob, "radius"):
            raise ValueError(f"obstacles[{i}] has no attribute 'radius'")
        R[i] = _radius(ob.radius, f"obstacles[{i}].radius", limit)
    return P, V, A, R


def predict_obstacle_position(
    p: np.ndarray, v: np.ndarray, a: np.ndarray, dt: np.ndarray | float
) -> np.ndarray:
    """Obstacle centre after ``dt`` seconds, constant acceleration (eq. 2).

    Parameters
    ----------
    p, v, a : ndarray, shape (..., 3)
        Current position (m), velocity (m/s), acceleration (m/s^2), NED.
    dt : float or ndarray
        Prediction horizon(s), s; broadcast against ``p[..., 0]``.

    Returns
    -------
    ndarray, shape broadcast(dt, p[..., 0]) + (3,)
        Predicted centre, NED, m.
    """
    dt = np.asarray(dt, dtype=float)[..., None]
    return p + dt * v + 0.5 * dt * dt * a  # eq. (2)


def predict_obstacle_velocity(v: np.ndarray, a: np.ndarray, dt: np.ndarray | float) -> np.ndarray:
    """Obstacle velocity after ``dt`` seconds, constant acceleration (eq. 7).

    Parameters
    ----------
    v, a : ndarray, shape (..., 3)
        Current velocity (m/s) and acceleration (m/s^2), NED.
    dt : float or ndarray
        Prediction horizon(s), s.

    Returns
    -------
    ndarray, shape broadcast(dt, v[..., 0]) + (3,)
        Predicted velocity, NED, m/s.
    """
    dt = np.asarray(dt, dtype=float)[..., None]
    return v + dt * a  # eq. (7)


def predict_uav_position(r: np.ndarray, v: np.ndarray, dt: np.ndarray | float) -> np.ndarray:
    """UAV position after ``dt`` seconds at constant velocity (eq. 3).

    Parameters
    ----------
    r, v : ndarray, shape (3,)
        Current UAV position (m) and velocity (m/s), NED.
    dt : float or ndarray
        Prediction horizon(s), s.

    Returns
    -------
    ndarray, shape dt.shape + (3,)
        Predicted position, NED, m.
    """
    dt = np.asarray(dt, dtype=float)[..., None]
    return r + dt * v  # eq. (3)


def time_grid(step: float, horizon: float) -> np.ndarray:
    """Grid 0, step, 2 step, ... up to ``horizon`` inclusive (s).

    Times are integer multiples of ``step`` (no accumulated rounding); the
    last point is the largest multiple not exceeding ``horizon`` by more than
    1e-9 of a step, so 0:0.05:20 has 401 points as in Table 1.
    """
    n = int(math.floor(horizon / step + 1e-9))
    return np.arange(n + 1) * step


def first_collision_times(
    r: np.ndarray,
    v: np.ndarray,
    P: np.ndarray,
    V: np.ndarray,
    A: np.ndarray,
    R: np.ndarray,
    step: float,
    horizon: float,
) -> np.ndarray:
    """First grid time at which the UAV is within r_s of each obstacle (eq. 4).

    The UAV moves at its current velocity (eq. 3), each obstacle with constant
    acceleration (eq. 2); both are sampled on ``0:step:horizon`` (Table 1's
    detection loop) and the test is ``distance <= r_s``.

    Parameters
    ----------
    r, v : ndarray, shape (3,)
        UAV position (m) and velocity (m/s), NED.
    P, V, A : ndarray, shape (n, 3)
        Obstacle positions (m), velocities (m/s), accelerations (m/s^2), NED.
    R : ndarray, shape (n,)
        Radii r_s, m.
    step, horizon : float
        t_d and T_d, s.

    Returns
    -------
    ndarray, shape (n,)
        t1 - t0 in s for each obstacle on a collision course, NaN otherwise.
    """
    P = np.ascontiguousarray(P, dtype=np.float64).reshape(-1, 3)
    n = P.shape[0]
    if n == 0:
        return np.zeros(0)
    out = np.empty(n)
    _first_hits(
        np.ascontiguousarray(r, dtype=np.float64).reshape(3),
        np.ascontiguousarray(v, dtype=np.float64).reshape(3),
        P,
        np.ascontiguousarray(V, dtype=np.float64).reshape(n, 3),
        np.ascontiguousarray(A, dtype=np.float64).reshape(n, 3),
        np.ascontiguousarray(R, dtype=np.float64).reshape(n),
        time_grid(step, horizon),
        out,
    )
    return out


@njit(cache=True)
def _first_hits(r, v, P, V, A, R, t, out) -> None:
    """Eq. (4) per obstacle, compiled: ``out[j]`` is the first ``t[k]`` with
    ``|(r - P_j) + t (v - V_j) - t^2 A_j / 2|^2 <= R_j^2`` (eq. 3 minus eq. 2),
    NaN if none; the search stops at the first hit."""
    for j in range(P.shape[0]):
        d0, d1, d2 = r[0] - P[j, 0], r[1] - P[j, 1], r[2] - P[j, 2]
        w0, w1, w2 = v[0] - V[j, 0], v[1] - V[j, 1], v[2] - V[j, 2]
        r2 = R[j] * R[j]
        out[j] = np.nan
        for k in range(t.size):
            tk = t[k]
            h = 0.5 * tk * tk
            e0 = d0 + tk * w0 - h * A[j, 0]
            e1 = d1 + tk * w1 - h * A[j, 1]
            e2 = d2 + tk * w2 - h * A[j, 2]
            if e0 * e0 + e1 * e1 + e2 * e2 <= r2:
                out[j] = tk
                break


def screen_threats(
    uav_position: Any,
    uav_velocity: Any,
    goal: Any,
    obstacles: Sequence[ObstacleEstimate],
    detect_step: float,
    detect_horizon: float,
) -> tuple | None:
    """Validate a guidance call's inputs and find the obstacles on a collision course.

    Parameters
    ----------
    uav_position, uav_velocity, goal : array_like, shape (3,)
        UAV position (m), velocity (m/s) and goal (m), NED.
    obstacles : sequence of ObstacleEstimate
        Obstacle estimates, NED, SI; radius r_s includes the margin.
    detect_step, detect_horizon : float
        t_d and T_d of eq. (4), s.

    Returns
    -------
    tuple or None
        ``(r, v, g, P, V, A, R, t1_all, threat)``: the validated vectors, the
        stacked obstacle arrays, each obstacle's first collision time (inf if
        none) and the indices of the threatening ones; None when there is no
        obstacle or no collision course (fly to the goal).

    Raises
    ------
    ValueError
        Non-finite values, wrong shapes, non-positive radii, any component or
        radius beyond ``GUIDANCE_INPUT_LIMIT``, or a detection grid that is not
        positive, longer than ``MAX_DETECT_HORIZON_S`` or has more than
        ``MAX_DETECT_SAMPLES`` samples; the message names the argument.
    """
    lim = GUIDANCE_INPUT_LIMIT
    r = as_vector3(uav_position, "uav_position", lim)
    v = as_vector3(uav_velocity, "uav_velocity", lim)
    g = as_vector3(goal, "goal", lim)
    P, V, A, R = stack_obstacles(obstacles, lim)
    step, horizon = float(detect_step), float(detect_horizon)
    if not (math.isfinite(step) and step > 0.0):
        raise ValueError(f"detect_step must be positive and finite, got {detect_step!r}")
    if not (math.isfinite(horizon) and 0.0 <= horizon <= MAX_DETECT_HORIZON_S):
        raise ValueError(
            f"detect_horizon must be in [0, {MAX_DETECT_HORIZON_S:g}] s, got {detect_horizon!r}"
        )
    if horizon / step > MAX_DETECT_SAMPLES:
        raise ValueError(
            f"detect_horizon / detect_step = {horizon / step:.3g} samples, above the limit "
            f"of {MAX_DETECT_SAMPLES}"
        )
    if P.shape[0] == 0:
        return None
    t1_all = first_collision_times(r, v, P, V, A, R, detect_step, detect_horizon)  # eq. (4)
    threat = np.flatnonzero(np.isfinite(t1_all))
    if threat.size == 0:
        return None
    return r, v, g, P, V, A, R, t1_all, threat
