"""What shapes a campaign: the generator's ranges, the sensor faults, the campaign itself.

Every encounter of a campaign flies the default parameters (:mod:`tubeavoid.params`)
with the campaign's faults set: :attr:`CampaignConfig.params`. Safety margin,
body radius, sensor range and cruise speed are read from there, never copied.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from tubeavoid.campaign.kinematics import straight_arrival_time
from tubeavoid.guidance.registry import ALGORITHMS
from tubeavoid.params import AllParams, ControllerParams

CLASSES = ("head_on", "crossing", "overtaking", "vertical", "multi_threat", "maneuvering")
"""The default encounter classes, in report order (the first four are single-obstacle
classes): a campaign draws from these unless asked otherwise."""
EXTRA_CLASSES = ("urban",)
"""Classes drawn only when asked for (``GeneratorConfig.classes``): ``urban``, poles,
walls and buildings standing on the ground around the path, plus moving spheres. Kept
out of the default mix so that the encounters of every existing seed stay the same."""
ALL_CLASSES = CLASSES + EXTRA_CLASSES
"""Every encounter class, in report order."""
REFERENCE = "straight"
"""Algorithm name of the obstacle-free straight-flight reference rows."""


class CampaignError(Exception):
    """A campaign folder or argument problem (the message is one line)."""


MAX_ENCOUNTERS = 100_000
"""Largest campaign, encounters: all are generated and held in memory at the start (a few kB
each) and the campaign folder holds one scenario file per encounter."""

LIMITS: dict[str, tuple[float, str]] = {
    "goal_distance_m": (1000.0, "an encounter is local to the 20 m sensor, and the design "
                        "checks sample the straight flight every 0.05 s for each draw"),
    "duration_s": (600.0, "ten minutes of flight: the farthest goal (1 km at 3.4 m/s, about "
                   "300 s) with a detour; a run's logs grow with it"),
    "speed_mps": (50.0, "above any obstacle a 20 m sensor could warn of in time"),
    "radius_m": (50.0, "spheres this large no longer pass a 20 m sensor as obstacles"),
    "n_obstacles": (50, "each draw is checked against every earlier obstacle of the encounter"),
    "ground_z_m": (100.0, "a ground beyond the 20 m sensor is never seen"),
    "urban_ground_z_m": (100.0, "a ground beyond the 20 m sensor is never seen"),
    "urban_poles": (20, "each draw is checked against every earlier primitive of the encounter"),
    "urban_walls": (20, "each draw is checked against every earlier primitive of the encounter"),
    "urban_boxes": (20, "each draw is checked against every earlier primitive of the encounter"),
    "urban_spheres": (50, "each draw is checked against every earlier obstacle of the encounter"),
}
"""Generator field -> (largest value, reason): a campaign asks for nothing absurd."""


def _range(value: Any, name: str, low: float = 0.0, integer: bool = False) -> tuple:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: must be a pair (low, high)") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo < low or hi < lo:
        raise ValueError(f"{name}: need {low} <= low <= high, got ({lo}, {hi})")
    _limit(name, hi)
    if integer:
        if lo != int(lo) or hi != int(hi):
            raise ValueError(f"{name}: must be integers, got ({lo}, {hi})")
        return (int(lo), int(hi))
    return (lo, hi)


def _limit(name: str, value: float) -> None:
    if name in LIMITS and value > LIMITS[name][0]:
        top, why = LIMITS[name]
        raise ValueError(f"{name}: at most {top:g} ({why}), got {value:g}")


def _fraction(value: float, name: str) -> float:
    value = float(value)
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"{name}: must be in [0, 1], got {value}")
    return value



@dataclass(frozen=True)
class GeneratorConfig:
    """Parameters of the encounter generator (SI units; ranges are (low, high)).

    Attributes
    ----------
    classes : tuple of str
        Classes drawn from, with equal probability (subset of :data:`ALL_CLASSES`;
        default :data:`CLASSES`).
    goal_distance_m : (float, float)
        Distance from the start (origin) to the goal along +x (north), m.
    duration_s : float
        Simulated time limit of each encounter, s: enough to reach the goal
        with a detour.
    speed_mps : (float, float)
        Obstacle speed at the planned crossing, m/s.
    radius_m : (float, float)
        Obstacle radius, m.
    crossing_time_s : (float, float)
        Time of the planned crossing of the straight path, s.
    n_obstacles : (int, int)
        Number of obstacles of a ``multi_threat`` encounter.
    accel_max_mps2 : float
        Largest constant obstacle acceleration, m/s^2 (uniform magnitude,
        uniform direction).
    n_maneuvers : (int, int)
        Number of acceleration changes of a maneuvering obstacle.
    maneuver_accel_max_mps2 : float
        Largest acceleration after a change, m/s^2.
    maneuvering_fraction : float
        Probability that an obstacle of a class other than ``maneuvering``
        maneuvers too (a fault/robustness option).
    clear_fraction : float
        Fraction of deliberately clear near-miss encounters.
    clear_separation_m : (float, float)
        Surface distance from the straight path of the obstacles of a clear
        encounter, m.
    hit_offset_fraction : float
        Largest centre offset from the straight-flight position at the
        crossing, as a fraction of the radius, for collision courses.
    min_warning_s : float
        Least time between entering the sensor range and the crossing, s.
    min_obstacle_gap_m : float
        Least surface-to-surface distance between two obstacles, m.
    straight_accel_mps2 : float
        Acceleration of the kinematic straight-flight model, m/s^2 (the
        20-degree tilt limit gives at most g tan 20 = 3.57 m/s^2).
    straight_lag_s : float
        Start delay of the kinematic model, s. With 3.57 m/s^2 and 0.12 s it
        follows the simulated obstacle-free flight within 0.02 m at cruise
        (0.03 m at worst, while accelerating).
    ground_z_m : (float, float) or None
        A flat ground this far below the start (NED z of ``[world]
        ground_z_m``), m, drawn per encounter from its own random stream, so
        the encounters of a seed are the same with and without it (only the
        ground is added). None: no ground (urban encounters still get one,
        from ``urban_ground_z_m``).
    urban_ground_z_m : (float, float)
        Ground depth of ``urban`` encounters when ``ground_z_m`` is None, m.
    urban_poles, urban_walls, urban_boxes : (int, int)
        Poles (cylinders), walls (thin boxes) and buildings (boxes) standing on
        the ground of an ``urban`` encounter.
    urban_spheres : (int, int)
        Moving spheres of an ``urban`` encounter (head-on, crossing or
        overtaking; the first on a collision course unless clear).
    urban_min_gap_m : float
        Least horizontal surface distance between two static primitives of an
        urban encounter, m: with gaps of twice the margin plus the body
        radius (4.8 m) the vehicle can pass between any two, and the free
        space around the convex footprints stays connected.
    """

    classes: tuple[str, ...] = CLASSES
    goal_distance_m: tuple[float, float] = (30.0, 40.0)
    duration_s: float = 25.0
    speed_mps: tuple[float, float] = (1.0, 6.0)
    radius_m: tuple[float, float] = (1.0, 3.0)
    crossing_time_s: tuple[float, float] = (3.0, 11.0)
    n_obstacles: tuple[int, int] = (2, 8)
    accel_max_mps2: float = 1.0
    n_maneuvers: tuple[int, int] = (1, 3)
    maneuver_accel_max_mps2: float = 2.0
    maneuvering_fraction: float = 0.0
    clear_fraction: float = 0.1
    clear_separation_m: tuple[float, float] = (2.5, 5.0)
    hit_offset_fraction: float = 0.5
    min_warning_s: float = 2.5
    min_obstacle_gap_m: float = 0.5
    straight_accel_mps2: float = 3.57
    straight_lag_s: float = 0.12
    ground_z_m: tuple[float, float] | None = None
    urban_ground_z_m: tuple[float, float] = (3.0, 8.0)
    urban_poles: tuple[int, int] = (2, 6)
    urban_walls: tuple[int, int] = (1, 3)
    urban_boxes: tuple[int, int] = (0, 2)
    urban_spheres: tuple[int, int] = (1, 3)
    urban_min_gap_m: float = 5.0

    def __post_init__(self) -> None:
        classes = tuple(self.classes)
        if not classes or any(c not in ALL_CLASSES for c in classes) or len(set(classes)) != len(
            classes
        ):
            raise ValueError(f"classes: must be distinct names among {', '.join(ALL_CLASSES)}")
        object.__setattr__(self, "classes", classes)
        if self.ground_z_m is not None:
            object.__setattr__(self, "ground_z_m", _range(self.ground_z_m, "ground_z_m", 1.0))
        object.__setattr__(self, "urban_ground_z_m",
                           _range(self.urban_ground_z_m, "urban_ground_z_m", 1.0))
        for name in ("urban_poles", "urban_walls", "urban_boxes"):
            object.__setattr__(self, name, _range(getattr(self, name), name, 0, integer=True))
        object.__setattr__(self, "urban_spheres",
                           _range(self.urban_spheres, "urban_spheres", 1, integer=True))
        for name, low in (
            ("goal_distance_m", 5.0),
            ("speed_mps", 0.0),
            ("radius_m", 0.05),
            ("crossing_time_s", 0.0),
            ("clear_separation_m", 0.0),
        ):
            object.__setattr__(self, name, _range(getattr(self, name), name, low))
        for name in ("n_obstacles", "n_maneuvers"):
            object.__setattr__(self, name, _range(getattr(self, name), name, 1, integer=True))
        for name in ("maneuvering_fraction", "clear_fraction", "hit_offset_fraction"):
            object.__setattr__(self, name, _fraction(getattr(self, name), name))
        for name in (
            "duration_s",
            "accel_max_mps2",
            "maneuver_accel_max_mps2",
            "min_warning_s",
            "min_obstacle_gap_m",
            "straight_accel_mps2",
            "straight_lag_s",
            "urban_min_gap_m",
        ):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f"{name}: must be a finite number >= 0, got {value}")
            object.__setattr__(self, name, value)
        _limit("duration_s", self.duration_s)
        if self.duration_s <= 0.0 or self.straight_accel_mps2 <= 0.0:
            raise ValueError("duration_s and straight_accel_mps2 must be positive")
        if self.speed_mps[1] <= 0.0:
            raise ValueError("speed_mps: the high end must be positive")
        # an obstacle outside the range at t = 0 cannot give more warning than t_c
        if self.crossing_time_s[1] <= self.min_warning_s:
            raise ValueError(
                f"crossing_time_s: the high end ({self.crossing_time_s[1]} s) must exceed "
                f"min_warning_s ({self.min_warning_s} s)"
            )
        latest = straight_arrival_time(
            self.goal_distance_m[1], ControllerParams().cruise_speed_mps,
            self.straight_accel_mps2, self.straight_lag_s,
        ) - 1.0
        if self.crossing_time_s[0] >= latest:
            raise ValueError(
                f"crossing_time_s: the low end ({self.crossing_time_s[0]} s) must come before "
                f"{latest:.1f} s, 1 s before the straight flight reaches the farthest goal"
            )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (tuples as lists). The ground and urban fields appear
        only when used (a ground asked for, the urban class drawn), so the
        manifest of a campaign without them is the same as before they
        existed and such a folder resumes."""
        items = dataclasses.asdict(self).items()
        out = {k: list(v) if isinstance(v, tuple) else v for k, v in items}
        if self.ground_z_m is None:
            del out["ground_z_m"]
        if "urban" not in self.classes:
            for k in [k for k in out if k.startswith("urban_")]:
                del out[k]
        return out


