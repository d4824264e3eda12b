"""Peer: a 3-D velocity-obstacle sampler with dynamic feasibility.

All vectors NED world frame, SI units; times in seconds after now.

One call = one sensor step:

1. Threat screen: the shared eq. (4) test of
   :func:`~tubeavoid.guidance.prediction.screen_threats` (constant-velocity
   UAV against the constant-acceleration prediction of every estimate, grid
   ``detect_step`` over ``detect_horizon``), so "avoid" means what it means
   for the tube and the cone. No threat: ``avoid`` False, fly to the goal.
2. Preferred velocity (:func:`preferred_velocity`): toward the goal at
   ``min(v_pref, k |goal - p|)``, k = ``goal_gain_per_s``, the position loop's
   own gain, so near the goal it slows exactly as the position loop would.
3. Candidates (:func:`candidate_velocities`): ``n_directions`` unit vectors
   of a Fibonacci sphere times each speed ``f v_pref`` of
   ``speed_fractions``, plus the preferred velocity itself (row 0) and hover
   (zero, last row).
4. Dynamic feasibility (Fiorini and Shiller's reachable velocities
   ``RV = v_now + Dt A``): only candidates with
   ``|v - v_now| <= a_max Dt`` are kept, with ``a_max = g tan(max_tilt)`` (the
   horizontal acceleration a tilt-limited multirotor can hold at constant
   altitude, used as a ball in every direction) and ``Dt = reaction_time_s``.
   If the vehicle is so fast that no sample is reachable (``|v_now|`` above
   ``v_pref + a_max Dt``), the samples nearest to ``v_now`` are kept.
5. Velocity obstacle (:func:`velocity_slack`): each kept candidate flies
   straight from the UAV's position for ``time_horizon_s``, sampled every
   ``time_step_s``, against every obstacle's eq. (2) prediction (threatening
   or not). Its clearance from obstacle j is ``|uav(t) - c_j(t)| - r_s``. It
   is admissible when that never drops below ``min(0, c_j(0))``: never below
   zero, or, when the UAV is already inside r_s, never below the current
   clearance (it does not go deeper). The slack of a candidate is the
   smallest ``min_t clearance - min(0, c_j(0))`` over j; admissible means
   slack >= 0, and the obstacle attaining the minimum is its binding one.
6. Choice: the admissible candidate closest to the preferred velocity
   (Euclidean, ties to the lowest row); if none is admissible, the one with
   the most slack (ties to the lowest row), ``fallback="max_slack"``.
7. The chosen velocity v becomes the aiming point ``p + v L``.

The decision's ``candidates`` are the aiming points ``p + v L`` of every
reachable candidate (row order as above), ``candidate_source`` their binding
obstacles, ``n_pruned`` the number of inadmissible ones (all of them, not only
those closer to the preferred velocity than the one chosen), ``chosen_index``
the chosen row and ``source_index`` its binding obstacle.

Cost: one (candidates x 5) by (5 x samples) product per obstacle, the
squared distance ``|d|^2 + 2 t v.d + t^2 |v|^2`` with ``d = p - c_j(t)``
expanded so that every candidate, time and obstacle is one product; no Python
loop over candidates.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache

import numpy as np

from tubeavoid.guidance.prediction import (
    predict_obstacle_position,
    screen_threats,
    time_grid,
)
from tubeavoid.params import GRAVITY_MPS2, VOParams
from tubeavoid.types import GuidanceDecision, ObstacleEstimate

__all__ = [
    "fibonacci_directions",
    "preferred_velocity",
    "candidate_velocities",
    "reachable_mask",
    "velocity_slack",
    "vo_aiming_point",
]

REACH_TOLERANCE_MPS = 1e-9
"""A candidate counts as reachable up to this beyond ``a_max Dt``, m/s (the
preferred velocity equal to the current one at the window's edge must not be
lost to rounding)."""

_ELEMENT_BUDGET = 400_000
"""Largest (candidates x samples x obstacles) block evaluated at once (a few MB
of temporaries)."""


@lru_cache(maxsize=8)
def _fibonacci(n: int) -> np.ndarray:
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    rho = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    phi = i * (math.pi * (3.0 - math.sqrt(5.0)))  # golden angle
    out = np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=1)
    out.setflags(write=False)
    return out


def fibonacci_directions(n: int) -> np.ndarray:
    """``n`` nearly uniform unit vectors on the sphere (Fibonacci lattice).

    Parameters
    ----------
    n : int
        Number of directions.

    Returns
    -------
    ndarray, shape (n, 3)
        Unit vectors, NED (read-only, cached).
    """
    return _fibonacci(int(n))


def preferred_velocity(
    position: np.ndarray, goal: np.ndarray, cruise_speed: float, gain_per_s: float
) -> np.ndarray:
    """Velocity toward the goal, slowing near it.

    Speed ``min(cruise_speed, gain_per_s |goal - position|)``: the velocity
    command of the vehicle's saturated position loop flying to the goal.

    Parameters
    ----------
    position, goal : ndarray, shape (3,)
        UAV position and goal, NED, m.
    cruise_speed : float
        Speed far from the goal, m/s.
    gain_per_s : float
        Slow-down gain, 1/s.

    Returns
    -------
    ndarray, shape (3,)
        NED, m/s; zero at the goal.
    """
    e = np.asarray(goal, dtype=float) - np.asarray(position, dtype=float)
    dist = float(np.sqrt(e @ e))
    if dist <= 0.0:
        return np.zeros(3)
    return e * (min(cruise_speed, gain_per_s * dist) / dist)


def candidate_velocities(v_pref: np.ndarray, params: VOParams) -> np.ndarray:
    """Sampled velocities: the preferred one, directions x speeds, hover.

    Parameters
    ----------
    v_pref : ndarray, shape (3,)
        Preferred velocity, NED, m/s.
    params : VOParams
        ``n_directions``, ``speed_fractions``, ``v_pref_mps``.

    Returns
    -------
    ndarray, shape (2 + n_directions * len(speed_fractions), 3)
        Row 0 the preferred velocity, then speed by speed (in the order of
        ``speed_fractions``) every direction, last row zero; NED, m/s.
    """
    dirs = fibonacci_directions(params.n_directions)
    params = params.resolved()
    speeds = np.asarray(params.speed_fractions, dtype=float) * params.v_pref_mps
    out = np.empty((2 + dirs.shape[0] * speeds.size, 3))
    out[0] = v_pref
    out[1:-1] = (speeds[:, None, None] * dirs[None, :, :]).reshape(-1, 3)
    out[-1] = 0.0
    return out


def reachable_mask(
    velocities: np.ndarray, v_now: np.ndarray, max_tilt_deg: float, reaction_time_s: float
) -> np.ndarray:
    """Candidates reachable within the tilt limit: ``|v - v_now| <= a_max Dt``.

    Parameters
    ----------
    velocities : ndarray, shape (N, 3)
        Candidates, NED, m/s.
    v_now : ndarray, shape (3,)
        Current UAV velocity, NED, m/s.
    max_tilt_deg : float
        Tilt limit, degrees; ``a_max = g tan(tilt)``.
    reaction_time_s : float
        Dt, s.

    Returns
    -------
    ndarray, shape (N,), bool
        Reachable rows; if none is, the rows nearest to ``v_now`` (within
        ``REACH_TOLERANCE_MPS``).
    """
    dv = velocities - v_now
    dist = np.sqrt(np.einsum("ij,ij->i", dv, dv))
    reach = GRAVITY_MPS2 * math.tan(math.radians(max_tilt_deg)) * reaction_time_s
    mask = dist <= reach + REACH_TOLERANCE_MPS
    if not mask.any():
        mask = dist <= dist.min() + REACH_TOLERANCE_MPS
    return mask


def velocity_slack(
    position: np.ndarray,
    velocities: np.ndarray,
    P: np.ndarray,
    V: np.ndarray,
    A: np.ndarray,
    R: np.ndarray,
    horizon: float,
    step: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Slack of straight flights against the obstacles' eq. (2) predictions.

    Candidate k flies ``position + t v_k`` (eq. 3) for t on
    ``0:step:horizon``; obstacle j's centre is ``c_j(t)`` of eq. (2). The
    slack against j is ``min_t (|uav(t) - c_j(t)| - R_j) - min(0, c_j0)`` with
    ``c_j0 = |position - P_j| - R_j`` the current clearance.

    Parameters
    ----------
    position : ndarray, shape (3,)
        UAV position now, NED, m.
    velocities : ndarray, shape (N, 3)
        Candidate velocities, NED, m/s.
    P, V, A : ndarray, shape (n, 3)
        Obstacle positions (m), velocities (m/s), accelerations (m/s^2), NED.
    R : ndarray, shape (n,)
        Radii r_s, m.
    horizon, step : float
        Flight horizon and sampling step, s.

    Returns
    -------
    slack : ndarray, shape (N,)
        Smallest slack over the obstacles, m (+inf when n = 0); admissible
        means ``slack >= 0``.
    binding : ndarray, shape (N,), int
        Obstacle attaining it (-1 when n = 0).
    """
    n_cand, n_obs = velocities.shape[0], P.shape[0]
    slack = np.full(n_cand, np.inf)
    binding = np.full(n_cand, -1, dtype=int)
    if n_obs == 0 or n_cand == 0:
        return slack, binding
    t = time_grid(step, horizon)
    n_t = t.shape[0]
    # Augmented candidates [v, |v|^2, 1]: one product gives |d + t v|^2 (eq. 3 minus eq. 2).
    aug = np.empty((n_cand, 5))
    aug[:, :3] = velocities
    aug[:, 3] = np.einsum("ij,ij->i", velocities, velocities)
    aug[:, 4] = 1.0
    per_block = max(1, _ELEMENT_BUDGET // max(1, n_cand * n_t))
    for j0 in range(0, n_obs, per_block):
        js = np.arange(j0, min(n_obs, j0 + per_block))
        centres = predict_obstacle_position(P[js][None], V[js][None], A[js][None], t[:, None])
        d = np.moveaxis(position - centres, 1, 0)  # (m, T, 3): UAV now minus c_j(t)
        rows = np.empty((5, js.size, n_t))
        rows[:3] = np.moveaxis(2.0 * t[None, :, None] * d, 2, 0)
        rows[3] = t * t
        rows[4] = np.einsum("mtk,mtk->mt", d, d)
        # einsum, not @: OpenBLAS threads make this thin (K = 5) product tens of
        # times slower on a loaded machine.
        sq = np.einsum("nk,kx->nx", aug, rows.reshape(5, -1)).reshape(n_cand, js.size, n_t)
        clear = np.sqrt(np.maximum(sq.min(axis=2), 0.0)) - R[js]  # (N, m)
        c0 = np.sqrt(rows[4, :, 0]) - R[js]  # the t = 0 column of the same |d|^2
        s = clear - np.minimum(c0, 0.0)
        j_best = np.argmin(s, axis=1)
        s_best = s[np.arange(n_cand), j_best]
        better = s_best < slack
        slack[better] = s_best[better]
        binding[better] = js[j_best[better]]
    return slack, binding


def vo_aiming_point(
    uav_position: np.ndarray,
    uav_velocity: np.ndarray,
    goal: np.ndarray,
    obstacles: Sequence[ObstacleEstimate],
    params: VOParams | None = None,
) -> GuidanceDecision:
    """Aiming point of the 3-D velocity-obstacle sampler.

    Parameters
    ----------
    uav_position, uav_velocity : array_like, shape (3,)
        UAV position (m) and velocity (m/s) now, NED.
    goal : array_like, shape (3,)
        Goal point, NED, m.
    obstacles : sequence of ObstacleEstimate
        Obstacle estimates now (NED, SI; radius r_s with the margin; the
        vehicle is a point against r_s). May be empty.
    params : VOParams, optional
        Sampler parameters.

    Returns
    -------
    GuidanceDecision
        ``avoid`` False and ``aiming_point`` None when eq. (4) finds no
        threat. Otherwise ``aiming_point = p + v L`` for the chosen velocity
        v, the threatening obstacles and their t1, the reachable candidates'
        aiming points with their binding obstacles, ``n_pruned`` (inadmissible
        reachable candidates), ``chosen_index``, ``source_index`` (the chosen
        velocity's binding obstacle) and ``fallback`` ("max_slack" when no
        reachable candidate is admissible, else None).

    Raises
    ------
    ValueError
        Non-finite values, wrong shapes or non-positive radii, naming the
        offending argument.
    """
    prm = (VOParams() if params is None else params).resolved()
    screened = screen_threats(
        uav_position, uav_velocity, goal, obstacles, prm.detect_step, prm.detect_horizon
    )
    if screened is None:
        return GuidanceDecision(avoid=False, aiming_point=None)
    r, v, g, P, V, A, R, t1_all, threat = screened

    v_pref = preferred_velocity(r, g, prm.v_pref_mps, prm.goal_gain_per_s)
    cand = candidate_velocities(v_pref, prm)
    cand = cand[reachable_mask(cand, v, prm.max_tilt_deg, prm.reaction_time_s)]
    slack, binding = velocity_slack(r, cand, P, V, A, R, prm.time_horizon_s, prm.time_step_s)
    admissible = slack >= 0.0
    if admissible.any():
        dv = cand - v_pref
        cost = np.where(admissible, np.einsum("ij,ij->i", dv, dv), np.inf)
        chosen = int(np.argmin(cost))
        fallback = None
    else:
        chosen = int(np.argmax(slack))
        fallback = "max_slack"
    aims = r + prm.lead_time_s * cand
    return GuidanceDecision(
        avoid=True,
        aiming_point=aims[chosen].copy(),
        threat_indices=tuple(int(j) for j in threat),
        t1=tuple(float(t1_all[j]) for j in threat),
        candidates=aims,
        candidate_source=binding,
        n_pruned=int((~admissible).sum()),
        source_index=int(binding[chosen]),
        fallback=fallback,
        chosen_index=chosen,
    )
