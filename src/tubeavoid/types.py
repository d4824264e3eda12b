"""Frozen dataclasses that cross stage boundaries.

All vectors are in the NED world frame (x north, y east, z down), SI units.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Scan:
    """One LiDAR scan.

    Attributes
    ----------
    time_s : float
        Scan time, s.
    origin : ndarray, shape (3,)
        Sensor position at scan time, NED, m.
    points : ndarray, shape (N, 3)
        Returned points, NED world frame, m.
    hit_index : ndarray, shape (N,), int
        Ground truth: index of the obstacle each point lies on (-1 for
        clutter). For logging and scoring only; perception must not read it.
    """

    time_s: float
    origin: np.ndarray
    points: np.ndarray
    hit_index: np.ndarray


@dataclass(frozen=True)
class ObstacleEstimate:
    """An obstacle as guidance sees it (constant-acceleration model, eq. 2).

    Attributes
    ----------
    position, velocity, acceleration : ndarray, shape (3,)
        Estimated centre position (m), velocity (m/s) and acceleration
        (m/s^2), NED.
    radius : float
        Bounding-sphere radius r_s, m, the safety margin included.
    age_s : float
        Age of the track's filter, s (``TrackSnapshot.filter_start_s``; inf,
        the default: not a track, e.g. structure or the floor). ``tube-safe``
        trusts the predicted course of a young track only over a short
        horizon (``TubeSafeParams.young_threat_s``); other laws ignore it.
    """

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    radius: float
    age_s: float = math.inf


@dataclass(frozen=True)
class GuidanceDecision:
    """Result of one guidance call.

    Attributes
    ----------
    avoid : bool
        Some obstacle is on a collision course by eq. (4).
    aiming_point : ndarray, shape (3,) or None
        Desired position, NED, m; None when there is no threat (fly to goal).
    threat_indices : tuple of int
        Indices (into the obstacle list given) of the threatening obstacles.
    t1 : tuple of float
        Per threatening obstacle, the first time ahead (s, relative to now)
        at which eq. (4) holds.
    candidates : ndarray, shape (N, 3)
        Every candidate before pruning, NED, m.
    candidate_source : ndarray, shape (N,), int
        Obstacle index that produced each candidate.
    n_pruned : int
        Candidates rejected by the pruning check before the one chosen.
    source_index : int or None
        Obstacle index whose tube (or cone) produced the chosen candidate;
        None when there is no threat or the aiming point is not a candidate
        ("escape").
    fallback : str or None
        Name of the fallback used, None in the nominal case: "escape" (the
        vehicle is inside an r_s: aim radially out), "max_clearance" (every
        candidate was pruned: the one with the largest predicted clearance),
        "hold" (every candidate was pruned and holding position keeps more
        predicted clearance than any flight: aiming point = UAV position),
        "los_normal" (near-zero obstacle velocity: circle normal along the
        line of sight), "instant_sphere" (cone: the vehicle is already inside
        the sphere predicted at t1, so the current sphere is used),
        "max_slack" (vo: no sampled velocity is admissible; the one with the
        most clearance slack), "least_violation" (orca: the linear program is
        infeasible; RVO2's 3-D fallback LP).
    chosen_index : int or None
        Row of ``candidates`` that became the aiming point (None when there is
        no threat or the aiming point is not a candidate, e.g. "escape").
    candidate_verdict : callable or None
        For logs and replays: ``candidate_verdict(rows)`` -> bool array, True
        for each of ``candidates[rows]`` that passes the law's own pruning
        check with this decision's inputs (the tube: the flight check of eqs.
        12-14, evaluated on demand; the cone: its short-term pruning, already
        evaluated). None when the law does not offer it or ran no check
        ("escape"). Calling it never changes the decision; it is not part of
        equality or the repr.
    """

    avoid: bool
    aiming_point: np.ndarray | None
    threat_indices: tuple[int, ...] = ()
    t1: tuple[float, ...] = ()
    candidates: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    candidate_source: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    n_pruned: int = 0
    source_index: int | None = None
    fallback: str | None = None
    chosen_index: int | None = None
    candidate_verdict: Callable[[np.ndarray], np.ndarray] | None = field(
        default=None, compare=False, repr=False
    )


@dataclass(frozen=True)
class TrackSnapshot:
    """State of one track after a sensor step.

    Attributes
    ----------
    id : int
        Track id, 1, 2, 3, ... in order of first detection.
    x : ndarray, shape (9,)
        Kalman state [position (m), velocity (m/s), acceleration (m/s^2)], NED.
    P : ndarray, shape (9, 9)
        State covariance, SI units.
    radius : float
        Bounding-sphere radius r_s, m, margin included.
    usable : bool
        The track is old enough for guidance (convergence period elapsed).
    first_detected_s : float
        Time of the track's first cluster, s.
    measured_center : ndarray, shape (3,)
        Centre of the cluster's bounding sphere this step, NED, m (NaN if the
        track got no cluster this step).
    n_points : int
        Points in the associated cluster this step.
    filter_start_s : float or None
        Start of the filter that produces ``x``, s: the first detection, or
        the restart on the first sphere fit (None: ``first_detected_s``).
        ``usable`` counts the convergence period from it.
    """

    id: int
    x: np.ndarray
    P: np.ndarray
    radius: float
    usable: bool
    first_detected_s: float
    measured_center: np.ndarray
    n_points: int
    filter_start_s: float | None = None


@dataclass(frozen=True)
class TrackerOutput:
    """Result of one tracking step.

    Attributes
    ----------
    time_s : float
        Scan time, s.
    cl_case : str
        "CL1" ... "CL6" (paper Table 2).
    n_clusters : int
        Clusters formed this step.
    tracks : tuple of TrackSnapshot
        Live tracks after the step, ordered by id.
    """

    time_s: float
    cl_case: str
    n_clusters: int
    tracks: tuple[TrackSnapshot, ...]
