"""The simulation loop: the one place that knows the rates.

Time is an integer tick count (``t = k * dt``, no drifting ``t += dt``). Every
tick (200 Hz) the position controller and the RK4 vehicle step run; every
``sensor_every_ticks`` ticks (20 Hz) the LiDAR scans, the scan (after the
configured latency, unless lost) goes to the tracker, and guidance turns the
usable tracks into the desired position.

Sensor faults and what guidance does meanwhile: a lost scan is not given to the
tracker (tracks keep their last estimate, nothing is deleted because of it);
a late scan is given to the tracker with its own time stamp when it arrives.
Guidance runs at every sensor tick in all cases, on the usable tracks of the
latest tracker output, each propagated from its measurement time to the
current time with the constant-acceleration model (eq. 2). So while the sensor
is silent or stale the vehicle keeps avoiding the predicted obstacles, and
tracks are removed only by the tracker when a delivered scan no longer sees
them.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable

import numpy as np

from tubeavoid.guidance import cone_aiming_point, tube_aiming_point
from tubeavoid.guidance.prediction import predict_obstacle_position, predict_obstacle_velocity
from tubeavoid.params import AllParams
from tubeavoid.scenario import Scenario
from tubeavoid.sim.result import RunResult
from tubeavoid.tracking import TrackManager
from tubeavoid.types import GuidanceDecision, ObstacleEstimate, Scan, TrackerOutput
from tubeavoid.vehicle.control import _control, _ctrl_consts
from tubeavoid.vehicle.dynamics import _clip_u, _consts, _rk4, hover_state
from tubeavoid.world.lidar import lidar_scan

ALGORITHMS = ("tube", "cone", "none")


def estimates_from_tracks(
    tracker_out: TrackerOutput, now_s: float
) -> tuple[list[ObstacleEstimate], list[int]]:
    """Usable tracks as guidance inputs, propagated to ``now_s`` (eq. 2).

    Parameters
    ----------
    tracker_out : TrackerOutput
        Latest tracker output (its ``time_s`` is the scan time).
    now_s : float
        Decision time, s.

    Returns
    -------
    estimates : list of ObstacleEstimate
        NED, SI; radius r_s includes the margin.
    track_ids : list of int
        Track id of each estimate.
    """
    dt = now_s - tracker_out.time_s
    estimates, ids = [], []
    for tr in tracker_out.tracks:
        if not tr.usable:
            continue
        p, v, a = tr.x[0:3], tr.x[3:6], tr.x[6:9]
        if dt != 0.0:
            p = predict_obstacle_position(p, v, a, dt)  # eq. (2)
            v = predict_obstacle_velocity(v, a, dt)  # eq. (7)
        estimates.append(ObstacleEstimate(p, v, a.copy(), float(tr.radius)))
        ids.append(tr.id)
    return estimates, ids


def guidance_function(algorithm: str, params: AllParams) -> Callable | None:
    """The guidance law named ``algorithm`` with its parameters bound.

    Returns
    -------
    callable or None
        ``f(uav_position, uav_velocity, goal, estimates) -> GuidanceDecision``
        (NED, SI), or None for "none" (fly to the goal).
    """
    if algorithm == "tube":
        return lambda p, v, g, obs: tube_aiming_point(p, v, g, obs, params=params.guidance)
    if algorithm == "cone":
        return lambda p, v, g, obs: cone_aiming_point(p, v, g, obs, params=params.cone)
    if algorithm == "none":
        return None
    raise ValueError(f"algorithm must be one of {', '.join(ALGORITHMS)}, got {algorithm!r}")


def setpoint_for(decision: GuidanceDecision | None, goal: np.ndarray) -> np.ndarray:
    """Desired position (NED, m): the aiming point while avoiding, else the goal (Table 2)."""
    if decision is not None and decision.avoid and decision.aiming_point is not None:
        return np.asarray(decision.aiming_point, dtype=float)
    return goal.copy()


def _clutter(
    origin: np.ndarray, n: int, range_m: float, rng: np.random.Generator
) -> np.ndarray:
    """``n`` points uniform in the ball of radius ``range_m`` around ``origin`` (NED, m)."""
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    r = range_m * rng.random(n) ** (1.0 / 3.0)
    return origin + d * r[:, None]


def simulate(
    scenario: Scenario,
    algorithm: str = "tube",
    seed: int | None = None,
    progress: Callable[[float], None] | None = None,
    *,
    perception: bool = True,
) -> RunResult:
    """Fly one scenario closed loop and log everything.

    Parameters
    ----------
    scenario : Scenario
        The encounter and its parameters.
    algorithm : {"tube", "cone", "none"}
        Guidance: the bounding tube, the paper's previous collision-cone
        algorithm, or straight to the goal.
    seed : int, optional
        Seed of the run's ``numpy.random.Generator`` (sensor noise, dropout,
        clutter). Without noise the run is deterministic whatever the seed.
    progress : callable, optional
        Called with the simulated time (s) once per simulated second.
    perception : bool
        Cluster and track every delivered scan (default). False, allowed only
        with ``algorithm="none"`` (which does not use the tracks), flies the
        world and the LiDAR alone: scans and their per-obstacle point counts
        (hence ``first_detected_s``) are logged, the track log stays empty.

    Returns
    -------
    RunResult
        Ends at collision (separation below the vehicle's body radius), at the
        goal (within ``goal_tolerance_m``) or at ``duration_s``.
    """
    guide = guidance_function(algorithm, scenario.params)
    if not perception and guide is not None:
        raise ValueError(f"perception=False needs algorithm 'none', got {algorithm!r}")
    params = scenario.params
    veh, ctrl, sens, sim, faults = (
        params.vehicle,
        params.control,
        params.sensor,
        params.sim,
        params.faults,
    )
    rng = np.random.default_rng(seed)
    dt = sim.dt_s
    every = sim.sensor_every_ticks
    n_ticks = int(round(scenario.duration_s / dt))
    latency_ticks = int(round(faults.latency_s / dt))
    obstacles = scenario.obstacles
    n_obs = len(obstacles)
    radii = np.array([o.radius for o in obstacles], dtype=float)
    goal = np.asarray(scenario.goal, dtype=float)
    tracker = TrackManager(params.tracking, dt_s=every * dt, sensor_range_m=sens.range_m)
    noisy = sens.range_noise_std_m > 0 or sens.dropout_prob > 0

    # Obstacle truth does not depend on the vehicle: every tick at once.
    t_log = np.arange(n_ticks + 1) * dt
    if n_obs:
        centers_all = np.stack([ob.positions(t_log) for ob in obstacles], axis=1)
    else:
        centers_all = np.zeros((t_log.size, 0, 3))
    center_rows = centers_all.tolist()
    radii_l = radii.tolist()
    gx, gy, gz = goal.tolist()
    body_r, goal_tol = veh.body_radius_m, sim.goal_tolerance_m
    vc, cc = _consts(veh), _ctrl_consts(ctrl)

    # Per-tick logs as lists of float rows (cheaper than array row writes).
    state_rows: list[list[float]] = []
    desired_rows: list[tuple[float, float, float]] = []
    att_rows: list[tuple[float, float, float]] = []
    scans_t, scan_pts, scan_n, scan_lost = [], [], [], []
    step_t, step_case, step_ncl = [], [], []
    tr_rows: list[tuple] = []
    dec_rows: list[tuple] = []
    est_rows: list[tuple] = []
    pending: deque[tuple[int, int, Scan]] = deque()  # (delivery tick, scan tick, scan)

    xl = hover_state(np.asarray(scenario.uav_position, float), math.radians(ctrl.yaw_deg), veh)
    xl = xl.tolist()
    desired = (gx, gy, gz)
    att_cmd = (0.0, 0.0, 0.0)
    latest: TrackerOutput | None = None
    outcome, t_collision, t_goal = "timeout", None, None
    second = int(round(1.0 / dt))
    wall0 = time.perf_counter()
    k = 0
    for k in range(t_log.size):
        t = k * dt
        px, py, pz = xl[0], xl[1], xl[2]
        state_rows.append(xl)

        if n_obs:
            sep_min = min(
                math.sqrt((cx - px) * (cx - px) + (cy - py) * (cy - py) + (cz - pz) * (cz - pz))
                - rad
                for (cx, cy, cz), rad in zip(center_rows[k], radii_l, strict=True)
            )
            if sep_min < body_r:
                outcome, t_collision = "collision", t
                desired_rows.append(desired)
                att_rows.append(att_cmd)
                break
        ex, ey, ez = gx - px, gy - py, gz - pz
        if math.sqrt(ex * ex + ey * ey + ez * ez) <= goal_tol:
            outcome, t_goal = "goal_reached", t
            desired_rows.append(desired)
            att_rows.append(att_cmd)
            break

        sensor_tick = k % every == 0
        if sensor_tick:
            pos = np.array(xl[0:3])
            centers = centers_all[k]
            scan_rng = rng if noisy else None
            scan = lidar_scan(pos, centers, radii, sens, time_s=t, rng=scan_rng)
            counts = np.bincount(scan.hit_index[scan.hit_index >= 0], minlength=n_obs)[:n_obs]
            lost = faults.scan_dropout_prob > 0 and rng.random() < faults.scan_dropout_prob
            scans_t.append(t)
            scan_pts.append(counts)
            scan_n.append(len(scan.points))
            scan_lost.append(lost)
            if not lost:
                if faults.clutter_points > 0:
                    extra = _clutter(pos, faults.clutter_points, sens.range_m, rng)
                    scan = Scan(
                        scan.time_s,
                        scan.origin,
                        np.vstack([scan.points, extra]),
                        np.concatenate([scan.hit_index, -np.ones(len(extra), dtype=int)]),
                    )
                if perception:
                    pending.append((k + latency_ticks, k, scan))

        while pending and pending[0][0] <= k:
            _, k_scan, delivered = pending.popleft()
            latest = tracker.step(delivered.time_s, delivered.points, delivered.origin)
            si = len(step_t)
            step_t.append(delivered.time_s)
            step_case.append(latest.cl_case)
            step_ncl.append(latest.n_clusters)
            truth_c = centers_all[k_scan]
            for tr in latest.tracks:
                if n_obs:
                    truth = int(np.argmin(np.linalg.norm(truth_c - tr.x[0:3], axis=1)))
                else:
                    truth = -1
                tr_rows.append(
                    (si, tr.id, tr.x, tr.P, tr.radius, tr.usable, truth, tr.measured_center)
                )

        if sensor_tick:
            decision: GuidanceDecision | None = None
            ids: list[int] = []
            if guide is not None and latest is not None:
                estimates, ids = estimates_from_tracks(latest, t)
                decision = guide(pos.copy(), np.array(xl[3:6]), goal, estimates)
                gi = len(dec_rows)
                for e, tid in zip(estimates, ids, strict=True):
                    est_rows.append((gi, tid, e.position, e.velocity, e.acceleration, e.radius))
            setpoint = setpoint_for(decision, goal)
            if not np.isfinite(setpoint).all():
                raise ValueError(f"guidance gave a non-finite setpoint {setpoint}")
            desired = tuple(setpoint.tolist())
            if guide is not None:
                dec_rows.append(_decision_row(t, pos, np.array(xl[3:6]), decision, ids))

        # The controller and the RK4 step on floats (position_control and
        # rk4_step without their array wrappers; same arithmetic).
        w, _, roll_c, pitch_c, *_ = _control(xl, *desired, vc, cc)
        att_cmd = (roll_c, pitch_c, cc.yaw)
        desired_rows.append(desired)
        att_rows.append(att_cmd)
        xl = _rk4(xl, _clip_u(w, vc), dt, vc)
        if progress is not None and k % second == 0 and k > 0:
            progress(t)

    state_log = np.array(state_rows, dtype=float)
    centers_log = centers_all[: k + 1]
    # Same arithmetic as a per-tick norm: ((dx^2 + dy^2) + dz^2) along the last axis.
    sep_log = np.linalg.norm(centers_log - state_log[:, None, 0:3], axis=2) - radii
    n = k + 1
    wall = time.perf_counter() - wall0
    return RunResult(
        scenario=scenario.name,
        algorithm=algorithm,
        seed=seed,
        outcome=outcome,
        collision_time_s=t_collision,
        goal_time_s=t_goal,
        wall_time_s=wall,
        body_radius_m=veh.body_radius_m,
        safety_margin_m=params.tracking.safety_margin_m,
        sensor_range_m=sens.range_m,
        goal=goal,
        radii=radii,
        t=t_log[:n],
        state=state_log,
        desired=np.array(desired_rows, dtype=float).reshape(n, 3),
        attitude_cmd=np.array(att_rows, dtype=float).reshape(n, 3),
        obstacle_centers=centers_log.copy(),
        separation=sep_log,
        scan_t=np.array(scans_t, dtype=float),
        scan_points_per_obstacle=np.array(scan_pts, dtype=int).reshape(len(scan_pts), n_obs),
        scan_n_points=np.array(scan_n, dtype=int),
        scan_lost=np.array(scan_lost, dtype=bool),
        step_t=np.array(step_t, dtype=float),
        step_cl_case=np.array(step_case, dtype="<U4"),
        step_n_clusters=np.array(step_ncl, dtype=int),
        **_track_arrays(tr_rows),
        **_decision_arrays(dec_rows),
        **_estimate_arrays(est_rows),
        meta={"source": scenario.source, "n_ticks": n},
    )


def _decision_row(
    t: float,
    pos: np.ndarray,
    vel: np.ndarray,
    decision: GuidanceDecision | None,
    ids: list[int],
) -> tuple:
    if decision is None:
        return (t, False, np.full(3, np.nan), -1, 0, 0, [], "", pos.copy(), vel.copy())
    aim = np.full(3, np.nan) if decision.aiming_point is None else np.asarray(decision.aiming_point)
    src = ids[decision.source_index] if decision.source_index is not None else -1
    threats = [ids[i] for i in decision.threat_indices]
    return (
        t,
        bool(decision.avoid),
        aim,
        src,
        int(len(decision.candidates)),
        int(decision.n_pruned),
        threats,
        decision.fallback or "",
        pos.copy(),
        vel.copy(),
    )


def _track_arrays(rows: list[tuple]) -> dict[str, np.ndarray]:
    if not rows:
        return {
            "track_step": np.zeros(0, int),
            "track_id": np.zeros(0, int),
            "track_x": np.zeros((0, 9)),
            "track_P": np.zeros((0, 9, 9)),
            "track_radius": np.zeros(0),
            "track_usable": np.zeros(0, bool),
            "track_truth_index": np.zeros(0, int),
            "track_measured_center": np.zeros((0, 3)),
        }
    cols = list(zip(*rows, strict=True))
    return {
        "track_step": np.array(cols[0], dtype=int),
        "track_id": np.array(cols[1], dtype=int),
        "track_x": np.array(cols[2], dtype=float),
        "track_P": np.array(cols[3], dtype=float),
        "track_radius": np.array(cols[4], dtype=float),
        "track_usable": np.array(cols[5], dtype=bool),
        "track_truth_index": np.array(cols[6], dtype=int),
        "track_measured_center": np.array(cols[7], dtype=float),
    }


def _decision_arrays(rows: list[tuple]) -> dict[str, np.ndarray]:
    g = len(rows)
    width = max([len(r[6]) for r in rows] + [1])
    threat = -np.ones((g, width), dtype=int)
    for i, r in enumerate(rows):
        threat[i, : len(r[6])] = r[6]
    return {
        "dec_t": np.array([r[0] for r in rows], dtype=float),
        "dec_avoid": np.array([r[1] for r in rows], dtype=bool),
        "dec_aiming": np.array([r[2] for r in rows], dtype=float).reshape(g, 3),
        "dec_source_track": np.array([r[3] for r in rows], dtype=int),
        "dec_n_candidates": np.array([r[4] for r in rows], dtype=int),
        "dec_n_pruned": np.array([r[5] for r in rows], dtype=int),
        "dec_threat_ids": threat,
        "dec_fallback": np.array([r[7] for r in rows], dtype="<U32"),
        "dec_uav_position": np.array([r[8] for r in rows], dtype=float).reshape(g, 3),
        "dec_uav_velocity": np.array([r[9] for r in rows], dtype=float).reshape(g, 3),
    }


def _estimate_arrays(rows: list[tuple]) -> dict[str, np.ndarray]:
    e = len(rows)
    return {
        "est_dec": np.array([r[0] for r in rows], dtype=int),
        "est_track_id": np.array([r[1] for r in rows], dtype=int),
        "est_position": np.array([r[2] for r in rows], dtype=float).reshape(e, 3),
        "est_velocity": np.array([r[3] for r in rows], dtype=float).reshape(e, 3),
        "est_acceleration": np.array([r[4] for r in rows], dtype=float).reshape(e, 3),
        "est_radius": np.array([r[5] for r in rows], dtype=float),
    }
