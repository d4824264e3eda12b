"""The onboard pipeline: LiDAR points in, position setpoint out, no simulator attached.

:class:`Avoider` is the system a vehicle imports; the simulator only flies it
(:func:`tubeavoid.sim.simulate` calls :meth:`Avoider.step` at every scan). Its
stages, each a plain call on named data::

    points (N, 3) NED
      -> perception   tubeavoid.perception.pipeline.perceive_scene
                      ground split, clusters, bounding spheres, static parts
      -> tracking     tubeavoid.tracking.TrackManager    CL1..CL6, Kalman filters
      -> prediction   estimates_at                       usable tracks at the decision time (eq. 2)
                      + static parts                     at rest, or the velocity of their
                                                         moving structure (StructureMotion)
      -> guidance     tubeavoid.guidance.registry        tube | cone | ... | none
      -> setpoint     setpoint_for                       aiming point, or the goal
      -> floor        tubeavoid.guidance.floor           never below the ground + margin

The scene (issue 17): the ground is segmented from each scan's points and
leaves the clustering; its plane is the floor of the setpoint. Clusters that
are static structure (poles, walls: no sphere fits them and they are larger
than ``StructureParams.max_part_radius_m``) are cut into parts of bounded
radius, and every part is given to guidance as a sphere from the latest
delivered scan, without a Kalman filter: a part's centre moves from scan to
scan as the visible surface changes with the vehicle's motion, which a filter
would read as obstacle motion, and a structure needs no convergence period
before it is avoided. A part is at rest (zero velocity and acceleration)
unless its cluster is seen to move: a structure cluster that stands where
the scan 0.5 s earlier saw through is registered onto that scan's structure
(:class:`tubeavoid.tracking.structure.StructureMotion`), and the parts of a
cluster that moved carry its velocity.
Static parts carry ids from :data:`STATIC_ID_BASE` up (per scan). Scans
without ground returns and without structure run exactly the paper's
pipeline.

Usage::

    from tubeavoid.avoider import Avoider
    avoider = Avoider()                        # paper defaults, bounding tube
    out = avoider.step(t, points, position, velocity, goal)
    send_position_setpoint(out.setpoint)       # NED, m

Call :meth:`Avoider.step` once per scan (20 Hz in the paper) with the scan's
points in the NED world frame. The tracker is the only state; a call that
raises leaves it exactly as it was. This module imports no simulator, vehicle,
CLI or plotting code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from tubeavoid.guidance.floor import floor_setpoint, floor_sphere
from tubeavoid.guidance.prediction import (
    as_vector3,
    predict_obstacle_position,
    predict_obstacle_velocity,
)
from tubeavoid.guidance.registry import DEFAULT_ALGORITHM, get_law
from tubeavoid.params import AllParams
from tubeavoid.perception.ground import GroundSegmentation
from tubeavoid.perception.pipeline import PerceptionOutput, perceive_scene
from tubeavoid.tracking.manager import TrackManager, filter_old_enough
from tubeavoid.tracking.structure import StructureMotion
from tubeavoid.types import GuidanceDecision, ObstacleEstimate, TrackerOutput

__all__ = [
    "FLOOR_ID", "STATIC_ID_BASE", "Avoider", "AvoiderOutput", "estimates_at", "setpoint_for",
]

FLOOR_ID = 999_999
"""Id of the floor's obstacle in ``AvoiderOutput.track_ids`` when a decision
was taken again with it (:func:`tubeavoid.guidance.floor.floor_sphere`)."""

STATIC_ID_BASE = 1_000_000
"""Id of the first static part of a scan in ``AvoiderOutput.track_ids`` (then
+1, +2, ...): far above any Kalman track id, and positive like them."""


@dataclass(frozen=True)
class AvoiderOutput:
    """Result of one :meth:`Avoider.step`.

    Attributes
    ----------
    setpoint : ndarray, shape (3,)
        Desired position for the position controller, NED, m: the aiming
        point while avoiding, else the goal.
    decision : GuidanceDecision or None
        The guidance decision (None for algorithm "none").
    tracks : TrackerOutput or None
        The latest tracker output (CL case, ids, Kalman states, r_s): this
        step's scan, or the last scan before it when this step had none; None
        before the first scan.
    estimates : tuple of ObstacleEstimate
        The usable tracks as given to guidance, propagated to ``time_s``.
    track_ids : tuple of int
        Track id of each estimate.
    observed : bool
        This step processed a scan (``points`` was not None).
    n_dropped_points : int
        Non-finite point rows dropped from this step's scan (sensors report
        NaN for "no return").
    stale : bool
        No scan has arrived for more than ``TrackingParams.stale_scan_hold_s``:
        the setpoint is the vehicle's own position (brake and hold).
    ground : GroundSegmentation or None
        Ground of the latest delivered scan (mask over its finite points and
        plane; None when segmentation is off or before the first scan).
    static : PerceptionOutput or None
        Static parts of the latest delivered scan (their spheres are the
        estimates with ids from ``STATIC_ID_BASE``); None before the first scan.
    floor_applied : bool
        The setpoint was moved up onto the floor (ground + margin). When the
        law's first decision avoided downwards below the floor, the decision
        was taken again with the floor as a sphere at rest below the vehicle
        (id :data:`FLOOR_ID` among the estimates).
    static_velocities : ndarray, shape (n_parts, 3), or None
        Velocity of each static part, NED, m/s (zero: at rest), as given to
        guidance; None before the first scan.
    """

    setpoint: np.ndarray
    decision: GuidanceDecision | None
    tracks: TrackerOutput | None
    estimates: tuple[ObstacleEstimate, ...]
    track_ids: tuple[int, ...]
    observed: bool = True
    n_dropped_points: int = 0
    stale: bool = False
    ground: GroundSegmentation | None = None
    static: PerceptionOutput | None = None
    floor_applied: bool = False
    static_velocities: np.ndarray | None = None


def estimates_at(
    tracker_out: TrackerOutput | None, now_s: float, young_after_s: float | None = None
) -> tuple[list[ObstacleEstimate], list[int]]:
    """Usable tracks as guidance inputs, propagated to ``now_s`` (eqs. 2 and 7).

    Parameters
    ----------
    tracker_out : TrackerOutput or None
        Latest tracker output (its ``time_s`` is the scan time); None: no
        scan yet, no estimates.
    now_s : float
        Decision time, s.
    young_after_s : float, optional
        Also tracks not yet usable whose filter is at least this old at the
        scan, s (``TrackingParams.young_tracks_after_s``); None: usable only.

    Returns
    -------
    estimates : list of ObstacleEstimate
        NED, SI; radius r_s includes the margin; ``age_s`` is the age of the
        track's filter, s (``TrackSnapshot.filter_start_s``).
    track_ids : list of int
        Track id of each estimate.
    """
    if tracker_out is None:
        return [], []
    dt = now_s - tracker_out.time_s
    estimates, ids = [], []
    for tr in tracker_out.tracks:
        start = tr.first_detected_s if tr.filter_start_s is None else tr.filter_start_s
        if not tr.usable and (
            young_after_s is None
            or not filter_old_enough(tracker_out.time_s - start, young_after_s)
        ):
            continue
        p, v, a = tr.x[0:3], tr.x[3:6], tr.x[6:9]
        if dt != 0.0:
            p = predict_obstacle_position(p, v, a, dt)  # eq. (2)
            v = predict_obstacle_velocity(v, a, dt)  # eq. (7)
        estimates.append(ObstacleEstimate(p, v, a.copy(), float(tr.radius), age_s=now_s - start))
        ids.append(tr.id)
    return estimates, ids


def setpoint_for(decision: GuidanceDecision | None, goal: np.ndarray) -> np.ndarray:
    """Desired position (NED, m): the aiming point while avoiding, else the goal (Table 2)."""
    if decision is not None and decision.avoid and decision.aiming_point is not None:
        return np.asarray(decision.aiming_point, dtype=float)
    return np.array(goal, dtype=float)


def _time(value: Any, name: str) -> float:
    try:
        t = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number of seconds, got {value!r}") from None
    if not math.isfinite(t):
        raise ValueError(f"{name} must be finite, got {t}")
    return t


def _points(value: Any) -> tuple[np.ndarray, int]:
    """Validated (N, 3) float points with non-finite rows dropped, and their count."""
    try:
        pts = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError("points must be a numeric array of shape (N, 3)") from None
    if pts.size == 0:
        return np.zeros((0, 3)), 0
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
    # A finite sum proves every value finite (NaN and inf propagate) in one
    # pass; only a scan that fails it (or overflows) is checked point by point.
    with np.errstate(over="ignore", invalid="ignore"):
        total = float(pts.sum())
    if math.isfinite(total):
        return pts, 0
    finite = np.isfinite(pts).all(axis=1)
    if finite.all():
        return pts, 0
    return pts[finite], int(pts.shape[0] - np.count_nonzero(finite))


class Avoider:
    """Reactive avoider for one vehicle: perception, tracking, prediction, guidance.

    Parameters
    ----------
    params : AllParams, optional
        Tracking, guidance and sensor parameters (defaults: the paper's). The
        vehicle and simulation groups are not used here, except
        ``control.cruise_speed_mps``, which eq. (13)'s ``v_avg`` follows.
    algorithm : str
        Guidance law, a name of :data:`tubeavoid.guidance.registry.ALGORITHMS`.

    Raises
    ------
    ValueError
        Unknown algorithm.
    """

    def __init__(self, params: AllParams | None = None, algorithm: str = DEFAULT_ALGORITHM) -> None:
        self.params = params if params is not None else AllParams()
        self.law = get_law(algorithm)
        self.algorithm = self.law.name
        self._guide = self.law.bind(self.params)
        self._pipeline = self.law.pipeline_params(self.params)
        self._floor_margin = self._pipeline.floor_margin_m
        self.reset()

    def reset(self) -> None:
        """Forget every track and the time history: the next step starts over."""
        p = self._pipeline
        self._tracker = TrackManager(p.tracking, sensor_range_m=p.sensor.range_m)
        self._motion = StructureMotion(p.structure, p.sensor.azimuth_resolution_deg,
                                       p.sensor.elevation_resolution_deg)
        self._static_velocities: np.ndarray | None = None
        self._latest: TrackerOutput | None = None
        self._last_time: float | None = None
        self._last_scan_time: float | None = None
        self._last_observed: float | None = None
        self._ground: GroundSegmentation | None = None
        self._static: PerceptionOutput | None = None

    def step(
        self,
        time_s: float,
        points: np.ndarray | None,
        uav_position: np.ndarray,
        uav_velocity: np.ndarray,
        goal: np.ndarray,
        sensor_origin: np.ndarray | None = None,
        *,
        scan_time_s: float | None = None,
    ) -> AvoiderOutput:
        """Process one scan and return the position setpoint.

        Parameters
        ----------
        time_s : float
            Decision time, s: finite and strictly increasing from call to call.
        points : ndarray, shape (N, 3), or None
            LiDAR returns in the NED world frame, m (N may be 0: nothing in
            range). Non-finite rows are dropped and counted. None: no scan
            arrived this period (lost); the tracks are kept and predicted.
        uav_position, uav_velocity, goal : ndarray, shape (3,)
            Vehicle position (m), velocity (m/s) and goal (m), NED, finite.
        sensor_origin : ndarray, shape (3,), optional
            Sensor position at scan time, NED, m (default: ``uav_position``);
            lets the tracker tell a hidden obstacle from one leaving range.
        scan_time_s : float, optional
            Time the scan was taken, s (default ``time_s``): a late scan
            (latency) is tracked at its own time and the tracks predicted to
            ``time_s``. At most ``time_s``, strictly increasing between scans.

        Returns
        -------
        AvoiderOutput

        Raises
        ------
        ValueError
            A bad argument, named in the message. The Avoider's state is then
            exactly as before the call.
        """
        # Validate everything before any state changes.
        t = _time(time_s, "time_s")
        if self._last_time is not None and not t > self._last_time:
            raise ValueError(f"time_s must increase: {t} after {self._last_time}")
        pos = as_vector3(uav_position, "uav_position")
        vel = as_vector3(uav_velocity, "uav_velocity")
        goal_v = as_vector3(goal, "goal")
        observed = points is not None
        n_dropped = 0
        if observed:
            pts, n_dropped = _points(points)
            origin = pos if sensor_origin is None else as_vector3(sensor_origin, "sensor_origin")
            ts = t if scan_time_s is None else _time(scan_time_s, "scan_time_s")
            if ts > t:
                raise ValueError(f"scan_time_s must not be after time_s: {ts} > {t}")
            if self._last_scan_time is not None and not ts > self._last_scan_time:
                raise ValueError(f"scan_time_s must increase: {ts} after {self._last_scan_time}")

        if observed:
            pp = self._pipeline
            scene = perceive_scene(pts, pp.tracking, origin, pp.ground, pp.structure)
            moved, pending = self._motion.measure(ts, scene.structure, pts, origin)
            self._latest = self._tracker.update(ts, scene.moving, origin)
            self._motion.commit(pending)  # after the tracker: a failed step changes neither
            self._ground, self._static = scene.ground, scene.static
            self._static_velocities = moved[list(scene.part_structure)].reshape(-1, 3)
            self._last_scan_time = ts
            self._last_observed = t
        self._last_time = t
        estimates, ids = estimates_at(self._latest, t, self._pipeline.tracking.young_tracks_after_s)
        if self._static is not None and self._static.spheres:
            zero = np.zeros(3)
            ahead = t - self._last_scan_time
            for k, sph in enumerate(self._static.spheres):
                v = self._static_velocities[k]
                if v.any():  # a moving structure: its part flies on at the cluster's velocity
                    estimates.append(ObstacleEstimate(sph.center + v * ahead, v.copy(), zero,
                                                      float(sph.radius)))
                else:
                    estimates.append(ObstacleEstimate(sph.center, zero, zero, float(sph.radius)))
                ids.append(STATIC_ID_BASE + k)
        decision = None if self._guide is None else self._guide(pos, vel, goal_v, estimates)
        setpoint = setpoint_for(decision, goal_v)
        floor_applied = False
        gr = self._ground
        if gr is not None and gr.found and self._guide is not None:
            # The floor of guidance (tubeavoid.guidance.floor): "none" flies
            # straight to its goal, as the reference it is.
            lifted = floor_setpoint(setpoint, gr.normal, gr.offset_m, self._floor_margin)
            if lifted is not setpoint and decision is not None and decision.avoid:
                # The law avoided downwards, into the floor: decide again with
                # the floor below the vehicle as an obstacle at rest, so that
                # the law picks a way around or over instead of one that the
                # projection would flatten (tubeavoid.guidance.floor).
                estimates.append(floor_sphere(pos, gr.normal, gr.offset_m, self._floor_margin))
                ids.append(FLOOR_ID)
                decision = self._guide(pos, vel, goal_v, estimates)
                setpoint = setpoint_for(decision, goal_v)
                lifted = floor_setpoint(setpoint, gr.normal, gr.offset_m, self._floor_margin)
            floor_applied = lifted is not setpoint
            setpoint = lifted
        hold_s = self._pipeline.tracking.stale_scan_hold_s
        seen = self._last_observed
        stale = hold_s > 0.0 and seen is not None and t - seen > hold_s + 1e-9
        if stale:
            setpoint = pos.copy()  # stale data: brake and hold rather than fly on old tracks
        return AvoiderOutput(
            setpoint=setpoint,
            decision=decision,
            tracks=self._latest,
            estimates=tuple(estimates),
            track_ids=tuple(ids),
            observed=observed,
            n_dropped_points=n_dropped,
            stale=stale,
            ground=self._ground,
            static=self._static,
            floor_applied=floor_applied,
            static_velocities=(None if self._static_velocities is None
                               else self._static_velocities.copy()),
        )
