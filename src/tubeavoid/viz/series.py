"""The data behind each figure, computed from a :class:`RunResult` (numpy only).

Each ``*_series`` function returns a plain dict of arrays and scalars that the
matching ``render_*`` function of :mod:`tubeavoid.viz.figures` draws, so the
data can be checked without matplotlib. Frames: NED world (x north, y east,
z down) unless a key says ``body`` (FRD); angles in degrees, SI otherwise.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from tubeavoid.guidance import cone as _cone
from tubeavoid.guidance import (
    cone_aiming_point,
    path_clearances,
    predict_obstacle_position,
    short_term_clearance,
    tube_aiming_point,
)
from tubeavoid.params import ConeParams, TubeParams
from tubeavoid.sim.events import decision_obstacles, obstacle_tracks
from tubeavoid.sim.result import RunResult
from tubeavoid.types import ObstacleEstimate
from tubeavoid.vehicle.dynamics import OMEGA, QUAT, VEL

__all__ = [
    "EventMark",
    "CL_CASES",
    "euler_angles",
    "body_rotations",
    "tick_index",
    "event_marks",
    "attitude_series",
    "body_rate_series",
    "body_velocity_series",
    "speed_series",
    "separation_series",
    "kalman_series",
    "cluster_series",
    "trajectory_series",
    "decision_estimates",
    "construction_series",
    "first_decision_index",
    "covers_all",
    "avoid_intervals",
]

CL_CASES = ("CL1", "CL2", "CL3", "CL4", "CL5", "CL6")
"""Cluster-count cases of the paper's Table 2, plotted as 1 ... 6."""


@dataclass(frozen=True)
class EventMark:
    """A lettered point of a figure (the paper's A, B, C, ...).

    Attributes
    ----------
    letter : str
        Letter, e.g. ``"A"`` or ``"C'"``.
    label : str
        What happened, for the legend.
    time_s : float
        When, s (our run).
    position : ndarray, shape (3,)
        Vehicle position then, NED, m.
    run : str
        Label of the run the point belongs to.
    paper_time_s : float or None
        The paper's time of the same point, s.
    """

    letter: str
    label: str
    time_s: float
    position: np.ndarray
    run: str
    paper_time_s: float | None = None


def tick_index(result: RunResult, time_s: float) -> int:
    """Index of the logged tick nearest ``time_s`` (clipped to the run)."""
    return int(np.clip(np.rint(time_s / result.dt), 0, result.t.size - 1))


def euler_angles(q: np.ndarray) -> np.ndarray:
    """Z-Y-X Euler angles of quaternions, vectorised twin of ``euler_from_quat``.

    Parameters
    ----------
    q : ndarray, shape (K, 4)
        Quaternions body FRD -> NED, scalar first.

    Returns
    -------
    ndarray, shape (K, 3)
        Roll, pitch, yaw, rad.
    """
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=1)


def body_rotations(q: np.ndarray) -> np.ndarray:
    """Rotation matrices body FRD -> NED of quaternions (vectorised ``quat_to_rotmat``).

    Parameters
    ----------
    q : ndarray, shape (K, 4)
        Quaternions, scalar first.

    Returns
    -------
    ndarray, shape (K, 3, 3)
        ``R`` with ``v_ned = R @ v_body``.
    """
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=1,
    )


def event_marks(
    result: RunResult,
    run: str,
    letters: Sequence[tuple[str, str, float | None, float | None]],
) -> list[EventMark]:
    """Place lettered events on the vehicle path of ``result``.

    Parameters
    ----------
    result : RunResult
        The run whose path carries the points.
    run : str
        Label of the run (legend).
    letters : sequence of (letter, label, our time s or None, paper time s or None)
        Events that did not happen in our run (time None) are left out.

    Returns
    -------
    list of EventMark
    """
    marks = []
    for letter, label, t, paper_t in letters:
        if t is None or not np.isfinite(t) or t > result.t[-1] + 1e-9:
            continue
        pos = result.position[tick_index(result, t)].copy()
        marks.append(EventMark(letter, label, float(t), pos, run, paper_t))
    return marks


