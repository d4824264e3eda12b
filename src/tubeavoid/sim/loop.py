"""The simulation loop: the one place that knows the rates.

Time is an integer tick count (``t = k * dt``, no drifting ``t += dt``). Every
tick (200 Hz) the vehicle (:class:`tubeavoid.vehicle.Hexacopter`: position
controller and RK4 step) advances; every ``sensor_every_ticks`` ticks (20 Hz)
the LiDAR scans and the onboard pipeline (:class:`tubeavoid.avoider.Avoider`,
the same object a vehicle imports) turns the scan delivered by then into the
desired position. The loop only adds the world: obstacle truth, the sensor,
its faults, and the logs.

Sensor faults and what guidance does meanwhile: a lost scan is not given to the
Avoider (``points=None``: tracks keep their last estimate, nothing is deleted
because of it); a late scan is given with its own time stamp
(``scan_time_s``) at the first sensor tick after it arrives. The Avoider
decides at every sensor tick in all cases, on the usable tracks of the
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

from tubeavoid.avoider import Avoider
from tubeavoid.guidance.registry import ALGORITHMS, DEFAULT_ALGORITHM
from tubeavoid.scenario import Scenario
from tubeavoid.sim.result import RunResult
from tubeavoid.types import GuidanceDecision, Scan
from tubeavoid.vehicle.model import Hexacopter, sphere_gap
from tubeavoid.world.lidar import lidar_scan
from tubeavoid.world.static import any_moving, static_separation, statics_at

__all__ = ["ALGORITHMS", "CANDIDATES_PER_DECISION", "candidate_rows", "simulate"]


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
    algorithm: str = DEFAULT_ALGORITHM,
    seed: int | None = None,
    progress: Callable[[float], None] | None = None,
    *,
    perception: bool = True,
    log_candidates: int | None = None,
) -> RunResult:
    """Fly one scenario closed loop and log everything.

    Parameters
    ----------
    scenario : Scenario
        The encounter and its parameters.
    algorithm : str
        Guidance law, a name of :data:`tubeavoid.guidance.registry.ALGORITHMS`
        ("tube": the bounding tube; "cone": the paper's previous
        collision-cone algorithm; "none": straight to the goal; ...).
    seed : int, optional
        Seed of the run's ``numpy.random.Generator`` (sensor noise, dropout,
        clutter). Without noise the run is deterministic whatever the seed.
    progress : callable, optional
        Called with the simulated time (s) once per simulated second.
    perception : bool
        Run the onboard pipeline on every delivered scan (default). False,
        allowed only with ``algorithm="none"`` (which does not use the
        tracks), flies the world and the LiDAR alone: scans and their
        per-obstacle point counts (hence ``first_detected_s``) are logged, the
        track log stays empty.
    log_candidates : int, optional
        At most this many candidates logged per avoidance decision, each with
        its verdict (kept or pruned by the law's own pruning check), for
        replays; default :data:`CANDIDATES_PER_DECISION`, 0 logs none. When a
        decision has more, every ``ceil(N / (log_candidates - 1))``-th one in
        generation order is logged, plus the chosen one. Only laws whose
        decisions carry ``candidate_verdict`` (tube, cone) are logged. The
        verdicts are computed after the decision and do not change it.

    Returns
    -------
    RunResult
        Ends at collision (separation below the vehicle's body radius), at the
        goal (within ``goal_tolerance_m``) or at ``duration_s``.
    """
    wall0 = time.perf_counter()
    params = scenario.params
    cand_cap = CANDIDATES_PER_DECISION if log_candidates is None else int(log_candidates)
    if cand_cap < 0 or cand_cap == 1:
        raise ValueError(f"log_candidates must be 0 or at least 2, got {log_candidates}")
    avoider = Avoider(params, algorithm)  # raises on an unknown name
    guided = avoider.law.binder is not None
    if not perception and guided:
        raise ValueError(f"perception=False needs algorithm 'none', got {algorithm!r}")
    veh, sens, sim, faults = params.vehicle, params.sensor, params.sim, params.faults
    hexa = Hexacopter(veh, params.control)
    dt = sim.dt_s
    every = sim.sensor_every_ticks
    n_ticks = int(round(scenario.duration_s / dt))
    latency_ticks = int(round(faults.latency_s / dt))
    obstacles = scenario.obstacles
    n_obs = len(obstacles)
    radii = np.array([o.radius for o in obstacles], dtype=float)
    goal = np.asarray(scenario.goal, dtype=float)
    noisy = sens.range_noise_std_m > 0 or sens.dropout_prob > 0
    # The static world (ground, poles, boxes): intersected by the LiDAR and
    # part of the true separation; None keeps the spheres-only code paths.
    statics = tuple(scenario.statics) or None
    static_rows: list[float] = []
    # A moving box (a lorry) is placed anew at every tick.
    moving_statics = any_moving(statics)
    statics_t = statics

    # Obstacle truth does not depend on the vehicle: computed a block of ticks
    # at a time, so memory follows the simulated time, not duration_s.
    truth = _Truth(obstacles, dt, n_ticks)
    gx, gy, gz = goal.tolist()
    body_r, goal_tol = veh.body_radius_m, sim.goal_tolerance_m
    if seed is None and (noisy or faults.scan_dropout_prob > 0 or faults.clutter_points > 0):
        # A run that draws random numbers reports the seed it drew, so that
        # ``--seed`` repeats it; a deterministic run keeps "seed": null.
        seed = int(np.random.SeedSequence().entropy % (2**63))
    rng = np.random.default_rng(seed)

    # Per-tick logs: state and attitude-command rows one block of ticks at a
    # time (arrays), setpoints as a list of float tuples.
    state_blocks: list[np.ndarray] = []
    att_blocks: list[np.ndarray] = []
    desired_rows: list[tuple[float, float, float]] = []
    scans_t, scan_pts, scan_n, scan_lost = [], [], [], []
    step_t, step_case, step_ncl = [], [], []
    tr_rows: list[tuple] = []
    dec_rows: list[tuple] = []
    est_rows: list[tuple] = []
    cand_rows: list[tuple] = []  # per decision: (rows, points, kept)
    pending: deque[tuple[int, int, Scan]] = deque()  # (delivery tick, scan tick, scan)

    xa = hexa.hover_state(np.asarray(scenario.uav_position, float))
    state_blocks.append(xa[None, :])
    desired = (gx, gy, gz)
    att_last = np.zeros((1, 3))  # the attitude command of the previous tick
    nan_min = n_obs > _FEW_OBSTACLES
    outcome, t_collision, t_goal = "timeout", None, None
    second = int(round(1.0 / dt))
    k = 0
    # Every pass is one sensor tick k (a multiple of ``every``) and the ticks
    # up to the next one: the setpoint changes only at sensor ticks, so the
    # vehicle flies the block in one compiled call, which also makes the
    # sphere and goal tests of the ticks in between (with the sphere test of
    # the sensor tick, sphere_gap, stopping at the first event); the static
    # world is tested per tick here. Each tick k is tested in the order:
    # spheres, statics, goal.
    while True:
        t = k * dt
        px, py, pz = float(xa[0]), float(xa[1]), float(xa[2])
        if moving_statics:
            statics_t = statics_at(statics, t)

        if n_obs:
            if sphere_gap(px, py, pz, truth.centers(k), radii, nan_min) < body_r:
                outcome, t_collision = "collision", t
                desired_rows.append(desired)
                att_blocks.append(att_last)
                if statics is not None:
                    static_rows.append(static_separation((px, py, pz), statics_t))
                break
        if statics is not None:
            # True geometry: distance to the plane, cylinder or box surface.
            sep_static = static_separation((px, py, pz), statics_t)
            static_rows.append(sep_static)
            if sep_static < body_r:
                outcome, t_collision = "collision", t
                desired_rows.append(desired)
                att_blocks.append(att_last)
                break
        ex, ey, ez = gx - px, gy - py, gz - pz
        if math.sqrt(ex * ex + ey * ey + ez * ez) <= goal_tol:
            outcome, t_goal = "goal_reached", t
            desired_rows.append(desired)
            att_blocks.append(att_last)
            break

        # The sensor tick: scan, and the onboard pipeline's new setpoint.
        pos = xa[0:3].copy()
        vel = xa[3:6].copy()
        scan_rng = rng if noisy else None
        scan = lidar_scan(
            pos, truth.centers(k), radii, sens, time_s=t, rng=scan_rng, statics=statics_t
        )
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

        if perception:
            # A constant latency delivers at most one scan per scan period,
            # in order; the decision is made on the tracks it leaves.
            k_scan, delivered = k, None
            if pending and pending[0][0] <= k:
                _, k_scan, delivered = pending.popleft()
            out = avoider.step(
                t,
                None if delivered is None else delivered.points,
                pos,
                vel,
                goal,
                None if delivered is None else delivered.origin,
                scan_time_s=None if delivered is None else delivered.time_s,
            )
            if out.observed:
                _log_tracks(
                    out.tracks, truth.centers(k_scan), n_obs, (step_t, step_case, step_ncl),
                    tr_rows,
                )
            setpoint = out.setpoint
            if guided:
                gi = len(dec_rows)
                for e, tid in zip(out.estimates, out.track_ids, strict=True):
                    est_rows.append((gi, tid, e.position, e.velocity, e.acceleration, e.radius))
                dec_rows.append(_decision_row(t, pos, vel, out.decision, out.track_ids))
                cand_rows.append(_candidate_log(out.decision, cand_cap))
        else:
            setpoint = goal
        if not np.isfinite(setpoint).all():
            raise ValueError(f"guidance gave a non-finite setpoint {setpoint}")
        desired = tuple(setpoint.tolist())

        # Ticks k .. kb - 1 toward this setpoint; states of ticks k + 1 .. kb.
        kb = min(k + every, n_ticks + 1)
        nb = kb - k
        states, att, stop, event = hexa._advance_block(
            xa, desired, dt, nb, truth.span(k + 1, kb), radii, body_r, goal, goal_tol, nan_min
        )
        end = stop if event else None  # the block's terminal tick (offset from k)
        if statics is not None:
            for i in range(1, (stop if event else nb - 1) + 1):
                row = states[i - 1]
                if moving_statics:
                    statics_t = statics_at(statics, (k + i) * dt)
                sep_static = static_separation(
                    (float(row[0]), float(row[1]), float(row[2])), statics_t
                )
                static_rows.append(sep_static)
                if i == stop and event == 1:
                    break  # a sphere collision, tested first
                if sep_static < body_r:
                    end, event = i, 1
                    break
        if end is not None:
            if event == 1:
                outcome, t_collision = "collision", (k + end) * dt
            else:
                outcome, t_goal = "goal_reached", (k + end) * dt
            state_blocks.append(states[:end])
            att_blocks.append(att[:end])
            att_blocks.append(att[end - 1 : end])
            desired_rows.extend([desired] * (end + 1))
            _progress(progress, k, k + end, second, dt)
            k += end
            break
        state_blocks.append(states)
        att_blocks.append(att)
        desired_rows.extend([desired] * nb)
        _progress(progress, k, kb, second, dt)
        if kb > n_ticks:
            k = n_ticks
            break
        xa = states[nb - 1]
        att_last = att[nb - 1 : nb]
        k = kb

    n = k + 1
    state_log = np.concatenate(state_blocks, axis=0)[:n]
    centers_log = truth.log(k + 1)
    sep_log = np.empty(centers_log.shape[:2])
    for lo in range(0, centers_log.shape[0], _TRUTH_BLOCK_TICKS):
        hi = lo + _TRUTH_BLOCK_TICKS
        # Same arithmetic as a per-tick norm: ((dx^2 + dy^2) + dz^2) along the last axis.
        d = centers_log[lo:hi] - state_log[lo:hi, None, 0:3]
        sep_log[lo:hi] = np.linalg.norm(d, axis=2) - radii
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
        t=np.arange(n) * dt,
        state=state_log,
        desired=np.array(desired_rows, dtype=float).reshape(n, 3),
        attitude_cmd=np.concatenate(att_blocks, axis=0).reshape(n, 3),
        obstacle_centers=centers_log,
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
        **_candidate_arrays(cand_rows),
        meta={"source": scenario.source, "n_ticks": n},
        static_separation=np.array(static_rows, dtype=float).reshape(-1),
    )


CANDIDATES_PER_DECISION = 400
"""Candidates logged per avoidance decision (the tube makes up to 9,648 per
threatening obstacle; 400 rows of 3 floats, an index and a flag: 13 kB a
decision, and a replay draws at most 400)."""

_FEW_OBSTACLES = 16
"""Up to this many obstacles the collision test (:func:`~tubeavoid.vehicle.model.sphere_gap`,
compiled, at every tick) takes the smallest separation as Python's ``min``
does, above it as ``np.min`` does (they differ only with a NaN separation):
the loop's float and array tests of the version before it was compiled."""

_TRUTH_BLOCK_TICKS = 1000
"""Ticks of obstacle truth computed at once (5 s at 200 Hz)."""


def _progress(
    progress: Callable[[float], None] | None, lo: int, hi: int, second: int, dt: float
) -> None:
    """Call ``progress`` with the time of each whole second among ticks lo .. hi-1."""
    if progress is None:
        return
    for k in range(max(lo, 1), hi):
        if k % second == 0:
            progress(k * dt)


class _Truth:
    """Obstacle centres per tick, computed one block of ticks at a time."""

    def __init__(self, obstacles, dt: float, n_ticks: int) -> None:
        self._obstacles, self._dt, self._n = obstacles, dt, n_ticks + 1
        self._blocks: list[np.ndarray] = []

    def _block(self, b: int) -> int:
        while len(self._blocks) <= b:
            lo = len(self._blocks) * _TRUTH_BLOCK_TICKS
            t = np.arange(lo, min(lo + _TRUTH_BLOCK_TICKS, self._n)) * self._dt
            if self._obstacles:
                blk = np.stack([ob.positions(t) for ob in self._obstacles], axis=1)
            else:
                blk = np.zeros((t.size, 0, 3))
            self._blocks.append(blk)
        return b

    def centers(self, k: int) -> np.ndarray:
        """Centres at tick ``k``, (M, 3), NED, m."""
        b = self._block(k // _TRUTH_BLOCK_TICKS)
        return self._blocks[b][k - b * _TRUTH_BLOCK_TICKS]

    def span(self, lo: int, hi: int) -> np.ndarray:
        """Centres of ticks lo .. hi-1, (hi - lo, M, 3), C-contiguous, NED, m."""
        if hi <= lo:
            return np.zeros((0, len(self._obstacles), 3))
        b0 = self._block(lo // _TRUTH_BLOCK_TICKS)
        b1 = self._block((hi - 1) // _TRUTH_BLOCK_TICKS)
        if b0 == b1:
            o = b0 * _TRUTH_BLOCK_TICKS
            return self._blocks[b0][lo - o : hi - o]
        mid = (b0 + 1) * _TRUTH_BLOCK_TICKS
        return np.concatenate([self.span(lo, mid), self.span(mid, hi)])

    def log(self, n: int) -> np.ndarray:
        """Centres of ticks 0 .. n-1, (n, M, 3); the blocks are released."""
        self._block((n - 1) // _TRUTH_BLOCK_TICKS)
        out = np.concatenate(self._blocks[: (n - 1) // _TRUTH_BLOCK_TICKS + 1], axis=0)[:n]
        self._blocks = []
        return out


def _log_tracks(tracker_out, truth_centers, n_obs, step_logs, tr_rows) -> None:
    """Append one tracker step: its time, CL case and cluster count, and a row per
    track with the index of the nearest true obstacle (scoring only)."""
    step_t, step_case, step_ncl = step_logs
    si = len(step_t)
    step_t.append(tracker_out.time_s)
    step_case.append(tracker_out.cl_case)
    step_ncl.append(tracker_out.n_clusters)
    for tr in tracker_out.tracks:
        if n_obs:
            truth = int(np.argmin(np.linalg.norm(truth_centers - tr.x[0:3], axis=1)))
        else:
            truth = -1
        tr_rows.append((si, tr.id, tr.x, tr.P, tr.radius, tr.usable, truth, tr.measured_center))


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


def candidate_rows(n: int, chosen: int | None, cap: int) -> np.ndarray:
    """Rows of a decision's ``n`` candidates that are logged: at most ``cap``.

    All of them when ``n <= cap``; else every ``ceil(n / (cap - 1))``-th in
    generation order (which spreads them over every circle of every
    obstacle), plus ``chosen`` (the aiming point's row) when it is not among
    them. Sorted, unique.
    """
    if cap <= 0 or n == 0:
        return np.zeros(0, dtype=int)
    if n <= cap:
        return np.arange(n)
    rows = np.arange(0, n, math.ceil(n / (cap - 1)))
    if chosen is not None and 0 <= chosen < n:
        rows = np.union1d(rows, [chosen])
    return rows


def _candidate_log(decision: GuidanceDecision | None, cap: int) -> tuple:
    """Logged candidate rows, points (NED, m) and verdicts of one decision."""
    empty = (np.zeros(0, dtype=int), np.zeros((0, 3)), np.zeros(0, dtype=bool))
    if decision is None or not decision.avoid or decision.candidate_verdict is None:
        return empty
    cand = np.asarray(decision.candidates, dtype=float).reshape(-1, 3)
    rows = candidate_rows(cand.shape[0], decision.chosen_index, cap)
    if rows.size == 0:
        return empty
    kept = np.asarray(decision.candidate_verdict(rows), dtype=bool).reshape(rows.size)
    return rows, cand[rows], kept


def _candidate_arrays(rows: list[tuple]) -> dict[str, np.ndarray]:
    """Offsets (G + 1,) and the concatenated rows, points and verdicts."""
    offsets = np.zeros(len(rows) + 1, dtype=int)
    offsets[1:] = np.cumsum([r[0].size for r in rows], dtype=int)
    if offsets[-1] == 0:
        return {
            "dec_cand_offsets": offsets,
            "dec_cand_index": np.zeros(0, dtype=int),
            "dec_cand_points": np.zeros((0, 3)),
            "dec_cand_kept": np.zeros(0, dtype=bool),
        }
    return {
        "dec_cand_offsets": offsets,
        "dec_cand_index": np.concatenate([r[0] for r in rows]).astype(int),
        "dec_cand_points": np.concatenate([r[1] for r in rows]).reshape(-1, 3),
        "dec_cand_kept": np.concatenate([r[2] for r in rows]).astype(bool),
    }
