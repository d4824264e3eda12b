"""RunResult: everything one simulation logged, its metrics and its JSON summary.

Arrays are grouped by rate: per control tick (200 Hz), per LiDAR scan (20 Hz),
per tracker step (one per delivered scan), per track row (one per live track
and tracker step), per guidance decision, and per obstacle estimate given to
guidance. Frames: NED world, SI units.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

OUTCOMES = ("goal_reached", "collision", "timeout")


@dataclass
class RunResult:
    """Logged run. Built by :func:`tubeavoid.sim.simulate`; saved with :meth:`save`.

    Attributes (per group)
    ----------------------
    Per tick (K): ``t`` (s), ``state`` (K, 19) vehicle state (see
    :mod:`tubeavoid.vehicle.dynamics`), ``desired`` (K, 3) commanded position
    (NED, m), ``attitude_cmd`` (K, 3) roll/pitch/yaw commands (rad),
    ``obstacle_centers`` (K, M, 3) truth (NED, m), ``separation`` (K, M)
    vehicle centre to obstacle surface (m).
    Per scan (S): ``scan_t`` (s), ``scan_points_per_obstacle`` (S, M),
    ``scan_n_points`` (S,), ``scan_lost`` (S,) bool (whole-scan dropout).
    Per tracker step (T): ``step_t`` (s, scan time), ``step_cl_case`` (str),
    ``step_n_clusters``.
    Per track row (R): ``track_step`` (index into steps), ``track_id``,
    ``track_x`` (R, 9), ``track_P`` (R, 9, 9), ``track_radius`` (m),
    ``track_usable``, ``track_truth_index`` (nearest true obstacle),
    ``track_measured_center`` (R, 3).
    Per guidance decision (G): ``dec_t``, ``dec_avoid``, ``dec_aiming`` (G, 3,
    NaN when flying to the goal), ``dec_source_track`` (-1: none),
    ``dec_n_candidates``, ``dec_n_pruned``, ``dec_threat_ids`` (G, W) padded
    with -1, ``dec_fallback`` (str), ``dec_uav_position``, ``dec_uav_velocity``.
    Per estimate given to guidance (E): ``est_dec`` (index into decisions),
    ``est_track_id``, ``est_position``, ``est_velocity``, ``est_acceleration``,
    ``est_radius``.
    Candidates per decision (logged by :func:`tubeavoid.sim.simulate` for laws
    whose decisions carry verdicts, the tube, tube-safe and the cone; empty arrays in
    files written before): ``dec_cand_offsets`` (G + 1,) int, decision ``g``
    owns rows ``dec_cand_offsets[g]:dec_cand_offsets[g + 1]`` of
    ``dec_cand_points`` (C, 3) candidates before pruning (NED, m),
    ``dec_cand_index`` (C,) int their rows in the decision's full candidate
    list (of ``dec_n_candidates[g]``; at most ``log_candidates`` per
    decision, every k-th plus the chosen one, see
    :func:`tubeavoid.sim.loop.candidate_rows`) and ``dec_cand_kept`` (C,)
    bool, True for a candidate that passes the law's pruning check.
    Static world (optional, empty without ``[world]``/``[[static]]``):
    ``static_separation`` (K,) vehicle centre to the nearest static surface
    (ground, cylinder or box; m, negative inside).
    """

    scenario: str
    algorithm: str
    seed: int | None
    outcome: str
    collision_time_s: float | None
    goal_time_s: float | None
    wall_time_s: float
    body_radius_m: float
    safety_margin_m: float
    sensor_range_m: float
    goal: np.ndarray
    radii: np.ndarray
    t: np.ndarray
    state: np.ndarray
    desired: np.ndarray
    attitude_cmd: np.ndarray
    obstacle_centers: np.ndarray
    separation: np.ndarray
    scan_t: np.ndarray
    scan_points_per_obstacle: np.ndarray
    scan_n_points: np.ndarray
    scan_lost: np.ndarray
    step_t: np.ndarray
    step_cl_case: np.ndarray
    step_n_clusters: np.ndarray
    track_step: np.ndarray
    track_id: np.ndarray
    track_x: np.ndarray
    track_P: np.ndarray
    track_radius: np.ndarray
    track_usable: np.ndarray
    track_truth_index: np.ndarray
    track_measured_center: np.ndarray
    dec_t: np.ndarray
    dec_avoid: np.ndarray
    dec_aiming: np.ndarray
    dec_source_track: np.ndarray
    dec_n_candidates: np.ndarray
    dec_n_pruned: np.ndarray
    dec_threat_ids: np.ndarray
    dec_fallback: np.ndarray
    dec_uav_position: np.ndarray
    dec_uav_velocity: np.ndarray
    est_dec: np.ndarray
    est_track_id: np.ndarray
    est_position: np.ndarray
    est_velocity: np.ndarray
    est_acceleration: np.ndarray
    est_radius: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)
    dec_cand_offsets: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    dec_cand_index: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    dec_cand_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    dec_cand_kept: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    static_separation: np.ndarray = field(default_factory=lambda: np.zeros(0))

    # ------------------------------------------------------------------ io
    def save(self, path: str | Path) -> Path:
        """Write the result to a compressed ``.npz`` file (no pickles)."""
        path = Path(path)
        arrays: dict[str, np.ndarray] = {}
        scalars: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, np.ndarray):
                arrays[f.name] = value
            else:
                scalars[f.name] = value
        arrays["_scalars"] = np.array(json.dumps(scalars))
        np.savez_compressed(path, **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> RunResult:
        """Read a result written by :meth:`save`."""
        with np.load(Path(path), allow_pickle=False) as data:
            kwargs: dict[str, Any] = json.loads(str(data["_scalars"]))
            for name in data.files:
                if name != "_scalars":
                    kwargs[name] = data[name]
        return cls(**kwargs)

    # ------------------------------------------------------------- metrics
    @property
    def position(self) -> np.ndarray:
        """Vehicle position per tick, (K, 3), NED, m."""
        return self.state[:, 0:3]

    @property
    def velocity(self) -> np.ndarray:
        """Vehicle velocity per tick, (K, 3), NED, m/s."""
        return self.state[:, 3:6]

    @property
    def collided(self) -> bool:
        """True when the run ended in a collision."""
        return self.outcome == "collision"

    def tilt_deg(self) -> np.ndarray:
        """Angle between body z and world z per tick, degrees."""
        q = self.state[:, 6:10]
        x, y = q[:, 1], q[:, 2]
        # R[2,2] of the body->NED rotation is cos(tilt) for a unit quaternion
        c = 1.0 - 2.0 * (x * x + y * y) / np.sum(q * q, axis=1)
        return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))

    def path_length_m(self) -> float:
        """Length of the flown path, m."""
        return float(np.sum(np.linalg.norm(np.diff(self.position, axis=0), axis=1)))

    def first_detected_s(self) -> list[float | None]:
        """Per obstacle: time of the first delivered scan with a point on it, s (None: never).

        Scans lost to whole-scan dropout do not count: nothing reached tracking.
        """
        out: list[float | None] = []
        delivered = ~self.scan_lost.astype(bool)
        for j in range(len(self.radii)):
            hits = np.nonzero((self.scan_points_per_obstacle[:, j] > 0) & delivered)[0]
            out.append(float(self.scan_t[hits[0]]) if hits.size else None)
        return out

    def track_summaries(self) -> list[dict[str, Any]]:
        """Per track: id, truth obstacle, lifetime and estimation errors (JSON-ready)."""
        out = []
        step_t = self.step_t
        for tid in np.unique(self.track_id):
            rows = np.nonzero(self.track_id == tid)[0]
            steps = self.track_step[rows]
            truth = self.track_truth_index[rows]
            valid_truth = truth[truth >= 0]
            obstacle = int(np.bincount(valid_truth).argmax()) if valid_truth.size else None
            usable = self.track_usable[rows].astype(bool)
            first = float(step_t[steps[0]])
            used_from = float(step_t[steps[usable][0]]) if usable.any() else None
            last_step = int(steps[-1])
            removed = (
                float(step_t[last_step + 1]) if last_step + 1 < step_t.size else None
            )
            pos_rmse = vel_rmse = None
            if usable.any() and obstacle is not None:
                ur = rows[usable]
                times = step_t[self.track_step[ur]]
                p_true, v_true = self._obstacle_truth(obstacle, times)
                pos_rmse = _rmse(self.track_x[ur, 0:3] - p_true)
                vel_rmse = _rmse(self.track_x[ur, 3:6] - v_true)
            out.append(
                {
                    "id": int(tid),
                    "obstacle_index": obstacle,
                    "first_detected_s": _r(first),
                    "used_from_s": _r(used_from),
                    "removed_s": _r(removed),
                    "position_rmse_m": _r(pos_rmse, 4),
                    "velocity_rmse_mps": _r(vel_rmse, 4),
                }
            )
        return out

    def _obstacle_truth(self, j: int, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """True centre and velocity of obstacle j at the given times (from the tick log)."""
        idx = np.clip(np.rint(times / self.dt).astype(int), 0, self.t.size - 1)
        c = self.obstacle_centers[:, j, :]
        v = np.gradient(c, self.dt, axis=0)
        return c[idx], v[idx]

    @property
    def dt(self) -> float:
        """Control step, s."""
        return float(self.t[1] - self.t[0]) if self.t.size > 1 else 0.005

    def cl_case_runs(self) -> list[list[Any]]:
        """Run-length list of the CL case sequence: ``[["CL6", 0.0], ["CL1", 2.6], ...]``."""
        runs: list[list[Any]] = []
        for t, case in zip(self.step_t, self.step_cl_case, strict=True):
            if not runs or runs[-1][0] != case:
                runs.append([str(case), _r(float(t))])
        return runs

    def summary(self) -> dict[str, Any]:
        """The JSON object of ``tubeavoid run --json``."""
        sep = self.separation
        n_obs = len(self.radii)
        detected = self.first_detected_s()
        obstacles = []
        for j in range(n_obs):
            k = int(np.argmin(sep[:, j]))
            obstacles.append(
                {
                    "index": j,
                    "radius_m": float(self.radii[j]),
                    "min_separation_m": _r(float(sep[k, j]), 4),
                    "min_separation_time_s": _r(float(self.t[k])),
                    "first_detected_s": _r(detected[j]),
                }
            )
        min_sep = float(sep.min()) if sep.size else None
        statics = {}
        if self.static_separation.size:
            # Only runs with a static world carry the key: the summaries of
            # sphere-only runs stay exactly as they were.
            k = int(np.argmin(self.static_separation))
            s_min = float(self.static_separation[k])
            statics = {"static_min_separation_m": _r(s_min, 4),
                       "static_min_separation_time_s": _r(float(self.t[k]))}
            min_sep = s_min if min_sep is None else min(min_sep, s_min)
        return {
            "scenario": self.scenario,
            "algorithm": self.algorithm,
            "seed": self.seed,
            "outcome": self.outcome,
            "collided": self.collided,
            "collision_time_s": _r(self.collision_time_s),
            "goal_time_s": _r(self.goal_time_s),
            "min_separation_m": _r(min_sep, 4),
            "max_tilt_deg": _r(float(self.tilt_deg().max()), 3),
            "path_length_m": _r(self.path_length_m(), 3),
            "sim_time_s": _r(float(self.t[-1])),
            "wall_time_s": _r(self.wall_time_s, 3),
            "body_radius_m": self.body_radius_m,
            "safety_margin_m": self.safety_margin_m,
            "obstacles": obstacles,
            "tracks": self.track_summaries(),
            "cl_cases": self.cl_case_runs(),
            "avoidance": self.avoidance_summary(),
            **statics,
        }

    def avoidance_summary(self) -> dict[str, Any]:
        """Guidance statistics: decisions, avoiding decisions, first/last avoid
        times, and the first avoidance decision's aiming point (NED, m) and the
        index of the obstacle that triggered it (the true obstacle of its
        source track, else of its first threatening track; None if unknown)."""
        avoid = self.dec_avoid.astype(bool)
        times = self.dec_t[avoid]
        first_aim, first_obstacle = None, None
        if times.size:
            g = int(np.argmax(avoid))
            aim = self.dec_aiming[g]
            if np.all(np.isfinite(aim)):
                first_aim = [_r(float(c), 4) for c in aim]
            tid = int(self.dec_source_track[g])
            if tid < 0:
                threats = self.dec_threat_ids[g]
                tid = int(threats[0]) if threats.size and threats[0] >= 0 else -1
            first_obstacle = self._truth_of_track(tid, float(self.dec_t[g]))
        return {
            "decisions": int(self.dec_t.size),
            "avoid_decisions": int(avoid.sum()),
            "first_avoid_s": _r(float(times[0])) if times.size else None,
            "last_avoid_s": _r(float(times[-1])) if times.size else None,
            "fallbacks": int(np.sum(self.dec_fallback != "")),
            "first_aiming_point": first_aim,
            "first_avoid_obstacle": first_obstacle,
        }

    def _truth_of_track(self, track_id: int, time_s: float) -> int | None:
        """True obstacle index of track ``track_id`` at its last step up to ``time_s``."""
        if track_id < 0 or self.track_id.size == 0:
            return None
        step_ok = self.step_t[self.track_step] <= time_s + 1e-9
        rows = np.flatnonzero((self.track_id == track_id) & step_ok)
        if rows.size == 0:
            return None
        truth = int(self.track_truth_index[rows[-1]])
        return truth if truth >= 0 else None


def _rmse(err: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(err * err, axis=1))))


def _r(value: float | None, digits: int = 3) -> float | None:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return None
    return round(float(value), digits)