def attitude_series(result: RunResult) -> dict[str, Any]:
    """Roll, pitch, yaw and their commands (paper Figs. 8, 17), degrees.

    Returns
    -------
    dict
        ``t`` (K,) s; ``angles_deg`` (K, 3) roll, pitch, yaw; ``cmd_deg`` (K, 3)
        the attitude commands.
    """
    return {
        "t": result.t,
        "angles_deg": np.degrees(euler_angles(result.state[:, QUAT])),
        "cmd_deg": np.degrees(result.attitude_cmd),
    }


def body_rate_series(result: RunResult) -> dict[str, Any]:
    """Body rates p, q, r (paper Figs. 9, 18), deg/s, body FRD.

    Returns
    -------
    dict
        ``t`` (K,) s; ``rates_degps`` (K, 3).
    """
    return {"t": result.t, "rates_degps": np.degrees(result.state[:, OMEGA])}


def body_velocity_series(result: RunResult) -> dict[str, Any]:
    """Velocity in the body frame u, v, w (paper Figs. 10, 19), m/s, body FRD.

    Returns
    -------
    dict
        ``t`` (K,) s; ``velocity_body`` (K, 3).
    """
    rot = body_rotations(result.state[:, QUAT])
    v_body = np.einsum("kji,kj->ki", rot, result.state[:, VEL])  # R^T v
    return {"t": result.t, "velocity_body": v_body}


def speed_series(result: RunResult) -> dict[str, Any]:
    """Speed (paper Figs. 11, 20), m/s.

    Returns
    -------
    dict
        ``t`` (K,) s; ``speed`` (K,) norm of the NED velocity; ``horizontal``
        (K,) norm of its north and east components.
    """
    v = result.state[:, VEL]
    return {
        "t": result.t,
        "speed": np.linalg.norm(v, axis=1),
        "horizontal": np.linalg.norm(v[:, :2], axis=1),
    }


def separation_series(result: RunResult) -> dict[str, Any]:
    """Distance from the vehicle centre to each obstacle's surface (paper Figs. 12, 22).

    Returns
    -------
    dict
        ``t`` (K,) s; ``separation`` (K, M) m; ``margin``, ``body_radius``,
        ``sensor_range`` m; per obstacle (M,) arrays ``detect_t`` /
        ``detect_d`` (first scan with returns; NaN if never), ``exit_t`` /
        ``exit_d`` (surface leaves the sensor range; NaN if not within the
        run), ``min_t`` / ``min_d`` (closest approach).
    """
    sep = result.separation
    m = sep.shape[1]
    detect_t = np.full(m, np.nan)
    exit_t = np.full(m, np.nan)
    for j, t in enumerate(result.first_detected_s()):
        if t is not None:
            detect_t[j] = t
        inside = np.flatnonzero(sep[:, j] <= result.sensor_range_m)
        if inside.size and inside[-1] + 1 < result.t.size:
            exit_t[j] = result.t[inside[-1] + 1]
    k_min = np.argmin(sep, axis=0) if sep.size else np.zeros(0, int)

    def at(times: np.ndarray) -> np.ndarray:
        out = np.full(m, np.nan)
        ok = np.isfinite(times)
        idx = np.clip(np.rint(times[ok] / result.dt).astype(int), 0, result.t.size - 1)
        out[ok] = sep[idx, np.flatnonzero(ok)]
        return out

    return {
        "t": result.t,
        "separation": sep,
        "margin": float(result.safety_margin_m),
        "body_radius": float(result.body_radius_m),
        "sensor_range": float(result.sensor_range_m),
        "detect_t": detect_t,
        "detect_d": at(detect_t),
        "exit_t": exit_t,
        "exit_d": at(exit_t),
        "min_t": result.t[k_min],
        "min_d": sep[k_min, np.arange(m)],
    }


