"""Kinematics of the encounter design: the straight flight and piecewise-constant acceleration."""

from __future__ import annotations

import math

import numpy as np


def straight_flight(
    times: np.ndarray,
    goal_distance_m: float,
    cruise_mps: float,
    accel_mps2: float,
    lag_s: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Kinematic straight flight from rest at the origin towards +x (NED).

    Waits ``lag_s``, accelerates at ``accel_mps2`` to ``cruise_mps``, cruises,
    and stops at the goal (no braking phase: the goal-tolerance sphere ends
    the real run).

    Parameters
    ----------
    times : array_like, shape (T,)
        Times from the start, s.
    goal_distance_m : float
        Distance to the goal along +x, m.
    cruise_mps, accel_mps2 : float
        Cruise speed (m/s) and acceleration (m/s^2).
    lag_s : float
        Start delay, s: the tilt and motor response of the real vehicle.

    Returns
    -------
    position : ndarray, shape (T, 3)
        NED, m.
    speed : ndarray, shape (T,)
        Along +x, m/s.
    """
    t = np.maximum(np.asarray(times, dtype=float) - lag_s, 0.0)
    t_acc = cruise_mps / accel_mps2
    s = np.where(t < t_acc, 0.5 * accel_mps2 * t * t, cruise_mps * (t - 0.5 * t_acc))
    speed = np.where(t < t_acc, accel_mps2 * t, cruise_mps)
    at_goal = s >= goal_distance_m
    s = np.where(at_goal, goal_distance_m, s)
    speed = np.where(at_goal, 0.0, speed)
    pos = np.zeros((t.size, 3))
    pos[:, 0] = s
    return pos, speed


def straight_arrival_time(
    goal_distance_m: float, cruise_mps: float, accel_mps2: float, lag_s: float = 0.0
) -> float:
    """Time at which :func:`straight_flight` reaches the goal, s."""
    t_acc = cruise_mps / accel_mps2
    s_acc = 0.5 * cruise_mps * t_acc
    if goal_distance_m <= s_acc:
        return lag_s + math.sqrt(2.0 * goal_distance_m / accel_mps2)
    return lag_s + t_acc + (goal_distance_m - s_acc) / cruise_mps



def segments(
    p0: np.ndarray,
    v0: np.ndarray,
    a0: np.ndarray,
    maneuvers: tuple[tuple[float, np.ndarray], ...],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Segment start times (s), positions (m), velocities (m/s), accelerations (m/s^2).

    The same piecewise eq. (2) as :class:`ObstacleMotion`, without its
    validation, for the generator's many rejected draws.
    """
    seg_t, seg_p, seg_v, seg_a = [0.0], [p0], [v0], [a0]
    for t_k, a_k in maneuvers:
        dt = t_k - seg_t[-1]
        seg_p.append(seg_p[-1] + dt * seg_v[-1] + 0.5 * dt * dt * seg_a[-1])  # eq. (2)
        seg_v.append(seg_v[-1] + dt * seg_a[-1])
        seg_a.append(a_k)
        seg_t.append(t_k)
    return np.array(seg_t), np.array(seg_p), np.array(seg_v), np.array(seg_a)


def evaluate(
    segs: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], times: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Centre positions (T, 3) m and velocities (T, 3) m/s at ``times`` (s), NED."""
    seg_t, seg_p, seg_v, seg_a = segs
    k = np.maximum(np.searchsorted(seg_t, times, side="right") - 1, 0)
    dt = (times - seg_t[k])[:, None]
    a = seg_a[k]
    return seg_p[k] + dt * seg_v[k] + 0.5 * dt * dt * a, seg_v[k] + dt * a  # eq. (2)


