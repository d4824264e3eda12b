"""``tube-safe``: the bounding tube with the fixes its campaign measurements call for.

The paper's tube (:mod:`tubeavoid.guidance.tube`, kept unchanged as ``tube``)
keeps the 2 m margin only on paper: its chosen candidate is the best-ranked one
that *just* clears r_s, its escape crawls, and its flight check ignores the
vehicle's current velocity. ``tube-safe`` keeps the tube's idea (candidates on
the swept bounding spheres, ranked, the first that passes a flight check, eqs.
12-14) and changes, each switchable in :class:`~tubeavoid.params.TubeSafeParams`
for the ablation (the ranking too: by default the length of the flight
through the candidate to the goal, ``ranking = "path"``, with the pass
horizon below; eq. 11's distance to the goal is the tube's, "goal"):

* **Clearance slack** (``clearance_slack_m``). The tube is built on, and every
  flight checked against, spheres of radius ``r_s + s_j`` with
  ``s_j = min(slack, slack_fraction * c_j)``, ``c_j`` the vehicle's clearance
  from obstacle j now. Capping by the current clearance keeps the vehicle
  outside every inflated sphere, so a fixed inflation's failure (overlapping
  enlarged spheres forcing escapes, issue 14) cannot happen. If no candidate
  passes with the slack, the tube's own check (no slack) decides. The threat
  test (eq. 4) still uses r_s, so ``avoid`` means what it means for every law
  and clear encounters are not avoided more often. When no candidate passes,
  half the slack is tried, then none.
* **Lead time** (``lead_time_s``). The check flies each candidate's straight
  path from where the vehicle will be after ``tau`` seconds on its current
  velocity, ``r + v tau``, against the obstacles predicted from ``tau`` on: a
  vehicle cannot turn instantly, and the paper's check (from ``r`` now)
  accepts paths it can no longer fly. Same quartic check, shifted in time, so
  it costs no more than the tube's.
* **Goal-path threats** (``goal_path_threats``). Eq. (4) tests the vehicle's
  current velocity only, so the tube stops avoiding as soon as the vehicle
  points past an obstacle, the setpoint jumps to the goal, and the turn toward
  it cuts into r_s (on the development encounters most minimum separations
  came right after such a gap). Here an obstacle is also a threat while the
  straight cruise-speed flight to the goal would enter its r_s (eq. 4 along
  that flight): avoidance ends only when the goal is safely reachable.
* **Look-ahead** (``min_lookahead_s``). The tube's chosen candidate is often a
  few metres ahead, and a position loop brakes onto it (speeds fell from 3.6
  to 1 m/s on the development encounters), leaving the vehicle in the
  obstacles' way. A candidate nearer than ``min_lookahead_s`` of cruise is
  moved out along its own direction; that farther point is what is checked
  and flown to, so the loop keeps cruise speed.
* **Full-speed escape** (``full_speed_escape``). Inside an r_s the tube aims
  1 m beyond the surface along the outward radius, so the position loop asks
  for a crawl (1.2-2.4 m/s measured). ``tube-safe`` samples exit directions,
  flies each at cruise speed against every obstacle's prediction, takes the
  one whose least clearance after the vehicle's reaction time is largest, and
  aims ``escape_lead_s`` seconds of cruise along it, so the loop flies out at
  full speed. The same exit replaces the tube's "max_clearance" fallback when
  no candidate passes ("best_exit"): the least-bad tube candidate is often
  next to the vehicle, which then stops in the obstacles' way.

* **Pass horizon** (``pass_horizon_s``, 5 s; with ``ranking = "path"``,
  ``clearance_slack_m = 0.1`` and ``tube_step_s = 0.04`` the "faster
  setting", opt-in in the last release, where it collided 3 times in the
  1000 evaluation encounters without the early tracks below, and is the
  default with them, docs/SAFETY.md). Every candidate nearer
  than ``v_avg * pass_horizon_s`` (at most the goal's distance) is moved out
  along its own direction to that distance, like the look-ahead: the checked
  flight then covers the threats' passage, not only the way to a point in
  front of them. Without it, ranking by flight length ("path") takes a point
  short of a crossing obstacle's path whose flight passes only because it
  ends there, and the detour starts later (no time saved on the development
  encounters); with it, "path" ranks the flights that get past by their
  length (the least-time detour), and the vehicle no longer flies the tube's
  wide detour to the candidate nearest the goal. With ``ranking = "path"`` the
  flight lengths and their keys are computed in the compiled candidate pass.
* **Tube step** (``tube_step_s``, 0.04 s; None: the tube's t_p). The
  faster setting samples the swept tube every 0.04 s instead of 0.025 s:
  circles 0.08-0.2 m apart along the tube, still about four times denser than
  around each circle (15 degrees, 0.6 m at r_s = 2.4 m), for 0.6 of the
  candidates: what pays for the longer checked flights of the pass horizon.

* **Early tracks** (``track_usable_s`` 0.5 s, ``young_threat_s`` 1.5 s).
  A track reaches guidance after the paper's 1 s convergence period; an
  obstacle hidden in pieces by a nearer one starts a new track at each
  reappearance and may never reach it (the multi-obstacle collisions of every
  law on the development encounters). The pipeline also hands this law the
  tracks whose filter is 0.5 s old, marked young by their ``age_s``. A young
  track is a threat (eq. 4) only while its contact is at most
  ``young_threat_s`` ahead, since its unconverged course, predicted farther,
  puts clear obstacles on a collision course; it stays in every flight check.

Tracking and stale-data options of the same dataclass (longer coasting of
occluded tracks, the early tracks, the stale-scan hold) act in the onboard
pipeline, set by the registry for this law (:mod:`tubeavoid.guidance.registry`).
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache

import numpy as np

from tubeavoid.guidance.prediction import (
    as_vector3,
    first_collision_times,
    predict_obstacle_position,
    predict_obstacle_velocity,
    stack_obstacles,
)
from tubeavoid.guidance.selection import (
    CheckVerdict,
    FlightChecker,
    _turn_many,
    escape_point,
    first_passing,
    ranking_keys,
)
from tubeavoid.guidance.tube import (
    D_S_QUANTUM_M,
    _circles,
    _default_tube,
    _hold_clearance,
)
from tubeavoid.params import TubeParams, TubeSafeParams
from tubeavoid.types import GuidanceDecision, ObstacleEstimate

HEADING_QUANTUM_RAD = 1e-9
"""Headings equal within this are ties (rad), broken by candidate index."""

__all__ = ["TurnChecker", "escape_direction", "sphere_directions", "tube_safe_aiming_point"]


@lru_cache(maxsize=1)
def _default_safe() -> TubeSafeParams:
    """The default :class:`TubeSafeParams`, resolved against the default
    controller (its turn acceleration) and tracker (its convergence period),
    built and validated once (frozen)."""
    return TubeSafeParams().resolved()


@lru_cache(maxsize=8)
def sphere_directions(n: int) -> np.ndarray:
    """``n`` unit vectors on a Fibonacci sphere, (n, 3), NED, read-only (the
    exit directions here and the reachability bound of the reproduction)."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    rho = np.sqrt(1.0 - z * z)
    phi = k * np.pi * (3.0 - np.sqrt(5.0))
    out = np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=1)
    out.setflags(write=False)
    return out