def kalman_series(result: RunResult, obstacle: int) -> dict[str, Any]:
    """Kalman estimates of one obstacle against truth (paper Fig. 13).

    Parameters
    ----------
    result : RunResult
        A logged run.
    obstacle : int
        Obstacle index (scenario order).

    Returns
    -------
    dict
        ``t_est`` (R,) s and ``x_est`` (R, 9) the filtered state [position m,
        velocity m/s, acceleration m/s^2] NED of every track of the obstacle,
        ``track_id`` (R,); ``t`` (K,) s and ``x_true`` (K, 9) the truth, its
        velocity and acceleration differentiated from the tick log;
        ``used_from``, ``detected`` (first scan with returns) and
        ``sensor_exit`` (surface leaves the range), s, NaN when they did not
        happen; ``tracks`` (list of track summaries).
    """
    trs = obstacle_tracks(result)[obstacle]
    ids = [tr["id"] for tr in trs]
    rows = np.flatnonzero(np.isin(result.track_id, ids))
    centres = result.obstacle_centers[:, obstacle, :]
    if result.t.size >= 3:
        vel = np.gradient(centres, result.dt, axis=0, edge_order=2)
        acc = np.gradient(vel, result.dt, axis=0, edge_order=2)
    else:
        vel = np.zeros_like(centres)
        acc = np.zeros_like(centres)
    used = trs[0]["used_from_s"] if trs and trs[0]["used_from_s"] is not None else np.nan
    detected = result.first_detected_s()[obstacle]
    inside = np.flatnonzero(result.separation[:, obstacle] <= result.sensor_range_m)
    exit_t = (float(result.t[inside[-1] + 1])
              if inside.size and inside[-1] + 1 < result.t.size else np.nan)
    return {
        "t_est": result.step_t[result.track_step[rows]],
        "x_est": result.track_x[rows],
        "track_id": result.track_id[rows],
        "t": result.t,
        "x_true": np.concatenate([centres, vel, acc], axis=1),
        "used_from": float(used),
        "detected": np.nan if detected is None else float(detected),
        "sensor_exit": exit_t,
        "tracks": trs,
    }


def cluster_series(result: RunResult) -> dict[str, Any]:
    """Cluster management over time (paper Fig. 21).

    Returns
    -------
    dict
        Per tracker step: ``step_t`` (T,) s, ``cl_case`` (T,) 1 ... 6,
        ``n_clusters`` (T,). Per decision: ``dec_t`` (G,) s, ``n_threat``
        (G,) tracks on a collision course, ``n_used`` (G,) tracks given to
        guidance, ``threat_by_obstacle`` (G, M) bool, ``source_obstacle`` (G,)
        1-based obstacle number whose tube gave the aiming point, 0 when
        flying to the goal, -1 when avoiding with a fallback point.
    """
    case = np.array([CL_CASES.index(str(c)) + 1 for c in result.step_cl_case], dtype=int)
    owner = {tr["id"]: tr["obstacle_index"] for tr in result.track_summaries()}
    n_obs = len(result.radii)
    g = result.dec_t.size
    threat = np.zeros((g, n_obs), dtype=bool)
    for j in range(n_obs):
        ids = [tid for tid, o in owner.items() if o == j]
        if ids:
            threat[:, j] = np.isin(result.dec_threat_ids, ids).any(axis=1)
    source = np.zeros(g, dtype=int)
    for i in range(g):
        if not result.dec_avoid[i]:
            continue
        o = owner.get(int(result.dec_source_track[i]))
        source[i] = -1 if o is None else int(o) + 1
    n_used = np.bincount(result.est_dec, minlength=g)[:g] if g else np.zeros(0, int)
    return {
        "step_t": result.step_t,
        "cl_case": case,
        "n_clusters": result.step_n_clusters,
        "dec_t": result.dec_t,
        "n_threat": np.count_nonzero(result.dec_threat_ids >= 0, axis=1),
        "n_used": n_used,
        "threat_by_obstacle": threat,
        "source_obstacle": source,
    }


