"""Multi-obstacle track management (paper Sec. IV, Table 2).

Per scan, on the clusters and bounding spheres of the perception stage
(:func:`tubeavoid.perception.perceive`: single linkage at d_ct, rim fragments
merged, clusters under ``min_cluster_points`` dropped): classify the scan into CL1..CL6 by the
change in the cluster count; associate clusters to tracks
(:mod:`tubeavoid.tracking.association`: converged tracks by their predicted
sphere, eq. (2), which also splits the merged cloud of two obstacles closer than
d_ct; transient tracks by the nearest centre, eq. (15)); update each track's
Kalman filter with the centre of its points' bounding sphere; create a track
for every cluster left unassigned; remove the tracks that got nothing.

The cluster count behind the CL case is the paper's: when two obstacles'
clouds merge the count drops (CL4) even though both tracks go on.

Choices where the paper is silent:

* Removal and coasting. A track still in its transient phase is removed as
  soon as it gets no cluster (paper). A converged track whose cluster is
  missing is kept on prediction alone for up to ``max_coast_s`` if its
  predicted sphere is well inside the field of regard (nearest surface point
  at least ``COAST_INSIDE_M`` inside the range): the obstacle is then hidden
  behind another one, not gone, and dropping it would blind guidance for the
  1 s convergence period of a new track. This needs the sensor position (an
  argument of :meth:`TrackManager.step`) and range (of the constructor);
  without them, and always for an obstacle that leaves the range, removal is
  immediate as in the paper (CL3, CL4). Ids are never reused.
* Filter start: one-point initialisation (measured centre, zero velocity and
  acceleration with a diffuse prior) at the first detection; the 1 s
  convergence period lets the first ~20 updates pin velocity and acceleration.
* Centre estimator per track. A track starts in "centroid" mode if its first
  cluster was too small for a sphere fit. If a fit becomes available while the
  track is still in its transient phase, the filter restarts at the fitted
  centre (same id and detection time; the convergence period counts again
  from the restart): the centroid sits 0.7 to 0.9 radii in
  front of the centre and the filter would read that jump as motion. Once in
  "fit" mode, a scan whose fit is rejected (a sliver of a few points at the
  range edge or behind an occluder) gives no update for a converged track, for
  up to ``max_coast_s``; after that, or for a transient track, the measurement
  is the centroid plus the track's last (fit - centroid) offset, which changes
  only slowly with the viewing geometry. A track already usable in centroid
  mode stays in centroid mode.
* r_s of a track is the running maximum of the per-scan values, so it never
  shrinks (guidance uses it as the keep-out radius; the visible cap, hence the
  raw per-scan value, shrinks when the obstacle is partly out of range or
  occluded). The per-scan value encloses the track's points plus the margin
  about the measured centre, is at least the fitted radius plus the margin,
  and, once the track is usable, also encloses the points about the filtered
  centre x[:3] that guidance uses (through the bound max |p - z| + |x - z|).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tubeavoid.params import TrackingParams
from tubeavoid.perception.bounding import BoundingSphere
from tubeavoid.perception.pipeline import PerceptionOutput, bound_point_sets, perceive
from tubeavoid.tracking import kalman
from tubeavoid.tracking.association import associate, classify_cl
from tubeavoid.types import TrackerOutput, TrackSnapshot

_AGE_TOL_S = 1e-9
"""Tolerance on the track age test, s: detection at 2.60 s is usable at 3.60 s
although 3.6 - 2.6 < 1.0 in floating point."""


def filter_old_enough(age_s: float, period_s: float) -> bool:
    """Has a filter of age ``age_s`` (s) run for ``period_s`` (s)? Within
    ``_AGE_TOL_S``, so that ages formed from tick times count the period's
    last tick."""
    return age_s >= period_s - _AGE_TOL_S


COAST_INSIDE_M = 1.0
"""A missing converged track coasts only if its predicted sphere's nearest
point is at least this far inside the sensor range, m. An obstacle that close
to the sensor returns a cap at least 1 m deep (hundreds of points), so its
absence means occlusion; nearer the range edge it means it is leaving."""


@dataclass
class _Track:
    """Mutable per-track state, private to the manager."""

    id: int
    x: np.ndarray
    P: np.ndarray
    first_detected_s: float
    filter_start_s: float
    state_time_s: float
    last_measured_s: float
    center: np.ndarray
    radius: float
    n_points: int
    mode: str
    offset: np.ndarray
    fit_radius: float


def _frozen(a: np.ndarray) -> np.ndarray:
    b = np.array(a, dtype=np.float64, copy=True)
    b.setflags(write=False)
    return b


def _max_dist(points: np.ndarray, center: np.ndarray) -> float:
    d = points - center
    return float(np.sqrt(np.max(np.einsum("ij,ij->i", d, d))))


class TrackManager:
    """Stateful multi-obstacle tracker: one call per LiDAR scan.

    Parameters
    ----------
    params : TrackingParams
        Clustering, bounding, filter and association settings. The filters
        step by the actual time between scans, so lost scans are handled.
    sensor_range_m : float, optional
        Radius of the field of regard, m (``LidarParams.range_m``). With the
        sensor position given to :meth:`step`, it enables coasting of
        occluded tracks; without it tracks are removed as in the paper.
    """

    def __init__(
        self,
        params: TrackingParams | None = None,
        sensor_range_m: float | None = None,
    ) -> None:
        self.params = params if params is not None else TrackingParams()
        if self.params.center_estimator not in ("fit", "centroid"):
            raise ValueError(f"unknown center_estimator {self.params.center_estimator!r}")
        self.sensor_range_m = None if sensor_range_m is None else float(sensor_range_m)
        self._tracks: list[_Track] = []
        self._next_id = 1
        self._n_prev = 0
        self._last_time: float | None = None
        self._H = kalman.ca_measurement_matrix()
        self._fq: dict[tuple[float, float], tuple[np.ndarray, np.ndarray]] = {}
        self._R = kalman.measurement_noise(self.params.measurement_noise_std_m)
        # Sample times of the predicted paths as fractions of the step (_samples).
        self._unit_times = np.linspace(0.0, 1.0, max(self.params.trajectory_samples, 2))

    @property
    def n_tracks_created(self) -> int:
        """Tracks created so far (the last id issued)."""
        return self._next_id - 1

    def _usable(self, track: _Track, time_s: float) -> bool:
        # The convergence period counts from the start of the filter that
        # produces the estimate: a restart (centroid -> fit) starts it again.
        return filter_old_enough(time_s - track.filter_start_s, self.params.convergence_time_s)

    def _body_radius(self, track: _Track) -> float:
        if np.isfinite(track.fit_radius):
            return track.fit_radius
        return max(track.radius - self.params.safety_margin_m, 0.0)

    # -- filters ------------------------------------------------------------

    def _initial(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = self.params
        return kalman.initial_state(
            z, p.measurement_noise_std_m, p.initial_velocity_std_mps, p.initial_accel_std_mps2
        )

    def _new_track(self, time_s: float, sph: BoundingSphere) -> _Track:
        x, P = self._initial(sph.center)
        track = _Track(
            id=self._next_id,
            x=x,
            P=P,
            first_detected_s=time_s,
            filter_start_s=time_s,
            state_time_s=time_s,
            last_measured_s=time_s,
            center=sph.center.copy(),
            radius=sph.radius,
            n_points=sph.n_points,
            mode=sph.method,
            offset=sph.center - sph.centroid,
            fit_radius=sph.fit_radius,
        )
        self._next_id += 1
        return track

    def _measurement(self, track: _Track, sph: BoundingSphere, time_s: float):
        """Centre measurement and action ("update", "restart" or "predict"); see module doc."""
        if track.mode == "fit":
            if sph.method == "fit":
                track.offset = sph.center - sph.centroid
                track.fit_radius = sph.fit_radius
                return sph.center, "update"
            z = sph.centroid + track.offset
            recent = time_s - track.last_measured_s <= self.params.max_coast_s + _AGE_TOL_S
            if self._usable(track, time_s) and recent:
                return z, "predict"
            return z, "update"
        if sph.method == "fit" and not self._usable(track, track.state_time_s):
            track.mode = "fit"
            track.offset = sph.center - sph.centroid
            track.fit_radius = sph.fit_radius
            return sph.center, "restart"
        return sph.centroid, "update"

    def _transition(self, dt: float, q: float) -> tuple[np.ndarray, np.ndarray]:
        """(F, Q) of a step of dt s with jerk noise q, cached: scan steps repeat exactly."""
        fq = self._fq.get((dt, q))
        if fq is None:
            if len(self._fq) > 256:
                self._fq.clear()
            fq = self._fq[dt, q] = (kalman.ca_transition(dt), kalman.ca_process_noise(dt, q))
        return fq

    def _advance(self, tracks: list[_Track], zs: list[np.ndarray] | None, time_s: float) -> None:
        """Predict the tracks to ``time_s`` in one batch, then update with zs if given."""
        if not tracks:
            return
        q = self.params.process_noise_jerk
        x = np.array([t.x for t in tracks])
        P = np.array([t.P for t in tracks])
        dts = [time_s - t.state_time_s for t in tracks]
        # Scans are periodic: one (F, Q) per distinct step, repeated for the tracks.
        if all(dt == dts[0] for dt in dts):
            f, g = self._transition(float(dts[0]), q)
            F = np.repeat(f[None], len(tracks), axis=0)
            Q = np.repeat(g[None], len(tracks), axis=0)
        else:
            steps, which = np.unique(np.array(dts), return_inverse=True)
            fq = [self._transition(float(dt), q) for dt in steps]
            F = np.array([f for f, _ in fq])[which]
            Q = np.array([g for _, g in fq])[which]
        x, P = kalman.predict(x, P, F, Q)
        if zs is not None:
            x, P = kalman.update(x, P, np.array(zs), self._H, self._R)
        for k, t in enumerate(tracks):
            t.x, t.P = x[k], P[k]
            t.state_time_s = time_s

    def _grow_radius(
        self, track: _Track, pts: np.ndarray, sph: BoundingSphere, time_s: float
    ) -> None:
        """Running-maximum r_s update (see module docstring)."""
        if np.array_equal(track.center, sph.center):
            about_z = sph.extent_m
        else:
            about_z = _max_dist(pts, track.center)
        reach = about_z
        if np.isfinite(track.fit_radius):
            reach = max(reach, track.fit_radius)
        if self._usable(track, time_s):
            # Triangle inequality: max |p - x| <= max |p - z| + |x - z|; a bound
            # larger than the exact value by at most |x - z| (mm once converged).
            reach = max(reach, about_z + float(np.linalg.norm(track.x[:3] - track.center)))
        track.radius = max(track.radius, reach + self.params.safety_margin_m)

    def _samples(self, tracks: list[_Track], time_s: float) -> np.ndarray:
        """Predicted centre paths (T, S, 3) from each track's state to now, eq. (2)."""
        x = np.array([t.x for t in tracks])
        dt = time_s - np.array([t.state_time_s for t in tracks])
        tau = dt[:, None] * self._unit_times
        tau = tau[:, :, None]
        return x[:, None, 0:3] + tau * x[:, None, 3:6] + 0.5 * tau * tau * x[:, None, 6:9]

    def _may_coast(self, track: _Track, time_s: float, origin: np.ndarray | None) -> bool:
        if origin is None or self.sensor_range_m is None or not self._usable(track, time_s):
            return False
        if time_s - track.last_measured_s > self.params.max_coast_s + _AGE_TOL_S:
            return False
        dt = time_s - track.state_time_s
        centre = kalman.predict_positions(track.x, np.array([dt]))[0]  # eq. (2)
        nearest = float(np.linalg.norm(centre - origin)) - self._body_radius(track)
        return nearest <= self.sensor_range_m - COAST_INSIDE_M

    # -- the step -------------------------------------------------------------

    def step(
        self, time_s: float, points: np.ndarray, sensor_origin: np.ndarray | None = None
    ) -> TrackerOutput:
        """Perceive one LiDAR scan (:func:`~tubeavoid.perception.perceive`) and
        :meth:`update` the tracks with it.

        Parameters
        ----------
        time_s : float
            Scan time, s; must not decrease between calls.
        points : ndarray, shape (N, 3)
            Returns, NED world frame, m; may be empty. Non-finite rows are ignored.
        sensor_origin : ndarray, shape (3,), optional
            Sensor position at scan time, NED world, m.

        Returns
        -------
        TrackerOutput
        """
        origin = None if sensor_origin is None else np.asarray(sensor_origin, dtype=np.float64)
        return self.update(time_s, perceive(points, self.params, origin), origin)

    def update(
        self,
        time_s: float,
        perception: PerceptionOutput,
        sensor_origin: np.ndarray | None = None,
    ) -> TrackerOutput:
        """Associate one scan's clusters to the tracks and update the filters.

        Parameters
        ----------
        time_s : float
            Scan time, s; must not decrease between calls.
        perception : PerceptionOutput
            The scan's clusters and bounding spheres
            (:func:`~tubeavoid.perception.perceive` with this tracker's params).
        sensor_origin : ndarray, shape (3,), optional
            Sensor position at scan time, NED world, m. Lets the sphere fits of
            split clouds reject centres on the sensor's side of the points and,
            with ``sensor_range_m``, enables coasting of occluded tracks.

        Returns
        -------
        TrackerOutput
            Table 2 case, cluster count (after merging rim fragments and
            dropping clusters under ``min_cluster_points``) and the live tracks
            ordered by id.
        """
        p = self.params
        time_s = float(time_s)
        if self._last_time is not None and time_s < self._last_time:
            raise ValueError(f"time went backwards: {time_s} < {self._last_time}")
        origin = None if sensor_origin is None else np.asarray(sensor_origin, dtype=np.float64)

        spheres, groups = list(perception.spheres), list(perception.clusters)
        n_now = len(spheres)
        cl_case = classify_cl(self._n_prev, n_now)

        tracks = self._tracks
        if tracks and groups:
            assoc = associate(
                self._samples(tracks, time_s),
                np.array([self._body_radius(t) for t in tracks]),
                np.array([t.center for t in tracks]),
                np.array([self._usable(t, t.state_time_s) for t in tracks]),
                groups,
                np.array([s.center for s in spheres]),
                np.array([s.extent_m for s in spheres]),
                p.cluster_cutoff_m,
                p.association_gate_m,
                max(p.min_cluster_points, 1),
            )
            own_points = [assoc.points(i, groups) for i in range(len(tracks))]
            whole = [assoc.whole_cluster(i, groups) for i in range(len(tracks))]
            new_sets = [assoc.cluster(j, groups) for j in assoc.new_clusters]
            new_spheres = [spheres[j] if j < n_now else None for j in assoc.new_clusters]
        else:
            own_points = [np.zeros((0, 3)) for _ in tracks]
            whole = [None for _ in tracks]
            new_sets, new_spheres = groups, list(spheres)

        # Bounding spheres of the point sets that are not one whole cluster.
        partial = [i for i, q in enumerate(own_points) if q.shape[0] and whole[i] is None]
        pieces = [k for k, sph in enumerate(new_spheres) if sph is None]
        bounds = bound_point_sets(
            [own_points[i] for i in partial] + [new_sets[k] for k in pieces], p, origin
        )
        extra = dict(zip(partial, bounds[: len(partial)], strict=True))
        for k, sph in zip(pieces, bounds[len(partial) :], strict=True):
            new_spheres[k] = sph

        kept: list[_Track] = []
        upd, zs, pred = [], [], []
        measured: list[tuple[_Track, np.ndarray, BoundingSphere]] = []
        for i, track in enumerate(tracks):
            q = own_points[i]
            if q.shape[0] == 0:
                if self._may_coast(track, time_s, origin):
                    pred.append(track)
                    track.center = np.full(3, np.nan)
                    track.n_points = 0
                    kept.append(track)
                continue  # lost: removed (CL3, CL4 or a missed cluster)
            sph = spheres[whole[i]] if whole[i] is not None else extra[i]
            z, action = self._measurement(track, sph, time_s)
            if action == "restart":
                track.x, track.P = self._initial(z)
                track.state_time_s = time_s
                track.filter_start_s = time_s
            elif action == "update":
                upd.append(track)
                zs.append(z)
            else:
                pred.append(track)
            if action != "predict":
                track.last_measured_s = time_s
            track.center = np.array(z, dtype=np.float64)
            track.n_points = int(q.shape[0])
            measured.append((track, q, sph))
            kept.append(track)
        self._advance(upd, zs, time_s)
        self._advance(pred, None, time_s)
        for track, q, sph in measured:
            self._grow_radius(track, q, sph, time_s)
        for sph in new_spheres:
            kept.append(self._new_track(time_s, sph))

        self._tracks = kept
        self._n_prev = n_now
        self._last_time = time_s
        snaps = tuple(
            TrackSnapshot(
                id=t.id,
                x=_frozen(t.x),
                P=_frozen(t.P),
                radius=float(t.radius),
                usable=self._usable(t, time_s),
                first_detected_s=t.first_detected_s,
                measured_center=_frozen(t.center),
                n_points=int(t.n_points),
                filter_start_s=t.filter_start_s,
            )
            for t in sorted(kept, key=lambda t: t.id)
        )
        return TrackerOutput(time_s=time_s, cl_case=cl_case, n_clusters=n_now, tracks=snaps)