def escape_direction(
    r: np.ndarray,
    v: np.ndarray,
    P: np.ndarray,
    V: np.ndarray,
    A: np.ndarray,
    R: np.ndarray,
    speed: float,
    params: TubeSafeParams,
) -> tuple[np.ndarray, float]:
    """Exit direction whose cruise-speed flight keeps the most clearance.

    Each sampled direction ``u`` is flown as the vehicle turns onto it (with
    ``turn_check``: the ramp of :class:`TurnChecker`, ``v`` held for
    ``turn_delay_s`` then changed at ``turn_accel`` to ``u speed``; without it
    ``r + v tau + u speed (t - tau)``, ``tau`` = ``lead_time_s``), against every
    obstacle's eq. (2) path;
    its score is the least clearance (distance - r_s) over the samples from
    ``escape_settle_s`` on. The largest score wins (ties: lowest index).

    Parameters
    ----------
    r, v : ndarray, shape (3,)
        UAV position (m) and velocity (m/s), NED.
    P, V, A : ndarray, shape (n, 3)
        Obstacle positions, velocities, accelerations, NED, SI.
    R : ndarray, shape (n,)
        Radii r_s, m.
    speed : float
        Flight speed, m/s (the cruise speed).
    params : TubeSafeParams
        Sampling and timing.

    Returns
    -------
    direction : ndarray, shape (3,)
        Unit vector, NED.
    score : float
        Its least clearance, m.
    """
    u = sphere_directions(params.escape_directions)  # (D, 3)
    t = np.arange(params.escape_settle_s, params.escape_horizon_s + 1e-9, 0.1)  # (T,)
    if params.turn_check:
        # The turn of TurnChecker: v for turn_delay_s, then a ramp to u * speed.
        dv = u * speed - v  # (D, 3)
        turn = np.sqrt((dv * dv).sum(axis=1))[:, None] / params.turn_accel  # (D, 1)
        tt = np.maximum(t[None, :] - params.turn_delay_s, 0.0)  # (D, T)
        ramp = np.where(tt <= turn, tt * tt / (2.0 * np.maximum(turn, 1e-12)), tt - 0.5 * turn)
        path = (r + t[:, None] * v)[None, :, :] + ramp[:, :, None] * dv[:, None, :]  # (D, T, 3)
    else:
        tau = params.lead_time_s
        fly = np.maximum(t - tau, 0.0)
        start = r + v * np.minimum(t, tau)[:, None]  # (T, 3)
        path = start[None, :, :] + u[:, None, :] * (speed * fly)[None, :, None]  # (D, T, 3)
    tt = t[:, None, None]
    centres = P[None] + tt * V[None] + (0.5 * tt * tt) * A[None]  # eq. (2), (T, n, 3)
    d = path[:, :, None, :] - centres[None]  # (D, T, n, 3)
    clear = np.sqrt(np.einsum("dtnk,dtnk->dtn", d, d)) - R  # (D, T, n)
    score = clear.min(axis=(1, 2))
    best = int(np.argmax(score))
    return u[best].copy(), float(score[best])