def trajectory_series(
    runs: dict[str, RunResult],
    marks: Sequence[EventMark] = (),
    sphere_times: Sequence[tuple[str, float, Sequence[int] | None, str | None]] = (),
    margin_m: float | None = None,
) -> dict[str, Any]:
    """Vehicle paths, obstacle paths and spheres at key instants (paper Figs. 7, 16).

    Parameters
    ----------
    runs : dict
        Label -> run; the obstacles are taken from the longest run (all runs
        of one scenario share the obstacle truth).
    marks : sequence of EventMark
        Lettered points.
    sphere_times : sequence of (label, time s, obstacle indices or None, run label or None)
        Instants at which the listed obstacles' spheres (None: all) are drawn,
        with the vehicle of the named run (None: the first run) at that time.
    margin_m : float, optional
        Safety margin drawn around the spheres in the 2-D views, m (default:
        the first run's).

    Returns
    -------
    dict
        ``paths`` label -> (K, 3) NED m; ``obstacle_paths`` (K, M, 3);
        ``radii`` (M,); ``spheres`` list of (label, time, centres (M, 3),
        obstacle indices drawn, vehicle position (3,), index of its run);
        ``marks``; ``goal`` and ``start`` (3,); ``margin`` m.
    """
    if not runs:
        raise ValueError("trajectory_series needs at least one run")
    labels = list(runs)
    first = runs[labels[0]]
    longest = max(runs.values(), key=lambda r: r.t.size)
    n_obs = len(longest.radii)
    spheres = []
    for label, t, which, run in sphere_times:
        k = tick_index(longest, t)
        idx = list(range(n_obs)) if which is None else [int(j) for j in which]
        ri = labels.index(run) if run is not None else 0
        owner = runs[labels[ri]]
        uav = owner.position[tick_index(owner, t)].copy()
        spheres.append(
            (label, float(longest.t[k]), longest.obstacle_centers[k].copy(), idx, uav, ri)
        )
    return {
        "paths": {label: r.position for label, r in runs.items()},
        "obstacle_paths": longest.obstacle_centers,
        "radii": longest.radii,
        "spheres": spheres,
        "marks": list(marks),
        "goal": longest.goal,
        "start": longest.position[0],
        "margin": float(first.safety_margin_m if margin_m is None else margin_m),
    }


def decision_estimates(result: RunResult, g: int) -> tuple[list[ObstacleEstimate], list[int]]:
    """The obstacle estimates guidance got at decision ``g``, and their track ids."""
    rows = np.flatnonzero(result.est_dec == g)
    est = [
        ObstacleEstimate(
            result.est_position[i].copy(),
            result.est_velocity[i].copy(),
            result.est_acceleration[i].copy(),
            float(result.est_radius[i]),
        )
        for i in rows
    ]
    return est, [int(result.est_track_id[i]) for i in rows]