_FAULT_PARAM_FIELDS = {
    "range_noise_std_m": "LidarParams.range_noise_std_m",
    "point_dropout_prob": "LidarParams.dropout_prob",
    "scan_dropout_prob": "FaultParams.scan_dropout_prob",
    "latency_s": "FaultParams.latency_s",
    "clutter_points": "FaultParams.clutter_points",
}
"""FaultConfig field -> the parameter it sets (whose bounds apply)."""

FAULT_SCENARIO_KEYS = {
    "range_noise_std_m": "sensor.range_noise_std_m",
    "point_dropout_prob": "sensor.dropout_prob",
    "scan_dropout_prob": "faults.scan_dropout_prob",
    "latency_s": "faults.latency_s",
    "clutter_points": "faults.clutter_points",
}
"""FaultConfig field -> the scenario key it sets (one name for one thing:
reports and sweeps name the key a scenario file uses)."""


@dataclass(frozen=True)
class FaultConfig:
    """Sensor faults written into every encounter's scenario file.

    Attributes
    ----------
    range_noise_std_m : float
        ``[sensor] range_noise_std_m``: Gaussian range noise, m.
    point_dropout_prob : float
        ``[sensor] dropout_prob``: probability a returned point is lost.
    scan_dropout_prob : float
        ``[faults] scan_dropout_prob``: probability a whole scan is lost.
    latency_s : float
        ``[faults] latency_s``: scan age on delivery to tracking, s.
    clutter_points : int
        ``[faults] clutter_points``: spurious points per scan.
    """

    range_noise_std_m: float = 0.0
    point_dropout_prob: float = 0.0
    scan_dropout_prob: float = 0.0
    latency_s: float = 0.0
    clutter_points: int = 0

    def __post_init__(self) -> None:
        for name in ("range_noise_std_m", "latency_s"):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f"{name}: must be a finite number >= 0, got {value}")
            object.__setattr__(self, name, value)
        for name in ("point_dropout_prob", "scan_dropout_prob"):
            value = float(getattr(self, name))
            if not 0.0 <= value < 1.0:
                raise ValueError(f"{name}: must be in [0, 1), got {value}")
            object.__setattr__(self, name, value)
        clutter = self.clutter_points
        if isinstance(clutter, float) and clutter.is_integer():
            clutter = int(clutter)
        if isinstance(clutter, bool) or not isinstance(clutter, int) or clutter < 0:
            raise ValueError(f"clutter_points: must be an integer >= 0, got {clutter!r}")
        object.__setattr__(self, "clutter_points", clutter)
        # the parameter groups' own bounds (params.py), checked here so that an
        # out-of-range fault is refused before any encounter is drawn
        try:
            self.encounter_params()
        except ValueError as exc:
            name = next((f for f in _FAULT_PARAM_FIELDS if f"{_FAULT_PARAM_FIELDS[f]} " in
                         f"{exc} "), None)
            raise ValueError(f"{name or 'faults'}: {exc}") from None

    def encounter_params(self) -> AllParams:
        """The parameters every encounter flies: the defaults with these faults."""
        return self.apply(AllParams())

    def apply(self, params: AllParams) -> AllParams:
        """Return ``params`` with these faults set."""
        sensor = dataclasses.replace(
            params.sensor,
            range_noise_std_m=self.range_noise_std_m,
            dropout_prob=self.point_dropout_prob,
        )
        faults = dataclasses.replace(
            params.faults,
            scan_dropout_prob=self.scan_dropout_prob,
            latency_s=self.latency_s,
            clutter_points=self.clutter_points,
        )
        return dataclasses.replace(params, sensor=sensor, faults=faults)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return dataclasses.asdict(self)