class TurnChecker(FlightChecker):
    """The flight check of eqs. (12)-(14), also flown as the vehicle turns.

    The straight check assumes the vehicle is already flying at ``v_avg``
    towards the candidate. Here each candidate is also flown from the
    vehicle's position ``r`` and velocity ``v`` now: ``v`` is kept for
    ``delay`` (tilt build-up), then changes at constant acceleration ``accel``
    towards ``w = speed * unit(p - r)``, then ``w`` is held:
    ``x(t) = r + v t + (w - v) s(t)``, ``s`` the ramp integral. Samples every
    ``step`` s up to the time to reach ``p`` (straight time plus ``delay`` plus
    half the turn); each obstacle follows eq. (2) from now. A candidate that
    passes the straight check gets the smaller of the two clearances (one that
    fails keeps its straight clearance), so the screening bounds stay upper
    bounds and only the straight check's survivors are flown again. The
    selection's compiled walk (:func:`~tubeavoid.guidance.selection.first_passing`)
    flies the turn of each candidate its screen passes, with the same
    compiled function as :meth:`turn_clearances`: before the exact straight
    check (probed obstacle by obstacle), or after it when the
    largest-clearance fallback may rank the rejected candidates.

    Parameters
    ----------
    r_now, v_now : ndarray, shape (3,)
        UAV position (m) and velocity (m/s) now, NED.
    P_now, V_now : ndarray, shape (n, 3)
        Obstacle positions and velocities now (eq. 2 from now), NED, SI.
    accel : float
        Acceleration of the turn, m/s^2.
    delay : float
        Time before the turn starts, s.
    *args, **kwargs
        The :class:`~tubeavoid.guidance.selection.FlightChecker` arguments.
    """

    def __init__(self, *args, r_now, v_now, P_now, V_now, accel: float, delay: float,
                 **kwargs) -> None:
        super().__init__(*args, **kwargs)
        turn = np.empty(9)
        turn[0:3], turn[3:6] = r_now, v_now
        turn[6], turn[7], turn[8] = float(accel), float(delay), self.step
        tobs = np.empty((P_now.shape[0], 10))
        tobs[:, 0:3], tobs[:, 3:6], tobs[:, 6:9], tobs[:, 9] = P_now, V_now, self.A, self.R
        self._turn = (turn, tobs)  # read by first_passing's compiled walk

    def clearance(self, idx: np.ndarray) -> np.ndarray:
        """Clearance of each candidate, m, (len(idx),): the straight flight's
        where it fails (<= 0), else the smaller of the straight and the turning
        flight's (the values the selection uses; for verdicts and logs)."""
        base = super().clearance(idx)
        ok = np.flatnonzero(base > 0.0)
        if ok.size == 0 or self.P.shape[0] == 0:
            return base
        base[ok] = np.minimum(base[ok], self.turn_clearances(np.asarray(idx)[ok]))
        return base

    def turn_clearances(self, idx: np.ndarray) -> np.ndarray:
        """Least clearance of each candidate's turning flight, m, (len(idx),)."""
        return _turn_many(np.asarray(idx, dtype=np.int64), self.X, self.Y, self.Z,
                          *self._turn, self.v_avg)


