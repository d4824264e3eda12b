"""Frozen parameter dataclasses with units and defaults.

Every physical parameter carries its unit in its name or comment and the reason
for its default. The paper (Park, Cho, Lee, IEEE Access) gives the sensing and
guidance design values of its eq. (16); the vehicle, controller and filter
values are "identical to those used in [24]", which is not available, so the
defaults below are chosen for a hexacopter of about 2 kg and documented one by
one. Scenario files override any field by name (``[vehicle]``, ``[control]``,
``[sensor]``, ``[tracking]``, ``[guidance]``, ``[cone]``, ``[vo]``, ``[orca]``,
``[sim]``, ``[faults]`` tables).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

GRAVITY_MPS2 = 9.80665
"""Standard gravity, m/s^2, acting along +z (down) in NED."""


def _check_ranges(obj: object, rules: dict[str, tuple[float, float, bool]]) -> None:
    """Raise ValueError naming the field when a value is outside its range.

    ``rules`` maps a field name to ``(low, high, low_inclusive)``; ``high`` is
    inclusive. Tuple fields are checked element by element. Non-finite values
    are always rejected.
    """
    cls = type(obj).__name__
    for name, (low, high, low_inclusive) in rules.items():
        value = getattr(obj, name)
        values = value if isinstance(value, tuple) else (value,)
        for v in values:
            ok = (
                isinstance(v, int | float)
                and not isinstance(v, bool)
                and math.isfinite(v)
                and (v >= low if low_inclusive else v > low)
                and v <= high
            )
            if not ok:
                lo = "[" if low_inclusive else "("
                raise ValueError(f"{cls}.{name} must be in {lo}{low}, {high}], got {value!r}")


def _check_int(obj: object, *names: str) -> None:
    """Raise ValueError naming the field when it is not an integer (bools excluded)."""
    for name in names:
        value = getattr(obj, name)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{type(obj).__name__}.{name} must be an integer, got {value!r}")


_POS = (0.0, math.inf, False)
_NONNEG = (0.0, math.inf, True)
_PROB = (0.0, 1.0, True)

# Upper (and a few lower) limits of the vehicle, controller, sensor, tracking
# and fault parameters. Each keeps a value inside what a multirotor scenario
# means; together they keep every simulated quantity finite and every scan's
# memory bounded (issue 11). A value exactly at a limit is accepted.
MAX_MASS_KG = 1000.0
"""Heaviest vehicle, kg: the largest cargo multirotors weigh a few hundred kg."""
MIN_MASS_KG = 0.01
"""Lightest vehicle, kg: the smallest flying micro quadrotors weigh about 25 g;
below 10 g the inverse mass makes thrust accelerations meaningless."""
MAX_ARM_LENGTH_M = 10.0
"""Longest rotor arm, m (a 20 m frame; the largest multirotors span under 10 m)."""
INERTIA_RANGE_KGM2 = (1e-6, 1e4)
"""Principal moments, kg m^2: a 27 g micro quadrotor has about 1.4e-5; 1e4
exceeds any multirotor. The lower limit bounds the angular accelerations."""
MAX_THRUST_COEFF = 1e-1
"""Largest rotor thrust coefficient, N/(rad/s)^2: a 2 m propeller is about
1e-2 (this vehicle's 10-inch one 1e-5)."""
MAX_DRAG_TORQUE_COEFF = 1e-2
"""Largest rotor drag-torque coefficient, N m/(rad/s)^2 (k_Q/k_T of 0.1 m at
MAX_THRUST_COEFF)."""
MAX_ROTOR_SPEED_RADPS = 1e4
"""Fastest rotor, rad/s: 95,000 rpm; micro motors reach about 50,000 rpm."""
MOTOR_TIME_CONSTANT_RANGE_S = (1e-3, 1.0)
"""Motor lag, s: brushless motors respond in a few to about 100 ms; at 1 ms
the lag is still resolved by RK4 at the default 5 ms step (dt/tau = 5 is
not: see scenario.py's joint step checks)."""
MAX_LINEAR_DRAG_NSPM = 100.0
"""Largest translational drag, N/(m/s): 100 N at 1 m/s, far above any airframe."""
MAX_ANGULAR_DRAG_NMSPRAD = 10.0
"""Largest rotational damping, N m/(rad/s)."""
MAX_BODY_RADIUS_M = 10.0
"""Largest vehicle enclosing sphere, m (with MAX_ARM_LENGTH_M)."""
MAX_SPEED_MPS = 50.0
"""Fastest speed a vehicle is commanded to or an obstacle moves at, m/s:
racing multirotors reach 40-50 m/s and birds under 30 m/s; at 100 m/s
closing speed the 20 m sensor gives 0.2 s of warning, less than any
reactive avoidance can use. Also bounds ``ControllerParams.cruise_speed_mps``."""
MAX_ACCEL_MPS2 = 50.0
"""Largest acceleration, m/s^2 (about 5 g): multirotors reach 2-4 g of thrust."""
MIN_CRUISE_SPEED_MPS = 0.1
"""Slowest cruise speed, m/s: it is also the v_avg of eq. (13) unless set, and
the flight check samples t_go = |p - r| / v_avg at t_d; at 0.1 m/s a 40 m
flight is 400 s, 8000 samples per candidate (1e-9 m/s tried to allocate
522 GiB)."""
MAX_VERTICAL_ACCEL_MPS2 = 9.0
"""Largest vertical acceleration command, m/s^2: the controller needs it below
g (9.81), where the commanded collective thrust would reach zero."""
MAX_GAIN = 1e4
"""Largest controller gain (1/s or 1/s^2): the default attitude gain is 100;
gains that large are only stable with small steps, which scenario.py checks."""
MAX_LIDAR_RANGE_M = 500.0
"""Longest sensor range, m: long-range automotive LiDARs reach 200-300 m."""
MAX_LIDAR_RATE_HZ = 1000.0
"""Fastest scan rate, Hz: spinning LiDARs scan at 5-20 Hz, flash LiDARs up to a
few hundred."""
MIN_LIDAR_RESOLUTION_DEG = 0.1
"""Finest ray step, degrees: the finest real spinning LiDARs step about 0.1
deg in azimuth (Velodyne HDL-64E 0.08, Ouster OS1 0.18). It caps the grid at
3600 x 1801 = 6.5 M rays per scan; measured: a 100 m sphere 1 m from the
sensor returns 1.16 M points in 0.6 s at 170 MB peak RSS (0.5 deg: 46 k
points). Issue 11: 0.001 deg climbed to 13 GB."""
MAX_RANGE_NOISE_STD_M = 10.0
"""Largest range noise standard deviation, m (real sensors: about 0.03 m)."""
MAX_TRACK_DISTANCE_M = 1000.0
"""Largest tracking distance or length parameter, m (cutoff, margin, gate,
fit limits): twice the longest sensor range."""
MAX_TRACK_TIME_S = 600.0
"""Longest tracking time parameter, s: the longest scenario (scenario.py's
MAX_DURATION_S)."""
MAX_KALMAN_STD = 1e3
"""Largest Kalman prior standard deviation or spectral density (SI)."""
MAX_POINT_COUNT = 1_000_000
"""Largest point-count threshold: no scan at MIN_LIDAR_RESOLUTION_DEG holds
more than 6.5 M rays, and thresholds of a million points select nothing."""
MAX_TRAJECTORY_SAMPLES = 1000
"""Most samples of a track's predicted path between scans (default 6): the
association cost grows with them."""
MAX_LATENCY_S = 1.0
"""Oldest scan delivered to tracking, s: 20 scans at 20 Hz. Scans are queued
for that long (memory), and a scan 1 s old is already 50 m stale at
MAX_SPEED_MPS. Was 10 s."""
MAX_CLUTTER_POINTS = 10_000
"""Most spurious points per scan: four times the returns of a 3 m sphere at
5 m, 200,000 points per second at 20 Hz, all clustered by single linkage
every scan (measured: 0.25 s of wall time per scan at the limit). Real
clutter (dust, rain) gives tens to hundreds. Was 1e6, which makes each scan's
clustering the whole cost of the run."""


@dataclass(frozen=True)
class VehicleParams:
    """Hexacopter rigid-body and rotor parameters (SI units).

    Six rotors in the standard 60-degree "+" layout: rotor ``i`` sits at
    azimuth ``60 * i`` degrees from the body x axis (forward), spin directions
    alternate (rotor 0 clockwise seen from above). Body frame is FRD
    (forward-right-down), world frame NED.
    """

    mass_kg: float = 2.0
    """Take-off mass, kg: the brief's "hexacopter of about 2 kg"."""
    arm_length_m: float = 0.275
    """Centre to rotor axis, m: a 550 mm-class hexacopter frame."""
    inertia_kgm2: tuple[float, float, float] = (0.0300, 0.0300, 0.0550)
    """Principal moments of inertia (Ixx, Iyy, Izz), kg m^2, body FRD: six
    0.1 kg motor/propeller/ESC stations at 0.275 m (Izz 0.045, Ixx = Iyy
    0.023) plus a 1.4 kg central body (battery, frame, avionics) of about
    0.2 x 0.2 x 0.1 m (Izz 0.009, Ixx 0.006)."""
    thrust_coeff: float = 1.0e-5
    """Rotor thrust per squared speed, N/(rad/s)^2: 10-inch propeller; hover at
    about 572 rad/s (5.5 krpm) for 2 kg."""
    drag_torque_coeff: float = 1.6e-7
    """Rotor drag torque per squared speed, N m/(rad/s)^2 (k_Q/k_T = 0.016 m,
    typical of 10-inch propellers)."""
    rotor_speed_min_radps: float = 0.0
    """Lowest rotor speed, rad/s: rotors may stop (no idle speed modelled)."""
    rotor_speed_max_radps: float = 900.0
    """Highest rotor speed, rad/s: thrust-to-weight ratio about 2.5."""
    motor_time_constant_s: float = 0.02
    """First-order lag from commanded to actual rotor speed, s: brushless
    motors with ESCs respond in 10-30 ms."""
    linear_drag_coeff_nspm: float = 0.25
    """Translational aerodynamic drag, N/(m/s), applied to world velocity:
    about 0.85 N at 3.4 m/s, small against the 7 N a 20-degree tilt gives."""
    angular_drag_coeff_nmsprad: float = 0.002
    """Rotational aerodynamic damping, N m/(rad/s), body frame: small (a
    1 rad/s roll rate decays with time constant 15 s on its own); the
    attitude loop supplies the damping."""
    body_radius_m: float = 0.40
    """Radius of the sphere enclosing the airframe and propellers, m: arm
    0.275 m plus a 0.127 m (5-inch) propeller radius. A separation (vehicle
    centre to obstacle surface) below this is a collision."""

    def __post_init__(self) -> None:
        _check_ranges(self, {
            "mass_kg": (MIN_MASS_KG, MAX_MASS_KG, True),
            "arm_length_m": (0.0, MAX_ARM_LENGTH_M, False),
            "inertia_kgm2": (*INERTIA_RANGE_KGM2, True),
            "thrust_coeff": (0.0, MAX_THRUST_COEFF, False),
            "drag_torque_coeff": (0.0, MAX_DRAG_TORQUE_COEFF, True),
            "rotor_speed_min_radps": (0.0, MAX_ROTOR_SPEED_RADPS, True),
            "rotor_speed_max_radps": (0.0, MAX_ROTOR_SPEED_RADPS, False),
            "motor_time_constant_s": (*MOTOR_TIME_CONSTANT_RANGE_S, True),
            "linear_drag_coeff_nspm": (0.0, MAX_LINEAR_DRAG_NSPM, True),
            "angular_drag_coeff_nmsprad": (0.0, MAX_ANGULAR_DRAG_NMSPRAD, True),
            "body_radius_m": (0.0, MAX_BODY_RADIUS_M, False),
        })
        if self.rotor_speed_min_radps >= self.rotor_speed_max_radps:
            raise ValueError(
                "VehicleParams.rotor_speed_min_radps must be below rotor_speed_max_radps"
            )


@dataclass(frozen=True)
class ControllerParams:
    """Cascaded position and attitude controller (paper Sec. II-B).

    Position loop: PD on the position error gives a desired acceleration; the
    proportional branch is a velocity command, shaped as a square root beyond
    a linear zone (the speed that can still brake at ``braking_accel_mps2``)
    and saturated at ``cruise_speed_mps``, so that a far goal is approached at
    cruise speed rather than with the unbounded speed of a pure PD law.

    Calibration (issue 12): the paper detects the Sim I obstacle at 3.35 s,
    which needs the vehicle 9.49-10.36 m along then, i.e. cruise reached at
    about the tilt-limited acceleration. The first build (cruise 3.4 m/s,
    kv 2.5 1/s, attitude 10 rad/s, linear position loop) was 9.04 m along
    and detected at 3.40 s (Sim II 0.15 s late). Each lag was cut where it
    arises: attitude natural frequency 10 -> 20 rad/s (0.2 -> 0.1 s of tilt
    build-up), velocity gain 2.5 -> 5 1/s (cruise approached 0.6 instead of
    1.3 m/s below it), and the cruise speed chosen in the paper's range of
    3.35-3.65 m/s (NOTES.md) to match the detection times: 3.6 m/s gives
    Sim I 3.35 s and Sim II 2.60 / 3.20 / 4.00 s (paper 2.60 / 3.15 / 3.95);
    3.5 m/s gave 3.35 s and 2.65 / 3.25 / 4.00 s. Free 30 m flight: 8.93 s.
    Only detection times and the free flight were used, never avoidance results.

    Thrust and roll/pitch commands follow from the desired acceleration; roll
    and pitch are limited to ``max_tilt_deg``. The attitude loop is PD on the attitude error.
    """

    cruise_speed_mps: float = 3.6
    """Speed limit of the position loop, m/s: calibrated on the paper's
    detection times (class docstring); the paper's vehicle flies 30 m in about
    10.3 s with a detour (NOTES.md: 3.35 to 3.65 m/s)."""
    position_gain_per_s: float = 2.0
    """Position error to velocity command in the linear zone, 1/s: linear up
    to a_b / kp^2 = 0.75 m from the setpoint; with the square-root shaping the
    command falls below the 3.6 m/s cruise 2.54 m from it."""
    velocity_gain_per_s: float = 5.0
    """Velocity error to acceleration command, 1/s. Unsaturated, the loop is
    the PD law a = kv kp e - kv v; with the vehicle's drag and the
    controller's drag feed-forward the effective kv is kv + c_d/m = 5.125 1/s:
    natural frequency 3.2 rad/s, damping 0.80, a sixth of the attitude loop's
    20 rad/s. The tilt limit holds the acceleration until 0.6 m/s below the
    commanded speed (the first build's 2.5 1/s: 1.3 m/s)."""
    max_tilt_deg: float = 20.0
    """Roll and pitch command limit, degrees (paper Sec. V)."""
    braking_accel_mps2: float = 3.0
    """Deceleration a_b of the square-root position loop, m/s^2 (ArduPilot's
    ``sqrt_controller``): beyond ``a_b / position_gain_per_s`` of speed the
    velocity command is ``sqrt(2 a_b (d - a_b / (2 kp^2)))`` toward a
    setpoint d metres away, the speed from which braking at a_b still stops
    there, instead of the linear ``kp d``. 3.0 m/s^2 is 84 % of the
    tilt-limited g tan(20 deg) = 3.57 m/s^2, leaving the velocity loop room to
    correct. 0: linear position loop (the first build)."""
    max_vertical_accel_mps2: float = 4.0
    """Vertical acceleration command limit, m/s^2: at +-4 m/s^2 the collective
    needs 24 to 57 % of the maximum thrust of 48.6 N, leaving rotor range for
    the attitude moments; it also bounds the tilt cone, (g - a_z) tan(tilt)."""
    attitude_gain_per_s2: tuple[float, float, float] = (400.0, 400.0, 64.0)
    """Attitude error to angular acceleration, 1/s^2 (roll, pitch, yaw): roll
    and pitch natural frequency 20 rad/s, six times the velocity loop and
    below half the 50 rad/s motor bandwidth (attitude loops of small
    multirotors run at 15-30 rad/s); yaw 8 rad/s (only held; at 4 rad/s the
    stiffer roll and pitch transients coupled 1.2 degrees into yaw)."""
    rate_gain_per_s: tuple[float, float, float] = (40.0, 40.0, 12.0)
    """Body-rate error to angular acceleration, 1/s (roll, pitch, yaw): roll and
    pitch critically damped, so that a saturated 20-degree tilt command is met
    without overshoot (at damping 0.75 the actual tilt overshoots it by about
    0.5 degree); yaw damping 0.75."""
    yaw_deg: float = 0.0
    """Held heading, degrees from north."""

    def __post_init__(self) -> None:
        _check_ranges(self, {
            "cruise_speed_mps": (MIN_CRUISE_SPEED_MPS, MAX_SPEED_MPS, True),
            "position_gain_per_s": (0.0, MAX_GAIN, False),
            "velocity_gain_per_s": (0.0, MAX_GAIN, False),
            "max_tilt_deg": (0.0, 60.0, False),
            "max_vertical_accel_mps2": (0.0, MAX_VERTICAL_ACCEL_MPS2, False),
            "braking_accel_mps2": (0.0, 20.0, True),
            "attitude_gain_per_s2": (0.0, MAX_GAIN, False),
            "rate_gain_per_s": (0.0, MAX_GAIN, False),
            "yaw_deg": (-360.0, 360.0, True),
        })


@dataclass(frozen=True)
class LidarParams:
    """Simulated spherical-field LiDAR (paper Sec. II-B1 and V).

    The resolution is not given in the paper ("identical to [24]"). It is
    chosen, together with ``max_incidence_deg``, so that single linkage at the
    paper's d_ct = 0.4 m keeps one sphere as one cluster out to the 20 m range.
    A returned point always has a neighbouring ray, one step towards the
    sphere's centre, whose return lies within about range * step /
    cos(incidence); with grazing returns allowed that distance has no bound
    (near the limb it grows like sqrt(2 D r step); measured worst links
    1.0 m at 1 degree and 0.69 m at 0.5 degree). Hence the incidence cutoff.
    Bound with the defaults: 20 m * 0.5 deg / cos 60 deg = 0.35 m. Measured
    largest single-linkage merge distance (minimum-spanning-tree edge) of one
    sphere, radii 1-3 m, centre 15 m to surface 19.5 m, sphere positions swept
    through one grid step: 0.30 m at 0.5 deg (25 % margin), 0.36 m at 0.6 deg
    (10 %), 0.41 m at 0.75 deg (splits). So 0.5 deg is the coarsest step with
    a clear margin (tests/unit/test_world_lidar_clusters.py checks radii 1-3 m
    at 5-19.5 m). It also sees a sphere whose surface is 0.05 m inside range
    head-on: such a sphere of radius 1 m shows a cap of 0.87 deg angular
    radius, and no direction is more than 0.36 deg from a ray. Cost: the
    full grid is 720 x 361 rays, but only rays near spheres are cast.
    """

    range_m: float = 20.0
    """Field-of-regard radius d_a, m (paper Sec. V)."""
    rate_hz: float = 20.0
    """Scan rate, Hz: sensor period 0.05 s (paper Sec. V)."""
    azimuth_resolution_deg: float = 0.5
    """Angle between neighbouring rays in azimuth, degrees (see the class
    docstring for the choice)."""
    elevation_resolution_deg: float = 0.5
    """Angle between neighbouring rays in elevation, degrees."""
    range_noise_std_m: float = 0.0
    """Standard deviation of Gaussian range noise, m (0: exact)."""
    dropout_prob: float = 0.0
    """Probability that a returned point is lost, independently per point."""
    max_incidence_deg: float = 60.0
    """Largest angle between a ray and the surface normal that still returns,
    degrees (90: every hit returns). Grazing returns are weak on real
    sensors; here the cutoff bounds the spacing of returns near the limb
    (class docstring). A grazing hit still occludes what lies behind it. A far
    sphere then shows a cap of about 60 degrees half-angle (of the 90 visible):
    its points span 0.87 r sideways instead of r."""

    def __post_init__(self) -> None:
        _check_ranges(self, {
            "range_m": (0.0, MAX_LIDAR_RANGE_M, False),
            "rate_hz": (0.0, MAX_LIDAR_RATE_HZ, False),
            "azimuth_resolution_deg": (MIN_LIDAR_RESOLUTION_DEG, 45.0, True),
            "elevation_resolution_deg": (MIN_LIDAR_RESOLUTION_DEG, 45.0, True),
            "range_noise_std_m": (0.0, MAX_RANGE_NOISE_STD_M, True),
            "dropout_prob": (0.0, 1.0, True),
            "max_incidence_deg": (0.0, 90.0, False),
        })


@dataclass(frozen=True)
class TrackingParams:
    """Clustering, bounding spheres, Kalman filters and track management."""

    cluster_cutoff_m: float = 0.4
    """Single-linkage cutoff d_ct, m (paper eq. 16)."""
    safety_margin_m: float = 2.0
    """Margin added to the bounding sphere, m (paper Sec. V)."""
    convergence_time_s: float = 1.0
    """Age after which a track's estimate is used by guidance, s (paper Sec. V)."""
    process_noise_jerk: float = 1.0
    """Continuous white-jerk spectral density of the constant-acceleration
    model, m^2/s^5: about 1 m/s^2 of acceleration change per second allowed,
    enough for obstacles that change their acceleration slowly while the
    paper's constant-acceleration obstacles are tracked to within 0.01 m/s
    after the 1 s convergence period."""
    measurement_noise_std_m: float = 0.05
    """Standard deviation of the sphere-centre measurement, m: the sphere fit
    is within 1 cm of the centre for up to 2 cm of range noise (7 cm for 5 cm
    noise); 5 cm also absorbs the occasional centroid-plus-offset measurement.
    Among (q, std) in {0.1, 1, 10} x {0.02, 0.05, 0.1} the pair (1, 0.05) gave
    the lowest worst-track velocity RMSE on a Sim II-like run with 0 and 3 cm
    range noise (all pairs were below 0.05 m/s)."""
    min_cluster_points: int = 3
    """Clusters with fewer points are ignored: isolated returns (clutter, or rim
    returns not merged into their sphere) would otherwise start tracks. An
    entering obstacle gives a few to a hundred points in its first scan, so
    detection is delayed by at most one scan."""
    center_estimator: str = "fit"
    """Bounding-sphere centre: "fit" (least-squares sphere fit, centroid when
    the fit is ill-conditioned) or "centroid" (biased toward the sensor by 0.7
    to 0.9 radii, see tubeavoid.perception.bounding)."""
    sphere_fit_min_points: int = 10
    """Fewest points for a sphere fit: a fit has 4 unknowns, and fewer points
    come only from slivers at the range edge or behind an occluder."""
    sphere_fit_max_center_std_m: float = 0.05
    """Largest accepted standard error of the fitted centre, m (from the fit
    residuals): rejects small, flat caps whose depth is poorly observed."""
    sphere_fit_max_rms_m: float = 0.05
    """Largest accepted RMS fit residual, m: rejects non-spherical clusters."""
    sphere_fit_max_radius_m: float = 10.0
    """Largest accepted fitted radius, m."""
    initial_velocity_std_mps: float = 5.0
    """Prior velocity standard deviation per axis at track start, m/s: a
    diffuse prior, above the few m/s of the paper's obstacles."""
    initial_accel_std_mps2: float = 5.0
    """Prior acceleration standard deviation per axis at track start, m/s^2
    (the paper's obstacles accelerate at about 1 m/s^2)."""
    association_gate_m: float = 2.0
    """Largest centre displacement between scans accepted by the nearest-centre
    association of eq. (15), m: a 5 m/s obstacle moves 0.25 m per scan, and a
    transient track's centre can jump by up to 0.9 radii when its estimator
    switches from centroid to sphere fit."""
    trajectory_samples: int = 6
    """Samples of a converged track's predicted path between scans, eq. (2):
    5 intervals, 0.05 m apart for a 5 m/s obstacle, far below d_ct."""
    max_coast_s: float = 1.0
    """Longest time a converged track is kept on prediction alone, s: while
    its cluster is missing but its predicted sphere is inside the field of
    regard (occlusion by another obstacle; needs the sensor position and
    range, see TrackManager), or while its cluster is too small for a sphere
    fit. 0 restores the paper's immediate removal."""
    stale_scan_hold_s: float = 0.0
    """With no scan delivered for this long, the Avoider holds position (its
    setpoint is the vehicle's position: the position loop brakes) instead of
    flying on old tracks, s; 0: never (the paper's pipeline). ``tube-safe``
    sets it from ``TubeSafeParams.stale_scan_hold_s``."""
    young_tracks_after_s: float | None = None
    """Filter age from which the Avoider also hands a track that is not yet
    usable (``convergence_time_s``) to guidance, marked young by its
    ``ObstacleEstimate.age_s``, s; None: usable tracks only (the paper's
    rule). The tracker itself is unchanged. ``tube-safe`` sets it from
    ``TubeSafeParams.track_usable_s``."""
    fragment_surface_tol_m: float = 0.03
    """Clusters whose points all lie within this distance (or 4 fit RMS) of
    another cluster's fitted sphere surface are merged into it: rim returns
    split off by grazing-incidence gaps wider than the cutoff, m."""

    def __post_init__(self) -> None:
        _check_ranges(self, {
            "cluster_cutoff_m": (0.0, MAX_TRACK_DISTANCE_M, False),
            "safety_margin_m": (0.0, MAX_TRACK_DISTANCE_M, True),
            "convergence_time_s": (0.0, MAX_TRACK_TIME_S, True),
            "process_noise_jerk": (0.0, MAX_KALMAN_STD, False),
            "measurement_noise_std_m": (0.0, MAX_KALMAN_STD, False),
            "min_cluster_points": (1, MAX_POINT_COUNT, True),
            "sphere_fit_min_points": (4, MAX_POINT_COUNT, True),
            "sphere_fit_max_center_std_m": (0.0, MAX_TRACK_DISTANCE_M, False),
            "sphere_fit_max_rms_m": (0.0, MAX_TRACK_DISTANCE_M, False),
            "sphere_fit_max_radius_m": (0.0, MAX_TRACK_DISTANCE_M, False),
            "initial_velocity_std_mps": (0.0, MAX_KALMAN_STD, False),
            "initial_accel_std_mps2": (0.0, MAX_KALMAN_STD, False),
            "association_gate_m": (0.0, MAX_TRACK_DISTANCE_M, False),
            "trajectory_samples": (2, MAX_TRAJECTORY_SAMPLES, True),
            "max_coast_s": (0.0, MAX_TRACK_TIME_S, True),
            "fragment_surface_tol_m": (0.0, MAX_TRACK_DISTANCE_M, True),
            "stale_scan_hold_s": (0.0, 10.0, True),
        })
        if self.young_tracks_after_s is not None:
            _check_ranges(self, {"young_tracks_after_s": (0.0, MAX_TRACK_TIME_S, True)})
        if self.center_estimator not in ("fit", "centroid"):
            raise ValueError(
                f"TrackingParams.center_estimator must be 'fit' or 'centroid', "
                f"got {self.center_estimator!r}"
            )


@dataclass(frozen=True)
class TubeParams:
    """Bounding-tube guidance design parameters (paper eq. 16 and Table 1)."""

    detect_step: float = 0.05
    """t_d, s: time step of the collision test, eq. (4)."""
    detect_horizon: float = 20.0
    """T_d, s: horizon of the collision test."""
    tube_step: float = 0.025
    """t_p, s: step of the sweep along the tube."""
    tube_half_length: float = 5.0
    """Delta t_b, s: half-length of the tube in time."""
    n_phi: int = 24
    """Candidates per circle, eq. (10): every 15 degrees (the paper gives no
    value). Around a circle of r_s = 3 to 5 m neighbours are 0.8 to 1.3 m
    apart, while along the tube the circles are only t_p |v_e| = 0.05 to
    0.12 m apart (2 to 5 m/s), so the tube as a whole is sampled far more
    densely than one circle. Against a 72-point reference on 60 random
    encounters the chosen point was on average 0.07 m (24) or 0.04 m (36)
    farther from the goal, within the vehicle's tracking error; 24 instead
    of 36 cuts the candidates (up to 3 x 402 x 24 = 29k) and the cost of a
    call by about a quarter."""
    v_avg: float | None = None
    """Average speed of eq. (13), m/s. None (the default): the vehicle's cruise
    speed ``ControllerParams.cruise_speed_mps``, the speed
    the saturated position loop flies toward a distant aiming point; the
    guidance registry binds it from the run's own ``AllParams`` (see
    :attr:`AllParams.guidance_speed_mps`), so a Python-built and a TOML-built
    run fly the same vehicle."""
    min_obstacle_speed: float = 0.1
    """Predicted obstacle speed below which its velocity gives no usable
    normal for eq. (10), m/s; the line of sight is used instead. 0.1 m/s is
    about the velocity noise of a converged track; such an obstacle moves
    under 1 m over the whole 10 s tube."""
    escape_margin: float = 1.0
    """When the UAV is already inside an r_s, the escape aiming point lies this
    far beyond the sphere surface along the outward radius, m."""

    def __post_init__(self) -> None:
        _check_ranges(self, {
            "detect_step": _POS, "detect_horizon": _POS, "tube_step": _POS,
            "tube_half_length": _NONNEG, "n_phi": (3, 100_000, True),
            "min_obstacle_speed": _NONNEG, "escape_margin": _NONNEG,
        })
        if self.v_avg is not None:
            _check_ranges(self, {"v_avg": _POS})
        _check_int(self, "n_phi")

    @property
    def speed_mps(self) -> float:
        """v_avg of eq. (13), m/s: the set value, else the default cruise speed."""
        return ControllerParams.cruise_speed_mps if self.v_avg is None else self.v_avg


@dataclass(frozen=True)
class ConeParams:
    """The paper's "previous algorithm" [24]: collision cone on the bounding
    sphere predicted at the eq. (4) collision time, held there
    (:mod:`tubeavoid.guidance.cone` gives the reading and its evidence)."""

    n_phi: int = 36
    """Candidates on the cone's tangent circle: every 10 degrees (one circle
    per obstacle, so density is cheap here)."""
    prune_horizon_s: float = 1.0
    """Short-term obstacle motion considered when pruning, s: a candidate is
    dropped if any obstacle's predicted sphere (eq. 2) covers it within this
    window after its sphere's time (t1; 0 for the instantaneous sphere)."""
    detect_step: float = 0.05
    """Time step of the collision test, s (same eq. 4 test as the tube)."""
    detect_horizon: float = 20.0
    """Horizon of the collision test, s."""
    escape_margin: float = 1.0
    """When the UAV is already inside an r_s, the escape aiming point lies this
    far beyond the sphere surface along the outward radius, m."""

    def __post_init__(self) -> None:
        _check_ranges(self, {
            "n_phi": (3, 100_000, True), "prune_horizon_s": _NONNEG,
            "detect_step": _POS, "detect_horizon": _POS, "escape_margin": _NONNEG,
        })
        _check_int(self, "n_phi")


@dataclass(frozen=True)
class SimParams:
    """Simulation loop rates and end conditions."""

    dt_s: float = 0.005
    """Integration and control step, s (paper Sec. V)."""
    sensor_every_ticks: int = 10
    """Control ticks per LiDAR scan: 10 x 0.005 s = 0.05 s (20 Hz)."""
    goal_tolerance_m: float = 0.5
    """The run ends with "goal_reached" within this distance of the goal, m."""

    def __post_init__(self) -> None:
        _check_ranges(self, {
            "dt_s": (0.0, 0.05, False), "sensor_every_ticks": (1, 10_000, True),
            "goal_tolerance_m": _POS,
        })
        _check_int(self, "sensor_every_ticks")

    @property
    def scan_period_s(self) -> float:
        """Time between LiDAR scans, s: ``sensor_every_ticks * dt_s`` (0.05 s, 20 Hz).

        The one place the scan period is derived; the loop, the Avoider and
        the tracker read it from here."""
        return self.sensor_every_ticks * self.dt_s


@dataclass(frozen=True)
class FaultParams:
    """Sensor faults applied by the simulation loop (range noise and point
    dropout are :class:`LidarParams` fields)."""

    scan_dropout_prob: float = 0.0
    """Probability that a whole scan is lost (nothing reaches tracking)."""
    latency_s: float = 0.0
    """Age of the scan when it reaches tracking, s; rounded to whole control
    ticks (0.005 s)."""
    clutter_points: int = 0
    """Spurious points added per scan, uniform in the field of regard."""

    def __post_init__(self) -> None:
        _check_ranges(self, {
            "scan_dropout_prob": (0.0, 1.0, True), "latency_s": (0.0, MAX_LATENCY_S, True),
            "clutter_points": (0, MAX_CLUTTER_POINTS, True),
        })


@dataclass(frozen=True)
class VOParams:
    """3-D velocity-obstacle sampler, a reactive peer of the tube
    (:mod:`tubeavoid.guidance.vo`).

    Values are fixed from the velocity-obstacle literature and from this
    vehicle's own parameters, before any evaluation (none is tuned on a
    campaign): the time horizon and the sampling follow issue 13's setup, the
    reachable set is Fiorini and Shiller's (1998) ``v_now + Dt A`` with the
    tilt-limited acceleration of :class:`ControllerParams`.
    """

    v_pref_mps: float | None = None
    """Preferred (and largest sampled) speed, m/s. None (the default): the
    vehicle's cruise speed ``ControllerParams.cruise_speed_mps``, at which the
    saturated position loop flies (a faster candidate could not be flown); the
    registry binds it from the run's ``AllParams``."""
    goal_gain_per_s: float = 1.2
    """Preferred speed near the goal, 1/s: ``min(v_pref, k |goal - p|)``, a
    linear slow-down over the last v_pref / k = 3 m (the first build's linear
    position-loop gain, fixed before any evaluation of the peers)."""
    lead_time_s: float = 1.0
    """L, s: a chosen velocity v becomes the aiming point p + v L. Issue 13's
    study used 1 s; with 2 s its ORCA run lost the slow-down solutions (a short
    aiming vector is what makes the position loop brake) and collided in Sim I."""
    time_horizon_s: float = 5.0
    """Horizon over which each candidate flies straight, s (issue 13's setup;
    ORCA's time horizon below is the same): 17 m at cruise speed, inside the
    20 m LiDAR range, so the check never relies on obstacles not yet seen."""
    time_step_s: float = 0.05
    """Time step of the sampled flights, s: t_d of eq. (4), the step of the
    threat screen; a 8 m/s closing speed moves 0.4 m per step, which misses
    the closest approach to a 2.5 m sphere by at most 0.4^2 / (8 x 2.5) = 8 mm."""
    n_directions: int = 1202
    """Directions sampled on a Fibonacci sphere (issue 13's 1,202): mean
    spacing sqrt(4 pi / 1202) = 5.9 degrees, 0.35 m at 3.4 m/s over 1 s."""
    speed_fractions: tuple[float, ...] = (0.25, 0.5, 0.75, 1.0)
    """Sampled speeds as fractions of ``v_pref_mps`` (0.85 m/s apart), in every
    direction; the preferred velocity itself and hover (zero) are added."""
    max_tilt_deg: float | None = None
    """Tilt limit, degrees. None (the default): ``ControllerParams.max_tilt_deg``
    (paper Sec. V), bound by the registry from the run's ``AllParams``: the
    reachable acceleration is a_max = g tan(tilt) = 3.57 m/s^2 in every
    direction (below the 4 m/s^2 vertical limit, so the ball is conservative
    vertically)."""
    reaction_time_s: float = 1.0
    """Dt of the reachable set ``|v - v_now| <= a_max Dt``, s: the lead time L,
    over which the aiming point asks the vehicle to take up v (3.57 m/s of
    velocity change: a 63-degree turn at cruise, or a stop)."""
    detect_step: float = 0.05
    """t_d of the shared eq. (4) threat screen, s (as ``TubeParams``)."""
    detect_horizon: float = 20.0
    """T_d of the shared eq. (4) threat screen, s (as ``TubeParams``)."""

    def __post_init__(self) -> None:
        _check_ranges(self, {
            "goal_gain_per_s": _POS, "lead_time_s": _POS,
            "time_horizon_s": _POS, "time_step_s": _POS,
            "speed_fractions": (0.0, 1.0, False),
            "reaction_time_s": _POS, "detect_step": _POS, "detect_horizon": _POS,
        })
        if self.v_pref_mps is not None:
            _check_ranges(self, {"v_pref_mps": _POS})
        if self.max_tilt_deg is not None:
            _check_ranges(self, {"max_tilt_deg": (0.0, 60.0, False)})
        if (isinstance(self.n_directions, bool) or not isinstance(self.n_directions, int)
                or self.n_directions < 12):
            raise ValueError(
                f"VOParams.n_directions must be an integer >= 12, got {self.n_directions!r}"
            )
        if not isinstance(self.speed_fractions, tuple) or not self.speed_fractions:
            raise ValueError(
                f"VOParams.speed_fractions must be a non-empty tuple, got {self.speed_fractions!r}"
            )

    def resolved(self, control: ControllerParams | None = None) -> VOParams:
        """A copy with the values that follow the vehicle filled in from
        ``control`` (default: the default controller)."""
        c = ControllerParams() if control is None else control
        return dataclasses.replace(
            self,
            v_pref_mps=c.cruise_speed_mps if self.v_pref_mps is None else self.v_pref_mps,
            max_tilt_deg=c.max_tilt_deg if self.max_tilt_deg is None else self.max_tilt_deg,
        )


@dataclass(frozen=True)
class ORCAParams:
    """ORCA-3D, a reactive peer of the tube (:mod:`tubeavoid.guidance.orca`).

    Values follow RVO2-3D (van den Berg et al.; the library's agent model and
    linear programs) with issue 13's setup, fixed before any evaluation.
    """

    v_pref_mps: float | None = None
    """Preferred speed and ORCA's maximum speed (the LP's speed sphere), m/s.
    None (the default): the cruise speed ``ControllerParams.cruise_speed_mps``,
    bound by the registry from the run's ``AllParams``."""
    goal_gain_per_s: float = 1.2
    """Preferred speed near the goal, 1/s, as ``VOParams.goal_gain_per_s``."""
    lead_time_s: float = 1.0
    """L, s: the ORCA velocity v becomes the aiming point p + v L; issue 13:
    with 2 s ORCA lost its slow-down solutions and collided in Sim I."""
    time_horizon_s: float = 5.0
    """tau, s: ORCA's time horizon (issue 13's setup; RVO2-3D's example uses
    10 s for slow crowds): velocities that collide within tau are excluded."""
    time_step_s: float = 0.05
    """Time step of RVO2's collision branch (vehicle already inside an r_s:
    leave within one step), s: the decision period, 20 Hz scans, the role of
    RVO2's simulation step."""
    responsibility: float = 1.0
    """Share of the avoidance the vehicle takes, in (0, 1]: 1 for non-cooperative
    obstacles (they take none); 0.5 reproduces RVO2's reciprocal default."""
    detect_step: float = 0.05
    """t_d of the shared eq. (4) threat screen, s (as ``TubeParams``)."""
    detect_horizon: float = 20.0
    """T_d of the shared eq. (4) threat screen, s (as ``TubeParams``)."""

    def __post_init__(self) -> None:
        _check_ranges(self, {
            "goal_gain_per_s": _POS, "lead_time_s": _POS,
            "time_horizon_s": _POS, "time_step_s": _POS, "responsibility": (0.0, 1.0, False),
            "detect_step": _POS, "detect_horizon": _POS,
        })
        if self.v_pref_mps is not None:
            _check_ranges(self, {"v_pref_mps": _POS})

    def resolved(self, control: ControllerParams | None = None) -> ORCAParams:
        """A copy with ``v_pref_mps`` filled in from ``control`` (default: the
        default controller) when it follows the vehicle."""
        c = ControllerParams() if control is None else control
        v = c.cruise_speed_mps if self.v_pref_mps is None else self.v_pref_mps
        return dataclasses.replace(self, v_pref_mps=v)


@dataclass(frozen=True)
class TubeSafeParams:
    """``tube-safe``: the bounding tube with its measured weaknesses fixed
    (:mod:`tubeavoid.guidance.tube_safe`). Every change has a switch (0,
    False, None or ranking "goal" turns it off) for the ablation; with all off
    the law is the paper's tube plus the pipeline defaults."""

    clearance_slack_m: float = 0.1
    """Largest slack added to every r_s for building the tube and checking the
    flights, m (0: off). Issue 14 measured a guidance-only 0.3 m slack cutting
    margin violations from 35/40 to 6/40 encounters, and 0.5 m forcing escapes
    where enlarged spheres overlapped; here the slack is also capped by the
    current clearance (``slack_fraction``), which removes that failure. With
    the faster setting (``pass_horizon_s`` 5, ranking "path", ``tube_step_s``
    0.05), the development encounters (seed 11, 0-199) gave, for slack 0 / 0.1
    / 0.15 / 0.2 / 0.3 / 0.4 m, runs below the 2 m margin 17 / 8 / 5 / 1 / 2 /
    2 of 183 collision courses and median time overhead 0.60 / 0.64 / 0.68 /
    0.68 / 0.73 / 0.76 s (vo 0.65 s). 0.1 m by default since the early tracks
    (``track_usable_s``; 0.4 m before): docs/SAFETY.md."""
    slack_fraction: float = 1.0
    """The slack of obstacle j is at most this fraction of the vehicle's
    clearance c_j from its r_s now, less 1 cm, so the vehicle is never inside
    an inflated sphere; at 1, a vehicle already within the slack may only fly
    paths that come no closer than it is."""
    goal_path_threats: bool = True
    """An obstacle is a threat also while the straight cruise flight to the goal
    would enter its r_s (eq. 4 along that flight), not only along the current
    velocity: avoidance is not released into a turn that cuts into r_s."""
    lead_time_s: float = 0.0
    """tau, s (0: off, the default): the straight flight check starts where the
    vehicle will be after carrying on at its current velocity for tau. Off by
    default since the turn check (``turn_check``) flies the turn itself: on the
    development encounters (seed 11, 200) with the turn check, tau = 0.3 s left
    4.0 % of the runs below the 2 m margin and tau = 0 left 1.0 %, for 0.10 s
    more median time overhead (0.86 and 0.96 s)."""
    min_lookahead_s: float = 1.5
    """Least distance of a checked flight and of the aiming point, in seconds of
    cruise, s (0: off): 5.4 m at 3.6 m/s, beyond the 2.5 m from which the
    square-root position loop brakes, so the vehicle keeps cruise speed."""
    pass_horizon_s: float = 5.0
    """Least duration of every checked flight, in seconds of cruise, s (0: off):
    a candidate nearer than ``v_avg * pass_horizon_s`` (but no farther than the
    goal, where the vehicle stops) is moved out along its own direction to that
    distance, and that farther point is checked and flown to. A flight that
    ends before a threat has passed proves only that the vehicle is still clear
    when it arrives, left in the obstacle's way: ranked by flight length, the
    first such candidate is a point short of the obstacle's path, and the
    detour only starts later. Checked over the passage, the shortest flight
    that gets past is taken. 5 s is the peers' time horizon
    (``VOParams.time_horizon_s``): 18 m at cruise, inside the 20 m LiDAR range,
    so the check never relies on obstacles not yet seen. Development
    encounters (seed 11, 0-199), median time overhead: ranking "path" without
    the horizon 0.96 s (the tube's ranking: 0.96 s), with it 0.75 s (slack
    0.4 m, 2 of 183 collision courses below 2 m either way); the faster
    setting (this, ranking "path", slack 0.1 m, ``tube_step_s`` 0.04) 0.64 s,
    0.84 s without the horizon; vo 0.65 s. The ranking "goal" with it: 0.95 s.
    On by default since the early tracks (``track_usable_s``): without them,
    the faster setting collided in 3 eight-obstacle encounters of the 1000
    evaluation encounters (seed 2026), with them in none (docs/SAFETY.md)."""
    tube_step_s: float | None = 0.04
    """Step of the sweep along the tube, s; None: the tube's t_p
    (``TubeParams.tube_step``, 0.025 s; in a scenario file, write 0.025).
    The faster setting's 0.04 s (the default) keeps its decision at 3
    threats at 1.28-1.47 times a tube decision (ranking
    "path" and ``pass_horizon_s`` 5 check longer flights: at 0.025 s they
    cost 2.0-2.1 times). At 0.05 s the circles are 0.1-0.24 m apart along the
    tube (2-5 m/s), still four times denser than around a circle, for half
    the candidates (1.2-1.3 times a tube decision) and the same median time
    overhead on the development encounters (0.68 s); 0.1 s cost 0.06 s of it
    (0.74 s)."""
    ranking: str = "path"
    """Order in which candidates are checked: "goal" (eq. 11, distance to the
    goal, the tube's), "path" (length of the flight through the candidate,
    after any look-ahead or pass-horizon move, to the goal: the estimated
    arrival time times v_avg) or "heading" (angle between the candidate's and
    the goal's directions: the least deviation first, as velocity obstacles
    do). "path" and "heading" take short detours only with ``pass_horizon_s``.
    "path" by default (with ``pass_horizon_s``; "goal" before the early tracks).
    The tube's "goal" ranking takes the candidate nearest the goal, a wide
    detour around the swept tube (median path overhead 2.7 m on the
    development encounters' collision courses, against 1.3 m for vo); with
    the pass horizon, "path" 1.6 m. (The design log's doubled dips below the
    margin with "path" were measured without the turn check; with it, 2 of
    183 as with "goal".)"""
    turn_check: bool = True
    """Also fly each checked candidate as the vehicle turns onto it from its
    velocity now (``turn_delay_s``, then ``turn_accel_mps2``), and keep the
    smaller clearance: the straight check cuts the inside of the turn (the
    development encounters' dips below 2 m came as the vehicle turned towards
    its aiming point; issue 14's tilt-limited point mass fixed Sim I at 14
    times the CPU). Only the candidates that reach the exact check are flown."""
    turn_accel_mps2: float | None = None
    """Acceleration of that turn, m/s^2; None: g tan(``max_tilt_deg``) of the
    controller (3.57 at 20 degrees), the tilt-limited horizontal acceleration."""
    turn_delay_s: float = 0.1
    """Time before the turn starts, s: the tilt build-up of the attitude loop
    (natural frequency 20 rad/s, ``ControllerParams``)."""
    full_speed_escape: bool = True
    """Inside an r_s, leave along the sampled direction that keeps the most
    clearance at cruise speed, aiming ``escape_lead_s`` of cruise ahead, instead
    of the tube's point 1 m beyond the surface (a crawl, issue 14)."""
    escape_lead_s: float = 1.5
    """Distance of the escape aiming point in seconds of cruise, s: beyond the
    2.5 m from which the square-root position loop starts braking."""
    escape_directions: int = 256
    """Exit directions sampled on a Fibonacci sphere (about 13 degrees apart)."""
    escape_horizon_s: float = 2.0
    """Horizon of each sampled exit flight, s: 7 m at cruise, out of any r_s."""
    escape_settle_s: float = 0.5
    """Exit flights are scored from this time on, s: before it the vehicle is
    still turning and no direction can do better."""
    occlusion_coast_s: float = 2.0
    """How long a converged, occluded track is flown on its prediction, s (the
    tracker's ``max_coast_s`` for this law; 0: the pipeline's 1 s). Issue 14: a
    near obstacle hid another for 1.4 s and its track was dropped."""
    stale_scan_hold_s: float = 0.3
    """With no scan for this long, hold position (brake) instead of flying on
    old tracks, s (0: off; after PX4's collision prevention, which brakes on
    stale range data): six lost scans at 20 Hz."""
    track_usable_s: float = 0.5
    """Filter age from which this law also gets tracks that are not yet
    usable (the tracker's ``convergence_time_s``, the paper's 1 s), as young
    estimates, s (0: off, usable tracks only; ``TrackingParams.
    young_tracks_after_s`` for this law's pipeline; the tracker is
    unchanged). An obstacle that a nearer one hides in pieces starts a new
    track at each reappearance, and each gap ends the track before it
    converges: the multi-obstacle collisions traced on the development
    encounters came that way, every law alike (docs/SAFETY.md). Ten scans
    (0.5 s) give the constant-acceleration filter a usable velocity; its
    still noisy course is trusted only over a short horizon
    (``young_threat_s``)."""
    young_track_s: float | None = None
    """A track is young until its filter is this old, s; None (the default):
    the tracker's ``TrackingParams.convergence_time_s`` (the paper's 1 s), so
    that the young estimates are exactly those that ``track_usable_s`` adds
    (filled in by :meth:`resolved` from the run's tracking parameters)."""
    young_threat_s: float = 1.5
    """A young track is a threat (eq. 4) only while its predicted contact is
    at most this far ahead, s (0: off, as far as the detection horizon). Its
    velocity, and more so its acceleration, are not yet converged: predicted
    farther out, they put obstacles that pass clear on a collision course
    (without this limit, 7 of the development set's 40 clear encounters,
    seed 11, 0-399, were avoided, against 3 with it and for every other
    law; median time overhead 0.54 s against 0.61 s). A young track
    stays in every flight check, so no candidate flies into its predicted
    path."""

    def __post_init__(self) -> None:
        _check_ranges(self, {
            "clearance_slack_m": (0.0, 5.0, True), "slack_fraction": (0.0, 1.0, False),
            "lead_time_s": (0.0, 2.0, True), "escape_lead_s": _POS,
            "min_lookahead_s": (0.0, 10.0, True), "pass_horizon_s": (0.0, 20.0, True),
            "escape_horizon_s": _POS, "escape_settle_s": _NONNEG,
            "occlusion_coast_s": (0.0, 10.0, True), "stale_scan_hold_s": (0.0, 10.0, True),
            "turn_delay_s": (0.0, 2.0, True),
            "young_threat_s": (0.0, 20.0, True),
            "track_usable_s": (0.0, 10.0, True),
        })
        if self.turn_accel_mps2 is not None:
            _check_ranges(self, {"turn_accel_mps2": (0.0, 100.0, False)})
        if self.tube_step_s is not None:
            _check_ranges(self, {"tube_step_s": (0.0, 10.0, False)})
        if self.young_track_s is not None:
            _check_ranges(self, {"young_track_s": (0.0, 10.0, True)})
        _check_int(self, "escape_directions")
        if self.escape_directions < 6:
            raise ValueError("TubeSafeParams.escape_directions must be >= 6")
        if self.escape_settle_s >= self.escape_horizon_s:
            raise ValueError("TubeSafeParams.escape_settle_s must be below escape_horizon_s")
        if self.ranking not in ("goal", "path", "heading"):
            raise ValueError("TubeSafeParams.ranking must be 'goal', 'path' or 'heading'")
        for name in ("full_speed_escape", "goal_path_threats", "turn_check"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"TubeSafeParams.{name} must be true or false")

    @property
    def turn_accel(self) -> float:
        """The turn's acceleration, m/s^2: ``turn_accel_mps2``, or g tan(20 deg)
        of the default controller when None (see :meth:`resolved`)."""
        if self.turn_accel_mps2 is not None:  # resolved: no copy on the decision path
            return self.turn_accel_mps2
        return self.resolved().turn_accel_mps2

    @property
    def young_age_s(self) -> float:
        """Filter age below which a track is young, s: ``young_track_s``, or the
        default tracker's convergence period when None (see :meth:`resolved`)."""
        if self.young_track_s is not None:  # resolved: no copy on the decision path
            return self.young_track_s
        return TrackingParams().convergence_time_s

    def resolved(
        self, control: ControllerParams | None = None, tracking: TrackingParams | None = None
    ) -> TubeSafeParams:
        """A copy with ``turn_accel_mps2`` filled in from ``control``'s tilt
        limit (default: the default controller) when it follows the vehicle,
        and ``young_track_s`` from ``tracking``'s convergence period (default:
        the default tracker) when it follows the tracker."""
        c = ControllerParams() if control is None else control
        a = self.turn_accel_mps2
        if a is None:
            a = GRAVITY_MPS2 * math.tan(math.radians(c.max_tilt_deg))
        young = self.young_track_s
        if young is None:
            young = (TrackingParams() if tracking is None else tracking).convergence_time_s
        return dataclasses.replace(self, turn_accel_mps2=a, young_track_s=young)


@dataclass(frozen=True)
class AllParams:
    """All parameter groups of one run."""

    vehicle: VehicleParams = field(default_factory=VehicleParams)
    control: ControllerParams = field(default_factory=ControllerParams)
    sensor: LidarParams = field(default_factory=LidarParams)
    tracking: TrackingParams = field(default_factory=TrackingParams)
    guidance: TubeParams = field(default_factory=TubeParams)
    cone: ConeParams = field(default_factory=ConeParams)
    sim: SimParams = field(default_factory=SimParams)
    faults: FaultParams = field(default_factory=FaultParams)
    vo: VOParams = field(default_factory=VOParams)
    orca: ORCAParams = field(default_factory=ORCAParams)
    tube_safe: TubeSafeParams = field(default_factory=TubeSafeParams)
    # Defined below this class: looked up when an AllParams is made.
    ground: GroundSegmentationParams = field(
        default_factory=lambda: GroundSegmentationParams()
    )
    structure: StructureParams = field(default_factory=lambda: StructureParams())

    def __post_init__(self) -> None:
        # The loop owns the rates: the scan period is sensor_every_ticks control
        # ticks, so the sensor's nominal rate must agree with it.
        period = self.sim.scan_period_s
        if abs(self.sensor.rate_hz * period - 1.0) > 1e-6:
            raise ValueError(
                f"sensor.rate_hz = {self.sensor.rate_hz} disagrees with the loop's scan period "
                f"sim.dt_s * sim.sensor_every_ticks = {period:g} s "
                f"({1.0 / period:g} Hz); change sim.sensor_every_ticks with it"
            )

    @property
    def guidance_speed_mps(self) -> float:
        """v_avg of eq. (13), m/s: ``guidance.v_avg`` if set, else this run's
        ``control.cruise_speed_mps`` (one source for the vehicle's speed)."""
        v = self.guidance.v_avg
        return self.control.cruise_speed_mps if v is None else v

    @property
    def floor_margin_m(self) -> float:
        """Floor constraint height above the fitted ground, m:
        ``ground.floor_margin_m`` if set, else ``tracking.safety_margin_m``."""
        m = self.ground.floor_margin_m
        return self.tracking.safety_margin_m if m is None else m


@dataclass(frozen=True)
class GroundSegmentationParams:
    """Ground segmentation of one scan (:func:`tubeavoid.perception.segment_ground`).

    A plane is fitted to the points alone: RANSAC hypotheses (point triplets
    whose normal is within ``max_tilt_deg`` of the vertical, plus horizontal
    planes at the densest and the lowest dense height-histogram bins) scored
    on a random subsample, refined by total least squares, then every point
    at most ``max_height_m`` above the plane is ground. The ground is the
    support of the scene: a plane with many points below it (the top of a
    sphere, a roof seen from above) is not the ground.
    """

    max_height_m: float = 0.08
    """A point at most this far above the fitted plane is ground, m (every
    point below it too); with the sensor position known, also the
    along-ray test of ``max_range_residual_m``. Range noise is along the ray,
    so a ground point's height error is sigma |sin el| <= sigma: 0.08 m is 4
    sigma of 0.02 m noise. Obstacles standing on the ground lose the points
    of their lowest few centimetres; the lowest cap of a sphere resting on the
    ground faces away from a sensor above it. Measured on 48 scans (ground
    3/5/10 m below, flat or 3 degrees, noise 0 or 0.02 m, a resting sphere,
    a pole 4-14 m tall at 4-14 m, a free sphere): at most 0.32 % of the
    non-ground points taken as ground, at most 0.69 % of a pole, none of a
    sphere, at most 7 ground points of about 85,000 left out."""
    max_range_residual_m: float = 0.08
    """With the sensor position known, a point above the plane is ground only
    if it lies at most this far before the plane along its own ray, m (and at
    most ``max_height_m`` above it). Range noise is along the ray, so this
    is the natural test: 4 sigma of 0.02 m noise at every elevation, while a
    point h above the ground seen at depression e lies h / sin(e) before the
    plane: seen at 15 degrees, an obstacle standing on the ground loses only
    its lowest 0.021 m instead of 0.08 m."""
    fit_band_m: float = 0.25
    """Half-width of the inlier band while hypotheses are scored and the
    plane is refined, m: wider than ``max_height_m`` so that a hypothesis from
    three noisy points (tilt error up to about 0.8 degrees at 17 m) still
    collects the far ground."""
    max_tilt_deg: float = 12.0
    """Largest angle between the plane's normal and the vertical, degrees:
    slopes of a few degrees pass with a margin, walls (90) never."""
    min_points: int = 50
    """Fewer points in the final band (within ``max_height_m`` of the plane):
    no ground. Clutter planes of a few points are not the ground; the ground
    3-10 m below returns tens of thousands."""
    max_below_fraction: float = 0.05
    """A plane with more points farther than ``max_height_m`` below it than
    this fraction of its inliers is not the ground (a sphere's top, a roof
    seen from above): nothing lies below the ground but range-noise tails and
    clutter. 5 %: 1000 clutter points per scan put about 400 below a ground
    3 m down, 0.5 % of its 86,000 returns. Counted beyond ``max_height_m``
    (not ``fit_band_m``): the top cap of a sphere 1-4 m below the sensor fills
    the lower field with points that mostly lie within the 0.25 m band of a
    plane fitted into the cap; it was taken as ground in 7 of 300 such scans
    (up to 56,000 of its points lost), and in none since."""
    ransac_hypotheses: int = 64
    """Triplets drawn. With 70 % of the points on the ground, a triplet is all
    ground with probability 0.34: the chance that none of 64 is, 3e-12; the
    histogram hypotheses cover a scan where the ground is a minority."""
    sample_points: int = 1024
    """Random subsample on which hypotheses are scored (with replacement);
    the score's relative error is about 1 / sqrt(inliers)."""
    refine_points: int = 8192
    """Random subsample on which the plane is refined by total least squares;
    its normal error is well under 0.01 degree at 0.02 m noise."""
    refine_iterations: int = 3
    """Total-least-squares passes in the ``fit_band_m`` band before the final
    pass in the ``max_height_m`` band."""
    seed: int = 0
    """Seed of the sampler's own numpy Generator (no global random state):
    the same points give the same segmentation."""
    enabled: bool = True
    """Segment the ground in the onboard pipeline (:class:`tubeavoid.avoider.Avoider`).
    On a scan without ground returns no plane is accepted and nothing changes,
    so the default costs only the fit; false skips it (and the floor)."""
    floor_margin_m: float | None = None
    """Floor constraint of guidance, m: no setpoint, hence no straight path to
    one, lower than this above the fitted ground (NED: height ``n . p + d``
    below it is forbidden). None: ``TrackingParams.safety_margin_m`` (2 m),
    the clearance every obstacle sphere gets."""

    def __post_init__(self) -> None:
        _check_int(self, "min_points", "ransac_hypotheses", "sample_points",
                   "refine_points", "refine_iterations", "seed")
        if not isinstance(self.enabled, bool):
            raise ValueError("GroundSegmentationParams.enabled must be true or false")
        if self.floor_margin_m is not None:
            _check_ranges(self, {"floor_margin_m": (0.0, 100.0, True)})
        _check_ranges(self, {
            "max_height_m": _POS, "max_range_residual_m": _POS, "fit_band_m": _POS,
            "max_tilt_deg": (0.0, 45.0, False),
            "min_points": (3, 1e12, True), "max_below_fraction": (0.0, 1.0, True),
            "ransac_hypotheses": (1, 1e6, True), "sample_points": (3, 1e9, True),
            "refine_points": (3, 1e9, True), "refine_iterations": (0, 100, True),
            "seed": (0, 2**63 - 1, True),
        })
        if self.fit_band_m < self.max_height_m:
            raise ValueError(
                "GroundSegmentationParams.fit_band_m must be >= max_height_m, "
                f"got {self.fit_band_m!r} < {self.max_height_m!r}"
            )


@dataclass(frozen=True)
class StructureParams:
    """Large static structure (poles, walls, buildings) in the onboard pipeline.

    A cluster is structure when no sphere fits it (its bounding sphere is not
    a ``"fit"``: a sphere obstacle's cap fits one), its points reach more
    than ``max_part_radius_m`` from its centre, and it either stands on the
    ground fitted on the same scan (its lowest point within
    ``ground_contact_m`` of the plane) or is thin (the smallest principal
    standard deviation of its points at most ``thin_std_m``: a wall, a
    pole). A structure cluster is cut into parts of bounded radius
    (:func:`tubeavoid.perception.split.split_cluster`), each bounded by a
    sphere (centroid, farthest point plus the safety margin) that guidance
    sees as an obstacle at rest, so that every law handles poles and walls
    without a new guidance law. The merged cloud of two spheres flying close
    together (no fit, large, but neither thin nor on the ground) stays a
    sphere cluster for the tracker, which splits it by the tracks' predictions.
    """

    enabled: bool = True
    """Split structure clusters into static parts (false: every cluster is
    tracked as a sphere, as in the paper)."""
    max_part_radius_m: float = 1.5
    """Largest distance from a part's centroid to its points, m, and the
    extent above which a cluster without a sphere fit is structure. With the
    2 m margin a part's keep-out sphere is at most 3.5 m: a 12 m pole becomes
    a column of such spheres instead of one sphere of 8 m. A sphere obstacle
    (the campaign's: radius up to 3 m) is split only when its cap fits no
    sphere and it also stands on the ground or is thin."""
    ground_contact_m: float = 0.5
    """A cluster whose lowest point is at most this far above the scan's
    fitted ground stands on it, m: a pole, a wall or a building (a sphere
    resting on the ground fits a sphere and is not split). The ground
    segmentation keeps the lowest 0.02-0.08 m of what stands on it."""
    thin_std_m: float = 0.15
    """A cluster whose smallest principal standard deviation is at most this
    is thin, m: a wall seen from one side (range noise, 0.02 m) or a pole
    (the visible half of a 0.3 m trunk: about 0.1 m). Two merged sphere caps
    are a metre or more thick."""
    track_motion: bool = True
    """Register each structure cluster onto the structure of the scan
    ``motion_lag_s`` earlier and give its parts the measured velocity when it
    moves (:class:`tubeavoid.tracking.structure.StructureMotion`); false:
    every structure part is at rest, whatever it does."""
    motion_lag_s: float = 0.5
    """Time between the two registered scans, s (at most 2: the scans of 1.5
    lags are kept, every return of each): a structure moving at
    ``motion_min_speed_mps`` shifts 0.5 m in it, while a longer lag delays
    the first velocity."""
    motion_voxel_m: float = 0.3
    """Voxel edge of the registration's point sets, m: bounds its cost on a
    lorry of tens of thousands of returns (a few hundred voxels)."""
    motion_min_speed_mps: float = 1.0
    """Registered speed from which a structure cluster moves, m/s; below it
    the cluster is at rest. Static structure of the urban scans registers
    far below this (docs/SCENES.md), and the campaign's obstacles move at
    1-6 m/s."""
    motion_max_speed_mps: float = 10.0
    """Fastest structure the registration pairs points for, m/s: pairs may be
    this speed times the lag (plus two voxels) apart."""
    motion_trim: float = 1.0
    """Fraction of the closest point pairs each registration step uses (1:
    all pairs within reach). Trimming drops surface that came into view
    since the earlier scan, but it also drops a lorry's front face, the only
    face that shows its motion along its length when its side is in view
    (measured: a 10 m lorry at 4 m/s registered at rest with 0.7); false
    motion of static structure is left to the free-space test."""
    motion_free_fraction: float = 0.02
    """A structure cluster is registered (and may move) only when at least
    this fraction of its points (of those with an earlier return in their
    direction) stand where the scan ``motion_lag_s`` earlier saw through: a
    lorry's front and the strip of side it drove into. Structure at rest
    stands where the earlier rays ended on it; registration alone also
    "moves" a wall whose visible end shifts at the range limit or behind an
    occluder (docs/SCENES.md has the measured fractions)."""
    motion_min_free_points: int = 10
    """Fewest points in the earlier free space for a cluster to be
    registered (with ``motion_free_fraction``): a few points at the edge of a
    static wall's top or a pole's silhouette can land there."""
    motion_free_tolerance_m: float = 0.5
    """Range beyond a point from which an earlier ray passed through it, m:
    above the range change of a half-bin offset at 60 degrees incidence
    (0.3 m at 20 m) and the range noise."""

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            raise ValueError("StructureParams.enabled must be true or false")
        if not isinstance(self.track_motion, bool):
            raise ValueError("StructureParams.track_motion must be true or false")
        _check_int(self, "motion_min_free_points")
        if not 1 <= self.motion_min_free_points <= 4000:
            # The free-space test looks at 4000 points of a cluster at most.
            raise ValueError("StructureParams.motion_min_free_points must be in [1, 4000], got "
                             f"{self.motion_min_free_points!r}")
        _check_ranges(self, {"max_part_radius_m": (0.05, 100.0, False),
                             "ground_contact_m": (0.0, 100.0, True),
                             "thin_std_m": (0.0, 100.0, True),
                             "motion_lag_s": (0.0, 2.0, False),
                             "motion_voxel_m": (0.01, 10.0, True),
                             "motion_min_speed_mps": (0.0, 100.0, False),
                             "motion_max_speed_mps": (0.0, 100.0, False),
                             "motion_trim": (0.0, 1.0, False),
                             "motion_free_fraction": (0.0, 1.0, True),
                             "motion_free_tolerance_m": (0.0, 100.0, True)})
        if not self.motion_min_speed_mps < self.motion_max_speed_mps:
            raise ValueError("StructureParams.motion_min_speed_mps must be below "
                             f"motion_max_speed_mps, got {self.motion_min_speed_mps!r} and "
                             f"{self.motion_max_speed_mps!r}")