def construction_series(
    result: RunResult,
    g: int,
    params: TubeParams | ConeParams,
    path_horizon_s: float | None = None,
) -> dict[str, Any]:
    """Candidates, pruning and the chosen point at decision ``g`` (paper Figs. 14, 15, 23, 24).

    The decision is recomputed offline from the logged inputs with the pure
    guidance API, and every candidate is put through the pruning check (the
    guidance stops at the first passing one), so that the figure can show
    which candidates pass and which are pruned.

    Parameters
    ----------
    result : RunResult
        A tube or cone run.
    g : int
        Decision index.
    params : TubeParams or ConeParams
        The run's guidance parameters (TubeParams: bounding tube; ConeParams:
        collision-cone baseline).
    path_horizon_s : float, optional
        Length of the predicted obstacle paths drawn, s (default: the tube
        extent ``max t1 + Dt_b``, or the cone's collision horizon capped at 5 s).

    Returns
    -------
    dict
        ``t`` (s), ``algorithm``, ``uav_position`` / ``uav_velocity`` (3,),
        ``goal`` (3,), ``candidates`` (N, 3), ``source_track`` (N,),
        ``passed`` (N,) bool (passes eqs. 12-14 for the tube, the short-term
        check for the cone) and ``clearance`` (N,) m, ``chosen`` (3,), ``logged_aiming`` (3,)
        and ``matches_log`` (the recomputed point equals the logged one),
        ``track_ids``, ``estimates`` positions / velocities / radii, ``t1``
        per threatening track, ``paths`` (n, S, 3) predicted centres (eq. 2),
        ``path_t`` (S,), ``t1_centres`` (n, 3) predicted centres at each
        track's t1 (NaN for non-threats), ``n_pruned``, ``fallback``.
    """
    est, ids = decision_estimates(result, g)
    r = result.dec_uav_position[g]
    v = result.dec_uav_velocity[g]
    tube = isinstance(params, TubeParams)
    fn = tube_aiming_point if tube else cone_aiming_point
    dec = fn(r, v, result.goal, est, params=params)
    cand = dec.candidates
    n = len(est)
    P = np.array([e.position for e in est]).reshape(n, 3)
    V = np.array([e.velocity for e in est]).reshape(n, 3)
    A = np.array([e.acceleration for e in est]).reshape(n, 3)
    R = np.array([e.radius for e in est], dtype=float)
    if tube:
        clear = path_clearances(r, cand, P, V, A, R, params.speed_mps, params.detect_step)
        passed = clear > 0.0
    else:
        clear = short_term_clearance(cand, P, V, A, R, params.detect_step,
                                     params.prune_horizon_s)
        # the cone keeps points on (not inside) a predicted sphere, within its rounding tolerance
        passed = clear >= -getattr(_cone, "COVER_TOLERANCE_M", 0.0)
    t1 = np.full(n, np.nan)
    for j, tj in zip(dec.threat_indices, dec.t1, strict=True):
        t1[j] = tj
    if path_horizon_s is None:
        top = float(np.nanmax(t1)) if np.isfinite(t1).any() else 0.0
        path_horizon_s = top + params.tube_half_length if tube else min(
            5.0, max(top + 1.0, 2.0)
        )
    path_t = np.linspace(0.0, path_horizon_s, 201)
    paths = np.stack(
        [predict_obstacle_position(P[j], V[j], A[j], path_t) for j in range(n)]
    ).reshape(n, path_t.size, 3)
    t1_centres = np.full((n, 3), np.nan)
    for j in range(n):
        if np.isfinite(t1[j]):
            t1_centres[j] = predict_obstacle_position(P[j], V[j], A[j], np.array([t1[j]]))[0]
    chosen = (
        np.full(3, np.nan) if dec.aiming_point is None else np.asarray(dec.aiming_point, float)
    )
    return {
        "t": float(result.dec_t[g]),
        "algorithm": "tube" if tube else "cone",
        "uav_position": r,
        "uav_velocity": v,
        "goal": result.goal,
        "candidates": cand,
        "source_track": np.array([ids[int(s)] for s in dec.candidate_source], dtype=int),
        "passed": passed,
        "clearance": clear,
        "chosen": chosen,
        "logged_aiming": result.dec_aiming[g],
        "matches_log": bool(np.allclose(chosen, result.dec_aiming[g], equal_nan=True)),
        "track_ids": ids,
        "est_position": P,
        "est_velocity": V,
        "est_radius": R,
        "t1": t1,
        "paths": paths,
        "path_t": path_t,
        "t1_centres": t1_centres,
        "n_pruned": int(dec.n_pruned),
        "fallback": dec.fallback or "",
    }


def first_decision_index(result: RunResult, time_s: float | None) -> int | None:
    """Index of the first decision at or after ``time_s`` (None if none)."""
    if time_s is None or result.dec_t.size == 0:
        return None
    idx = np.flatnonzero(result.dec_t >= time_s - 1e-9)
    return int(idx[0]) if idx.size else None


def covers_all(result: RunResult) -> np.ndarray:
    """Per decision: guidance had an estimate of every obstacle, (G,) bool."""
    return decision_obstacles(result).all(axis=1)


def avoid_intervals(result: RunResult) -> list[tuple[float, float]]:
    """Time intervals [start, end) s in which guidance was avoiding (merged decisions)."""
    if result.dec_t.size == 0:
        return []
    period = float(np.median(np.diff(result.dec_t))) if result.dec_t.size > 1 else 0.05
    out: list[tuple[float, float]] = []
    for t, on in zip(result.dec_t, result.dec_avoid.astype(bool), strict=True):
        if not on:
            continue
        if out and abs(out[-1][1] - t) < 0.5 * period:
            out[-1] = (out[-1][0], float(t) + period)
        else:
            out.append((float(t), float(t) + period))
    return out