@dataclass(frozen=True)
class CampaignConfig:
    """Everything that shapes a campaign's results (and nothing that does not).

    Attributes
    ----------
    n : int
        Number of encounters.
    seed : int
        Campaign seed (>= 0).
    algorithms : tuple of str
        Subset of :data:`ALGORITHMS`, in the order given.
    generator : GeneratorConfig
        Encounter generator parameters.
    faults : FaultConfig
        Sensor faults of every encounter.
    """

    n: int
    seed: int
    algorithms: tuple[str, ...] = ALGORITHMS
    generator: GeneratorConfig = field(default_factory=GeneratorConfig)
    faults: FaultConfig = field(default_factory=FaultConfig)

    def __post_init__(self) -> None:
        algorithms = tuple(self.algorithms)
        if not algorithms:
            raise ValueError("algorithms: give at least one")
        bad = [a for a in algorithms if a not in ALGORITHMS]
        if bad:
            raise ValueError(
                f"algorithms: unknown {', '.join(bad)} (choose from {', '.join(ALGORITHMS)})"
            )
        if len(set(algorithms)) != len(algorithms):
            raise ValueError("algorithms: each may be given once")
        object.__setattr__(self, "algorithms", algorithms)
        if isinstance(self.n, bool) or not isinstance(self.n, int) or self.n < 1:
            raise ValueError(f"n: must be an integer >= 1, got {self.n!r}")
        if self.n > MAX_ENCOUNTERS:
            raise ValueError(f"n: at most {MAX_ENCOUNTERS} encounters (all are generated and "
                             f"kept in memory at the start), got {self.n}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed: must be an integer >= 0, got {self.seed!r}")

    @property
    def params(self) -> AllParams:
        """The parameters every encounter of the campaign flies (margin, body radius, ...)."""
        return self.faults.encounter_params()

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (the manifest's ``config``)."""
        return {
            "n": self.n,
            "seed": self.seed,
            "algorithms": list(self.algorithms),
            "generator": self.generator.to_dict(),
            "faults": self.faults.to_dict(),
        }



def config_replace(config: CampaignConfig, **changes: Any) -> CampaignConfig:
    """``dataclasses.replace`` for nested fields: ``faults__latency_s=0.1``."""
    groups: dict[str, dict[str, Any]] = {}
    top: dict[str, Any] = {}
    for key, value in changes.items():
        if "__" in key:
            group, name = key.split("__", 1)
            groups.setdefault(group, {})[name] = value
        else:
            top[key] = value
    for group, values in groups.items():
        top[group] = dataclasses.replace(getattr(config, group), **values)
    return dataclasses.replace(config, **top)