def tube_safe_aiming_point(
    uav_position: np.ndarray,
    uav_velocity: np.ndarray,
    goal: np.ndarray,
    obstacles: Sequence[ObstacleEstimate],
    params: TubeParams | None = None,
    safe: TubeSafeParams | None = None,
) -> GuidanceDecision:
    """Aiming point of ``tube-safe`` (module docstring) against several obstacles.

    Parameters
    ----------
    uav_position, uav_velocity : array_like, shape (3,)
        UAV position (m) and velocity (m/s) now, NED.
    goal : array_like, shape (3,)
        Goal point, NED, m.
    obstacles : sequence of ObstacleEstimate
        Obstacle estimates now (NED, SI; radius r_s with the margin).
    params : TubeParams, optional
        The tube's geometry and check (eq. 16 values by default; ``v_avg`` is
        also the escape speed).
    safe : TubeSafeParams, optional
        The changes and their switches.

    Returns
    -------
    GuidanceDecision
        As :func:`~tubeavoid.guidance.tube_aiming_point`; ``fallback`` may also
        be "half_slack" or "no_slack" (no candidate passed with the full
        slack; half of it, or the tube's own check, chose) or "best_exit" (no
        candidate passed at all: the best sampled exit at cruise).

    Raises
    ------
    ValueError
        Non-finite values, wrong shapes or non-positive radii, naming the argument.
    """
    prm = _default_tube() if params is None else params
    sp = _default_safe() if safe is None else safe
    r = as_vector3(uav_position, "uav_position")
    v = as_vector3(uav_velocity, "uav_velocity")
    g = as_vector3(goal, "goal")
    P, V, A, R = stack_obstacles(obstacles)
    if P.shape[0] == 0:
        return GuidanceDecision(avoid=False, aiming_point=None)
    t1_all = first_collision_times(r, v, P, V, A, R, prm.detect_step, prm.detect_horizon)  # eq. (4)
    speed = prm.speed_mps
    if sp.goal_path_threats:
        # eq. (4) also along the flight the vehicle makes when released to the goal.
        to_goal = g - r
        dist = float(np.linalg.norm(to_goal))
        if dist > 1e-9:
            v_goal = to_goal * (speed / dist)
            horizon = min(prm.detect_horizon, dist / speed)
            t1_goal = first_collision_times(r, v_goal, P, V, A, R, prm.detect_step, horizon)
            t1_all = np.fmin(t1_all, t1_goal)
    if sp.young_threat_s > 0.0:
        # A young track's course is trusted only over a short horizon; it stays
        # in every flight check below.
        young_age = sp.young_age_s
        young = np.array([o.age_s < young_age for o in obstacles])
        if young.any():
            t1_all = np.where(young & (t1_all > sp.young_threat_s), np.inf, t1_all)
    threat = np.flatnonzero(np.isfinite(t1_all))
    if threat.size == 0:
        return GuidanceDecision(avoid=False, aiming_point=None)
    common = dict(
        avoid=True,
        threat_indices=tuple(int(j) for j in threat),
        t1=tuple(float(t1_all[j]) for j in threat),
    )

    if np.any(t1_all[threat] == 0.0):
        # Inside some r_s now.
        if sp.full_speed_escape:
            u, _ = escape_direction(r, v, P, V, A, R, speed, sp)
            aim = r + u * (speed * sp.escape_lead_s)
        else:
            aim = escape_point(r, P, V, R, prm.escape_margin)
        return GuidanceDecision(aiming_point=aim, fallback="escape", **common)

    clear_now = np.linalg.norm(r - P, axis=1) - R  # > 0 for every obstacle here
    # Within the slack of a sphere, flights may not go deeper than now.
    slack = np.minimum(sp.clearance_slack_m, np.maximum(sp.slack_fraction * clear_now - 0.01, 0.0))
    Rs = R + slack
    t1 = t1_all[threat]
    if sp.clearance_slack_m > 0.0:
        # The tube of the inflated spheres starts where they are first met (eq. 4).
        t1s = first_collision_times(
            r, v, P[threat], V[threat], A[threat], Rs[threat], prm.detect_step, prm.detect_horizon
        )
        t1 = np.where(np.isfinite(t1s), t1s, t1)
    circles = _circles(r, P[threat], V[threat], A[threat], Rs[threat], t1, prm, sp.tube_step_s)
    tau = sp.lead_time_s
    if tau > 0.0:
        r0 = r + v * tau
        P0 = predict_obstacle_position(P, V, A, tau)  # eq. (2)
        V0 = predict_obstacle_velocity(V, A, tau)  # eq. (7)
    else:
        r0, P0, V0 = r, P, V
    # Candidates nearer than the look-ahead are pushed out along their own
    # direction (in the same pass): the checked flight and the aiming point lie
    # that far, so the position loop keeps cruise speed instead of braking onto
    # a point a few metres ahead. Ranking keeps the tube's d_s.
    reach = speed * sp.min_lookahead_s if sp.min_lookahead_s > 0.0 else 0.0
    if sp.pass_horizon_s > 0.0:
        # Every flight is checked over the passage of the threats (up to the goal,
        # where the vehicle stops), not only to a candidate just in front of them.
        reach = max(reach, min(speed * sp.pass_horizon_s, float(np.linalg.norm(g - r0))))
    # With ranking "path": the length of the flight through the (moved) aiming
    # point, |c - r0| + |g - c|, and its keys, in the same compiled pass.
    path_rank = sp.ranking == "path"
    cand, d_s, source, keys = circles.candidates(
        prm.n_phi, g, threat, r0, reach, path_rank=path_rank)  # eqs. (10, 11)
    common.update(candidate_source=source)
    quantum = D_S_QUANTUM_M
    if sp.ranking == "heading":
        # The turn away from the goal's direction, rad: the least deviation first.
        rel = cand - r0[:, None]
        to_g = g - r0
        cos = (to_g @ rel) / np.maximum(
            np.sqrt((rel * rel).sum(axis=0)) * float(np.linalg.norm(to_g)), 1e-12)
        d_s = np.arccos(np.clip(cos, -1.0, 1.0))
        quantum = HEADING_QUANTUM_RAD
    if sp.ranking == "heading":
        keys = ranking_keys(d_s, quantum)
    # The checked and flown points (after the look-ahead push) are the candidates.
    common["candidates"] = cand.T
    exit_fallback = sp.full_speed_escape

    def walk(f: float, find_best: bool):
        radii = R + f * slack
        if sp.turn_check:
            chk = TurnChecker(
                r0, cand, P0, V0, A, radii, speed, prm.detect_step, source,
                r_now=r, v_now=v, P_now=P, V_now=V, accel=sp.turn_accel, delay=sp.turn_delay_s,
            )
        else:
            chk = FlightChecker(r0, cand, P0, V0, A, radii, speed, prm.detect_step, source)
        return first_passing(keys, chk, find_best=find_best), chk

    # The slack is given up in steps (full, half, none) before any fallback. A
    # flight that fails with no slack fails with any (larger radii only lower
    # every clearance, of the straight and of the turning check), so when the
    # full slack fails, no slack is tried next: if it fails too, half the slack
    # cannot pass and is not walked.
    fallback = None
    if np.any(slack > 0.0):
        res, checker = walk(1.0, False)
        if not res.passed:
            res, checker = walk(0.0, not exit_fallback)
            if res.passed:
                fallback = "no_slack"
                res_half, checker_half = walk(0.5, False)
                if res_half.passed:
                    res, checker, fallback = res_half, checker_half, "half_slack"
    else:
        res, checker = walk(0.0, not exit_fallback)
    common["candidate_verdict"] = CheckVerdict(checker)  # for logs only: the deciding level
    if not res.passed and exit_fallback:
        # No tube candidate is safe: leave at cruise along the best sampled exit
        # rather than crawl to the least-bad candidate (which stops the vehicle).
        u, _ = escape_direction(r, v, P, V, A, R, speed, sp)
        aim = r + u * (speed * sp.escape_lead_s)
        return GuidanceDecision(
            aiming_point=aim, n_pruned=res.n_rejected, fallback="best_exit", **common
        )
    chosen = int(res.index)
    if not res.passed:
        fallback = "max_clearance"
        t_go = float(np.linalg.norm(cand[:, chosen] - r0)) / speed  # eq. (13)
        if _hold_clearance(r, P, V, A, R, t_go + tau, prm.detect_step) > res.clearance:
            return GuidanceDecision(
                aiming_point=r.copy(), n_pruned=res.n_rejected, fallback="hold", **common
            )
    if fallback is None and circles.slow[chosen // prm.n_phi]:
        fallback = "los_normal"
    return GuidanceDecision(
        aiming_point=cand[:, chosen].copy(),
        n_pruned=res.n_rejected,
        source_index=int(source[chosen]),
        fallback=fallback,
        chosen_index=chosen,
        **common,
    )
