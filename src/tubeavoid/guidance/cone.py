"""Baseline: the paper's "previous algorithm" [24], a collision cone on the
bounding sphere predicted at the collision time.

All vectors NED world frame, SI units; times in seconds after now.

Reconstruction. [24] (Park and Cho, Remote Sensing 12(6):975, 2020) is not
available here; its abstract (mdpi.com/2072-4292/12/6/975) says the
collision cone approach is "enhanced" with a Kalman filter whose estimate
"is utilized to predict the future trajectories of the moving obstacle" and
that "collision detection and obstacle avoidance maneuver decisions are made
considering these predictions". The bounding-tube paper describes it as
follows. Sec. III: the collision cone "takes a point of reference on the
safety sphere to find the flying direction that requires minimal course
correction", and it heads "for the aiming point chosen on the stationary
bounding box obtained at each instance". Sec. V-A and Fig. 15: it "finds the
candidate points using a conventional collision cone approach, and removes
some of them by considering only a short-term future movement of the
obstacle", then picks "the point closest in distance to the velocity vector
of the UAV"; "it does not consider whether the UAV is on a collision course
while heading for the aiming point".

Which sphere. The paper's Sim I baseline aiming point (15.5, -3.0, 3.6) is
10.3 m from the obstacle's centre at its decision time (4.35 s), so it is not
on the current sphere (r_s = 4.9 m); it is 4.9 m from the centre predicted
for 5.30-5.35 s, the eq. (4) collision time (issue 12). The assumption made
here is therefore that [24] builds its cone on the sphere *predicted at the
collision time t1* and holds it there, i.e. treats it as a stationary sphere
at that place ("the stationary bounding box obtained at each instance": a
new one at every decision, since this function is stateless). With the
tracker's estimate at our first Sim I decision (4.40 s, t1 = 1.05 s) this
gives (16.56, -3.91, 2.38), 1.86 m from the paper's point and on the same
side; the instantaneous sphere gives (16.09, 3.14, 12.45), 10.8 m away on the
other side (see :func:`cone_instant_aiming_point`, kept as an ablation).

1. Collision course: the same eq. (4) test as the tube (constant-velocity
   UAV against the constant-acceleration prediction of the estimate, grid
   ``detect_step`` over ``detect_horizon``), which gives each threatening
   obstacle's t1. [24] detects on predictions, and using one test for both
   methods keeps the comparison about what differs: the candidates, their
   pruning and the selection.
2. Candidates: the circle of tangency of the cone from the UAV's current
   position to the sphere of radius r_s centred at the eq. (2) prediction
   ``p(t1)``, ``n_phi`` points. Each candidate ``q`` satisfies
   ``(q - r) . (q - p(t1)) = 0`` and ``|q - p(t1)| = r_s``: ``q - r`` is a
   generator of the cone, the minimal course change that just clears the
   predicted sphere if it stood still there.
3. Pruning by short-term motion: "short-term" is read as just after the
   predicted collision, where the candidates are. A candidate of obstacle j
   is dropped if the predicted sphere (eq. 2) of any obstacle covers it at
   some time in ``(t1_j, t1_j + prune_horizon_s]`` (sampled every
   ``detect_step`` after t1_j, the end included): the sphere's onward motion
   sweeps its leading side. The flight to the candidate is not checked,
   which is the weakness the paper points out.
4. Selection: the candidate with the smallest angle between ``q - r`` and the
   UAV velocity. All candidates of one circle are at the same distance
   ``sqrt(d^2 - r_s^2)`` from the UAV, so for angles below 90 degrees this
   is also the candidate closest to the velocity line, the paper's wording.
   Below ``MIN_UAV_SPEED`` the direction to the goal replaces the velocity.
   Ties (angles equal to 1e-9 rad) go to the lowest candidate index.

Several obstacles, which [24] does not treat: the candidates of all
threatening obstacles are pooled and each is pruned against every obstacle
over its own window, as for the tube. Fallbacks: inside a current r_s the
UAV escapes radially (``fallback="escape"``, as the tube). No cone exists from
inside a sphere, so an obstacle whose *predicted* sphere contains the UAV's
current position (a hovering or slow vehicle, an obstacle coming from
behind) gets the instantaneous construction instead: its current sphere,
pruned over ``(0, prune_horizon_s]`` (``fallback="instant_sphere"`` when the
chosen candidate comes from such an obstacle). If every candidate is pruned
the one with the largest short-term clearance is taken
(``fallback="max_clearance"``, ties within 1e-9 m broken by the selection
order). The tangent points lie on the near side of the sphere, so an
obstacle coming straight at the UAV covers all of them at once: head-on
encounters always take this fallback.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from tubeavoid.guidance.prediction import (
    as_vector3,
    predict_obstacle_position,
    screen_threats,
    stack_obstacles,
)
from tubeavoid.guidance.selection import (
    CLEARANCE_TIE_M,
    MaskVerdict,
    escape_point,
    orthonormal_basis,
    ranking_keys,
    unit_rows,
)
from tubeavoid.guidance.tube import phi_grid
from tubeavoid.params import ConeParams
from tubeavoid.types import GuidanceDecision, ObstacleEstimate

__all__ = ["MIN_UAV_SPEED", "COVER_TOLERANCE_M", "tangent_circle", "short_term_clearance",
           "cone_spheres", "cone_candidate_clearance", "cone_aiming_point",
           "cone_instant_aiming_point"]

MIN_UAV_SPEED = 0.1
"""UAV speed below which the goal direction replaces the velocity as the
selection reference, m/s (a hovering vehicle's velocity is noise)."""

COVER_TOLERANCE_M = 1e-9
"""A point counts as covered by a predicted sphere when it is more than this
inside it, m: tangent points lie on their sphere by construction and must
not be pruned by rounding."""

ANGLE_QUANTUM_RAD = 1e-9
"""Resolution at which two selection angles count as a tie, rad."""


def tangent_circle(
    r: np.ndarray, centre: np.ndarray, radius: float, n_phi: int
) -> tuple[np.ndarray, np.ndarray, float]:
    """Circle of tangency of the cone from ``r`` to a sphere.

    Parameters
    ----------
    r : ndarray, shape (3,)
        Apex (UAV position), NED, m; must be outside the sphere.
    centre : ndarray, shape (3,)
        Sphere centre, NED, m.
    radius : float
        Sphere radius r_s, m.
    n_phi : int
        Points on the circle.

    Returns
    -------
    points : ndarray, shape (n_phi, 3)
        Tangent points, NED, m.
    circle_centre : ndarray, shape (3,)
        On the line of sight, ``r_s^2 / d`` from the sphere centre, NED, m.
    circle_radius : float
        ``r_s sqrt(d^2 - r_s^2) / d``, m.
    """
    los = centre - r
    d = float(np.linalg.norm(los))
    if d <= radius:
        raise ValueError("the apex must be outside the sphere (distance > radius)")
    axis = los / d
    circle_centre = centre - axis * (radius * radius / d)
    rho = radius * np.sqrt(d * d - radius * radius) / d
    d1, d2 = orthonormal_basis(axis[None, :])
    phi = phi_grid(n_phi)[:, None]
    points = circle_centre + rho * (np.cos(phi) * d1 + np.sin(phi) * d2)
    return points, circle_centre, float(rho)


def short_term_clearance(
    points: np.ndarray,
    P: np.ndarray,
    V: np.ndarray,
    A: np.ndarray,
    R: np.ndarray,
    step: float,
    horizon: float,
    t_start: float | np.ndarray = 0.0,
) -> np.ndarray:
    """Clearance of fixed points from the predicted spheres over (t_start, t_start + horizon].

    Samples ``t_start + step, t_start + 2 step, ...`` up to ``t_start +
    horizon``, plus that end itself; ``t_start`` is left out: the tangent
    points lie on the sphere of that time.

    Parameters
    ----------
    points : ndarray, shape (m, 3)
        Points, NED, m.
    P, V, A : ndarray, shape (n, 3)
        Obstacle positions (m), velocities (m/s), accelerations (m/s^2) now, NED.
    R : ndarray, shape (n,)
        Radii r_s, m.
    step, horizon : float
        Sampling step and window length, s.
    t_start : float or ndarray, shape (m,)
        Start of each point's window, s after now (0: now; the cone uses the
        t1 of the point's obstacle).

    Returns
    -------
    ndarray, shape (m,)
        ``min over samples and obstacles of (|point - r_e(t)| - r_s)``, m;
        +inf when there is no sample (horizon 0) or no obstacle.
    """
    m, n = points.shape[0], P.shape[0]
    s = np.arange(1, int(np.floor(horizon / step + 1e-9)) + 1) * step
    if horizon > 0.0 and (s.size == 0 or s[-1] < horizon):
        s = np.append(s, horizon)
    if m == 0 or n == 0 or s.size == 0:
        return np.full(m, np.inf)
    t = np.broadcast_to(np.asarray(t_start, dtype=float), (m,))[:, None] + s[None, :]  # (m, T)
    sq = np.zeros((n, m, s.size))
    for k in range(3):
        centre = (P[:, k, None, None] + t[None] * V[:, k, None, None]
                  + 0.5 * (t * t)[None] * A[:, k, None, None])  # eq. (2), (n, m, T)
        diff = points[None, :, k, None] - centre
        sq += diff * diff
    dist = np.sqrt(sq.min(axis=2))
    return (dist - R[:, None]).min(axis=0)


def cone_spheres(
    r: np.ndarray,
    P: np.ndarray,
    V: np.ndarray,
    A: np.ndarray,
    R: np.ndarray,
    t1: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Spheres the cone is built on: each obstacle predicted at its t1 (eq. 2), held there.

    Parameters
    ----------
    r : ndarray, shape (3,)
        UAV position (the cone's apex), NED, m.
    P, V, A : ndarray, shape (n, 3)
        Obstacle positions (m), velocities (m/s), accelerations (m/s^2) now, NED.
    R : ndarray, shape (n,)
        Radii r_s, m.
    t1 : ndarray, shape (n,)
        Collision times of eq. (4), s after now.

    Returns
    -------
    centres : ndarray, shape (n, 3)
        Sphere centres, NED, m: ``p(t1)``, or the current centre for an
        obstacle whose predicted sphere contains the apex (no cone exists).
    t_ref : ndarray, shape (n,)
        Time of each sphere, s after now: t1, or 0 for those obstacles (the
        start of their pruning window).
    """
    t1 = np.asarray(t1, dtype=float)
    centres = predict_obstacle_position(P, V, A, t1)  # eq. (2)
    # relative slack so that tangent_circle never sees an apex on the sphere by rounding
    inside = np.sum((r - centres) ** 2, axis=1) <= R * R * (1.0 + 1e-12)
    return np.where(inside[:, None], P, centres), np.where(inside, 0.0, t1)


def cone_candidate_clearance(
    uav_position: np.ndarray,
    obstacles: Sequence[ObstacleEstimate],
    decision: GuidanceDecision,
    params: ConeParams | None = None,
    predicted: bool = True,
) -> np.ndarray:
    """Short-term clearance of a cone decision's candidates, as its pruning saw it.

    For figures and diagnostics: recomputes the clearance that decided which
    of ``decision.candidates`` were pruned (kept when ``>= -COVER_TOLERANCE_M``).

    Parameters
    ----------
    uav_position : array_like, shape (3,)
        UAV position of the decision, NED, m.
    obstacles : sequence of ObstacleEstimate
        The estimates the decision was made from.
    decision : GuidanceDecision
        A result of :func:`cone_aiming_point` (``predicted=True``) or
        :func:`cone_instant_aiming_point` (``predicted=False``) on these inputs.
    params : ConeParams, optional
        The parameters of that call.
    predicted : bool
        Which construction made the decision.

    Returns
    -------
    ndarray, shape (N,)
        Clearance of each candidate over its pruning window, m (see
        :func:`short_term_clearance`).
    """
    prm = ConeParams() if params is None else params
    r = as_vector3(uav_position, "uav_position")
    P, V, A, R = stack_obstacles(obstacles)
    cand = np.asarray(decision.candidates, dtype=float).reshape(-1, 3)
    source = np.asarray(decision.candidate_source, dtype=int)
    t_ref = np.zeros(P.shape[0])
    if predicted:
        t1 = np.zeros(P.shape[0])
        for j, tj in zip(decision.threat_indices, decision.t1, strict=True):
            t1[j] = tj
        _, t_ref = cone_spheres(r, P, V, A, R, t1)
    return short_term_clearance(cand, P, V, A, R, prm.detect_step, prm.prune_horizon_s,
                                t_start=t_ref[source])


def cone_aiming_point(
    uav_position: np.ndarray,
    uav_velocity: np.ndarray,
    goal: np.ndarray,
    obstacles: Sequence[ObstacleEstimate],
    params: ConeParams | None = None,
) -> GuidanceDecision:
    """Aiming point of the collision-cone baseline (the paper's [24]).

    The cone is built on each threatening obstacle's bounding sphere
    predicted at its eq. (4) collision time t1 and held there; candidates are
    pruned by the obstacles' motion over ``(t1, t1 + prune_horizon_s]`` (see
    the module docstring for the reading of [24] and its assumptions).

    Parameters
    ----------
    uav_position, uav_velocity : array_like, shape (3,)
        UAV position (m) and velocity (m/s) now, NED.
    goal : array_like, shape (3,)
        Goal point, NED, m.
    obstacles : sequence of ObstacleEstimate
        Obstacle estimates now (NED, SI; radius r_s with the margin). May be
        empty.
    params : ConeParams, optional
        Baseline parameters.

    Returns
    -------
    GuidanceDecision
        Same fields as :func:`~tubeavoid.guidance.tube.tube_aiming_point`;
        ``candidates`` are the tangent-circle points before pruning and
        ``n_pruned`` counts pruned candidates ranked ahead of the chosen one.
        ``fallback`` is None, "escape", "instant_sphere" or "max_clearance".

    Raises
    ------
    ValueError
        Non-finite values, wrong shapes or non-positive radii, naming the
        offending argument.
    """
    return _cone(uav_position, uav_velocity, goal, obstacles, params, predicted=True)


def cone_instant_aiming_point(
    uav_position: np.ndarray,
    uav_velocity: np.ndarray,
    goal: np.ndarray,
    obstacles: Sequence[ObstacleEstimate],
    params: ConeParams | None = None,
) -> GuidanceDecision:
    """Ablation: the cone on the *instantaneous* bounding sphere.

    The first reconstruction of [24]: candidates on the tangent circle of the
    cone from the UAV to each threatening obstacle's current sphere, pruned
    by the obstacles' motion over ``(0, prune_horizon_s]``; otherwise as
    :func:`cone_aiming_point` (same parameters, returns and errors; its
    fallbacks are "escape" and "max_clearance"). Not a registered
    algorithm; kept to measure what the predicted sphere changes.
    """
    return _cone(uav_position, uav_velocity, goal, obstacles, params, predicted=False)


def _cone(
    uav_position: np.ndarray,
    uav_velocity: np.ndarray,
    goal: np.ndarray,
    obstacles: Sequence[ObstacleEstimate],
    params: ConeParams | None,
    predicted: bool,
) -> GuidanceDecision:
    """Both cone constructions; ``predicted`` selects the sphere at t1 or now."""
    prm = ConeParams() if params is None else params
    screened = screen_threats(
        uav_position, uav_velocity, goal, obstacles, prm.detect_step, prm.detect_horizon
    )
    if screened is None:
        return GuidanceDecision(avoid=False, aiming_point=None)
    r, v, g, P, V, A, R, t1_all, threat = screened
    common = dict(
        avoid=True,
        threat_indices=tuple(int(j) for j in threat),
        t1=tuple(float(t1_all[j]) for j in threat),
    )

    if predicted:
        t1 = np.where(np.isfinite(t1_all), t1_all, 0.0)
        centres, t_ref = cone_spheres(r, P, V, A, R, t1)
    else:
        centres, t_ref = P, np.zeros(P.shape[0])

    inside = np.sum((r - P) ** 2, axis=1) <= R * R
    if inside.any():
        # No tangent cone from inside a sphere; circles of the others are kept for the record.
        outside = [j for j in threat if not inside[j]]
        cand, source = _pool(r, centres, R, outside, prm.n_phi)
        aim = escape_point(r, P, V, R, prm.escape_margin)
        return GuidanceDecision(
            aiming_point=aim, candidates=cand, candidate_source=source, fallback="escape", **common
        )

    cand, source = _pool(r, centres, R, list(threat), prm.n_phi)
    clear = short_term_clearance(cand, P, V, A, R, prm.detect_step, prm.prune_horizon_s,
                                 t_start=t_ref[source])

    speed = float(np.linalg.norm(v))
    ref = v if speed >= MIN_UAV_SPEED else g - r
    ref_unit, ref_len = unit_rows(ref[None, :])
    direction, _ = unit_rows(cand - r)
    if ref_len[0] > 1e-12:
        angle = np.arccos(np.clip(direction @ ref_unit[0], -1.0, 1.0))
    else:
        angle = np.zeros(cand.shape[0])
    keys = ranking_keys(angle, ANGLE_QUANTUM_RAD)

    kept = clear >= -COVER_TOLERANCE_M
    if kept.any():
        chosen = int(np.flatnonzero(kept)[np.argmin(keys[kept])])
        n_pruned = int(np.count_nonzero(~kept & (keys < keys[chosen])))
        instant = predicted and t_ref[source[chosen]] == 0.0
        fallback = "instant_sphere" if instant else None
    else:
        ties = np.flatnonzero(clear >= clear.max() - CLEARANCE_TIE_M)
        chosen = int(ties[np.argmin(keys[ties])])
        n_pruned = cand.shape[0]
        fallback = "max_clearance"
    return GuidanceDecision(
        aiming_point=cand[chosen].copy(),
        candidates=cand,
        candidate_source=source,
        n_pruned=n_pruned,
        source_index=int(source[chosen]),
        fallback=fallback,
        chosen_index=chosen,
        candidate_verdict=MaskVerdict(kept),
        **common,
    )


def _pool(
    r: np.ndarray, C: np.ndarray, R: np.ndarray, indices: list, n_phi: int
) -> tuple[np.ndarray, np.ndarray]:
    """Tangent-circle candidates on the spheres ``(C[j], R[j])`` for ``j in indices``, pooled."""
    if not indices:
        return np.zeros((0, 3)), np.zeros(0, dtype=int)
    pts = [tangent_circle(r, C[j], float(R[j]), n_phi)[0] for j in indices]
    source = np.repeat(np.asarray(indices, dtype=int), n_phi)
    return np.concatenate(pts), source
