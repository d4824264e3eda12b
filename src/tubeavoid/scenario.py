"""Scenario files: TOML -> :class:`Scenario`, strict validation, packaged scenarios.

A scenario names the vehicle's start and goal, the obstacles and their motion,
and optionally overrides any parameter of :mod:`tubeavoid.params`::

    name = "sim1"
    duration_s = 20.0
    [uav]
    position = [0.0, 0.0, 0.0]   # NED, m
    goal = [30.0, 0.0, 0.0]
    [[obstacles]]
    radius = 2.9
    position = [23.5, 7.1, 38.4]
    velocity = [-2.6, -3.8, -3.2]
    acceleration = [0.7, 0.9, -1.2]
    [[obstacles.maneuvers]]          # optional: acceleration changes
    t_s = 4.0
    acceleration = [0.0, 1.5, 0.0]
    [sensor]                         # optional: any LidarParams field
    range_noise_std_m = 0.02
    [world]                          # optional: the ground (issue 17)
    ground_z_m = 5.0                 # flat ground 5 m below z = 0 (NED)
    ground_slope_deg = 3.0           # optional, with ground_slope_azimuth_deg
    [[static]]                       # optional: static primitives
    type = "cylinder"                # a pole standing on base
    base = [15.0, 1.0, 5.0]          # NED, m
    radius = 0.3
    height = 12.0
    [[static]]
    type = "box"                     # a wall or a building
    center = [25.0, -6.0, 0.0]
    size = [4.0, 0.5, 10.0]          # m, along x, y, z before yaw
    yaw_deg = 30.0
    velocity = [0.0, 2.0, 0.0]       # optional: a moving box (a lorry), NED, m/s;
                                     # center is then its centre at t = 0

Every error names the offending key (``obstacles[0].radius: must be positive``);
an unknown key's error suggests the closest valid one. Inputs beyond the
documented limits below are rejected at load time with the key and the limit,
so that an accepted scenario runs in bounded memory and time with finite
arithmetic (issue 11). A value exactly at a limit is accepted. The parameter
tables' limits are in :mod:`tubeavoid.params` (``MAX_*`` constants).
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import re
import reprlib
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from tubeavoid.params import (
    MAX_ACCEL_MPS2,
    MAX_SPEED_MPS,
    MIN_CRUISE_SPEED_MPS,
    AllParams,
    ConeParams,
    ControllerParams,
    FaultParams,
    GroundSegmentationParams,
    LidarParams,
    ORCAParams,
    SimParams,
    StructureParams,
    TrackingParams,
    TubeParams,
    TubeSafeParams,
    VehicleParams,
    VOParams,
)
from tubeavoid.world.obstacles import ObstacleMotion
from tubeavoid.world.static import (
    GROUND_KEYS,
    STATIC_KEYS,
    Box,
    Cylinder,
    GroundPlane,
    StaticPrimitive,
    ground_from_world,
    static_from_table,
)

PARAM_TABLES: dict[str, type] = {
    "vehicle": VehicleParams,
    "control": ControllerParams,
    "sensor": LidarParams,
    "tracking": TrackingParams,
    "guidance": TubeParams,
    "cone": ConeParams,
    "vo": VOParams,
    "orca": ORCAParams,
    "tube_safe": TubeSafeParams,
    "sim": SimParams,
    "faults": FaultParams,
    "ground": GroundSegmentationParams,
    "structure": StructureParams,
}
"""Scenario table name -> parameter dataclass it overrides."""

MAX_DURATION_S = 600.0
"""Longest simulated time, s: a reactive encounter lasts seconds to minutes
(the paper's runs last about 10 s, the campaign's 25 s); logs and wall time
grow with it (about 4 s of wall time per simulated second, issue 11)."""
MAX_CONTROL_TICKS = 1_200_000
"""Most control steps in one run: ``MAX_DURATION_S`` at a tenth of the
default 5 ms step. Bounds ``duration_s / sim.dt_s`` (per-tick logs)."""
MAX_OBSTACLES = 10_000
"""Most obstacles in one scenario: the paper has 1 to 3, the campaign up to 50;
10,000 far obstacles (a city's worth of markers, or a stress test) fly in about
10 s for a 10 s flight, their truth computed in blocks and the collision test
vectorised. Obstacles near the vehicle cost LiDAR and tracking time instead,
which no count limit bounds well; see ``MAX_OBSTACLE_TICKS`` for memory."""
MAX_OBSTACLE_TICKS = 100_000_000
"""Most (obstacle, control step) pairs of one run: the run logs every
obstacle's centre and separation at every tick (32 bytes a pair), so this
bounds those logs at 3.2 GB: 10,000 obstacles for 50 s at 200 Hz, or 1,000 for
500 s. Measured: 10,000 far obstacles over a 9.5 s flight peak at 1.6 GB RSS."""
MAX_MANEUVERS = 100
"""Most acceleration changes of one obstacle: one every 6 s over
``MAX_DURATION_S``."""
MAX_POSITION_M = 10_000.0
"""Largest start, goal or obstacle coordinate, m (each of north, east, down):
a 20 km box, far beyond a 20 m sensor's encounter."""
MAX_GOAL_DISTANCE_M = 1000.0
"""Farthest goal from the start, m: 1 km is about 5 min at the 3.4 m/s
cruise speed, within ``MAX_DURATION_S`` (issue 11: 1e9 m allocated 43.8 GiB)."""
MAX_OBSTACLE_SPEED_MPS = MAX_SPEED_MPS
"""Fastest initial obstacle speed, m/s (see ``tubeavoid.params.MAX_SPEED_MPS``)."""
MAX_OBSTACLE_ACCEL_MPS2 = MAX_ACCEL_MPS2
"""Largest obstacle acceleration (initial and every maneuver), m/s^2: about
5 g (``tubeavoid.params.MAX_ACCEL_MPS2``)."""
MAX_OBSTACLE_RADIUS_M = 100.0
"""Largest obstacle sphere, m: twice the half-span of the largest aircraft
(an 80 m wingspan). A sphere is the obstacle model of the paper; ground and
buildings larger than this need their own shape rather than a bigger sphere."""
MAX_STEP_RATE = 1.0
"""Largest product of ``sim.dt_s`` with any rate of the vehicle and its
controller (1/motor lag, drag/mass, damping/inertia, the velocity, position
and body-rate gains, the square root of the attitude gain). RK4 on a decay
rate is stable up to 2.79 and a zero-order-hold loop up to 2; 1 keeps a
margin, and the defaults give at most 0.25 (motor lag)."""
MAX_TORQUE_THRUST_RATIO_M = 0.1
"""Largest ``vehicle.drag_torque_coeff / vehicle.thrust_coeff``, m: propellers
have k_Q/k_T of 0.01 to 0.05 m (this vehicle 0.016 m); a larger drag torque
makes the yaw axis so stiff that the vehicle diverged (1e-2 at the default
thrust coefficient sent it to 1e87 m within 0.3 s)."""
MAX_STATICS = 1000
"""Most ``[[static]]`` primitives in one scenario: a street of poles, walls
and buildings is tens; every primitive is intersected with the rays of its
angular window at every scan and its distance taken at every tick."""
MAX_STATIC_SIZE_M = 1000.0
"""Largest radius, height or edge of a static primitive, m: a city block.
The ground is the one unbounded surface (``[world] ground_z_m``)."""
MAX_NAME_CHARS = 100
"""Longest ``name``: it names output files (255-byte limit)."""
MAX_TEXT_CHARS = 100_000
"""Longest ``description`` or ``notes``."""

_TOP_KEYS = {
    "name", "description", "duration_s", "uav", "obstacles", "notes", "world", "static",
} | set(PARAM_TABLES)
_WORLD_KEYS = set(GROUND_KEYS)
_UAV_KEYS = {"position", "goal"}
_OBSTACLE_KEYS = {"radius", "position", "velocity", "acceleration", "maneuvers"}
_MANEUVER_KEYS = {"t_s", "acceleration"}
_NAME_RE = re.compile(r"[A-Za-z0-9_.-]+")
_PLAIN_KEY_RE = re.compile(r"[A-Za-z0-9_-]{1,64}")

# Names used elsewhere in the project for scenario keys that live in another
# table: the campaign's fault options call the point dropout
# ``point_dropout_prob``; in a scenario it is ``[sensor] dropout_prob``.
_KEY_HINTS = {"point_dropout_prob": "sensor.dropout_prob"}

_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxdict = 2, 4, 4
_REPR.maxstring, _REPR.maxother, _REPR.maxlong = 40, 40, 40


def _show(value: Any) -> str:
    """A short, one-line repr of a user value (bounded depth and length)."""
    return _REPR.repr(value)


def _show_key(key: Any) -> str:
    """A key as written in messages: plain names as they are, others quoted."""
    return key if isinstance(key, str) and _PLAIN_KEY_RE.fullmatch(key) else _show(key)


class ScenarioError(ValueError):
    """A scenario file or table is malformed; the message names the key."""


@dataclass(frozen=True)
class Scenario:
    """A validated encounter.

    Attributes
    ----------
    name : str
        Short name, used in outputs.
    duration_s : float
        Simulated time limit, s.
    uav_position, goal : ndarray, shape (3,)
        Start and goal positions, NED, m. The vehicle starts at rest, level.
    obstacles : tuple of ObstacleMotion
        Spheres and their motion, NED, SI.
    statics : tuple of GroundPlane, Cylinder or Box
        The static world (:mod:`tubeavoid.world.static`): the ground of
        ``[world]`` first when there is one, then the ``[[static]]`` tables in
        file order (``statics[j]`` has LiDAR hit code ``-(3 + j)``).
    params : AllParams
        Every parameter group, defaults overridden by the file's tables.
    description, notes : str
        Free text from the file.
    source : str
        Where it was loaded from (path, or ``packaged:NAME``).
    """

    name: str
    duration_s: float
    uav_position: np.ndarray
    goal: np.ndarray
    obstacles: tuple[ObstacleMotion, ...] = ()
    params: AllParams = field(default_factory=AllParams)
    description: str = ""
    notes: str = ""
    source: str = ""
    statics: tuple[StaticPrimitive, ...] = ()

    @property
    def ground(self) -> GroundPlane | None:
        """The ground plane of ``[world]``, or None."""
        return next((s for s in self.statics if isinstance(s, GroundPlane)), None)


def packaged_scenarios() -> list[str]:
    """Names of the scenarios shipped with the package, sorted."""
    folder = resources.files("tubeavoid") / "scenarios"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a scenario by packaged name (``"sim1"``) or by path to a TOML file.

    Raises
    ------
    ScenarioError
        Unknown name, unreadable file, TOML syntax error or invalid content.
    """
    text, source = _read_source(str(name_or_path))
    return scenario_from_toml(text, source=source)


def scenario_from_toml(text: str, source: str = "<text>") -> Scenario:
    """Parse TOML text and build a :class:`Scenario` (see :func:`scenario_from_dict`).

    Raises
    ------
    ScenarioError
        TOML syntax error, nesting too deep for the parser, or invalid content.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: TOML syntax error: {exc}") from None
    except RecursionError:
        # tomllib parses nested arrays and inline tables recursively (~300 levels)
        raise ScenarioError(
            f"{source}: TOML syntax error: arrays or inline tables nested too deeply"
        ) from None
    return scenario_from_dict(data, source=source)


def _read_source(name_or_path: str) -> tuple[str, str]:
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists() or "/" in name_or_path:
        if not path.is_file():
            raise ScenarioError(f"no scenario file {name_or_path!r}")
        try:
            return path.read_text(encoding="utf-8"), str(path)
        except (OSError, UnicodeDecodeError) as exc:
            raise ScenarioError(f"cannot read {name_or_path!r}: {exc}") from None
    names = packaged_scenarios()
    if name_or_path not in names:
        raise ScenarioError(
            f"unknown scenario {name_or_path!r}: not a file, and not one of the packaged "
            f"scenarios ({', '.join(names)})"
        )
    res = resources.files("tubeavoid") / "scenarios" / f"{name_or_path}.toml"
    return res.read_text(encoding="utf-8"), f"packaged:{name_or_path}"


def scenario_from_dict(data: dict[str, Any], source: str = "<dict>") -> Scenario:
    """Validate a parsed TOML document and build a :class:`Scenario`.

    Raises
    ------
    ScenarioError
        The message names the first offending key.
    """
    if not isinstance(data, dict):
        raise ScenarioError("scenario must be a table")
    _check_keys(data, _TOP_KEYS, "")
    name = _string(data, "name", "", required=True)
    if len(name) > MAX_NAME_CHARS or not _NAME_RE.fullmatch(name):
        raise ScenarioError(
            f"name: must be 1 to {MAX_NAME_CHARS} letters, digits, '.', '_' or '-' "
            f"(it names output files), got {_show(name)}"
        )
    duration = _positive(_number(data, "duration_s", ""), "duration_s")
    _at_most(duration, MAX_DURATION_S, "duration_s", "s",
             "a reactive encounter lasts seconds to minutes")
    uav = _table(data, "uav", "", required=True)
    _check_keys(uav, _UAV_KEYS, "uav.")
    position = _vector(uav, "position", "uav.", required=True, limit=MAX_POSITION_M)
    goal = _vector(uav, "goal", "uav.", required=True, limit=MAX_POSITION_M)
    _norm_at_most(goal - position, MAX_GOAL_DISTANCE_M, "uav.goal", "m",
                  "about 5 min at cruise speed", "distance from uav.position")

    raw_obstacles = data.get("obstacles", [])
    if not isinstance(raw_obstacles, list):
        raise ScenarioError("obstacles: must be an array of tables ([[obstacles]])")
    if len(raw_obstacles) > MAX_OBSTACLES:
        raise ScenarioError(
            f"obstacles: {len(raw_obstacles)} obstacles, above the limit of {MAX_OBSTACLES}"
        )
    obstacles = tuple(_obstacle(o, f"obstacles[{i}].") for i, o in enumerate(raw_obstacles))
    statics = _statics(data)

    groups: dict[str, Any] = {}
    for table, cls in PARAM_TABLES.items():
        if table in data:
            groups[table] = override_params(cls(), _table(data, table, ""), f"{table}.")
    try:
        params = AllParams(**groups)
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None
    _check_steps(duration, params, len(obstacles))
    _check_clear_of_statics(statics, position, goal, params.vehicle.body_radius_m)
    description = _string(data, "description", "", required=False)
    notes = _string(data, "notes", "", required=False)
    for key, text in (("description", description), ("notes", notes)):
        if len(text) > MAX_TEXT_CHARS:
            raise ScenarioError(f"{key}: longer than the limit of {MAX_TEXT_CHARS} characters")
    return Scenario(
        name=name,
        duration_s=duration,
        uav_position=position,
        goal=goal,
        obstacles=obstacles,
        params=params,
        description=description,
        notes=notes,
        source=source,
        statics=statics,
    )


def _statics(data: dict[str, Any]) -> tuple[StaticPrimitive, ...]:
    """The ground of ``[world]`` and the ``[[static]]`` primitives, validated."""
    world = _table(data, "world", "")
    _check_keys(world, _WORLD_KEYS, "world.")
    for key in world:
        _as_float(world[key], f"world.{key}")
    try:
        ground = ground_from_world(world)
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None
    if ground is not None and abs(ground.ground_z_m) > MAX_POSITION_M:
        raise ScenarioError(
            f"world.ground_z_m: {ground.ground_z_m:.6g} m is beyond the limit of "
            f"+-{MAX_POSITION_M:g} m"
        )
    raw = data.get("static", [])
    if not isinstance(raw, list):
        raise ScenarioError("static: must be an array of tables ([[static]])")
    if len(raw) > MAX_STATICS:
        raise ScenarioError(f"static: {len(raw)} primitives, above the limit of {MAX_STATICS}")
    out: list[StaticPrimitive] = [] if ground is None else [ground]
    for i, table in enumerate(raw):
        out.append(_static(table, f"static[{i}]."))
    return tuple(out)


def _check_clear_of_statics(
    statics: tuple[StaticPrimitive, ...], position: np.ndarray, goal: np.ndarray, body_r: float
) -> None:
    """The start and the goal lie outside every static solid by more than the body radius."""
    where, k = [], 0
    for prim in statics:
        if isinstance(prim, GroundPlane):
            where.append("world.ground_z_m")
        else:
            where.append(f"static[{k}]")
            k += 1
    for key, point in (("uav.position", position), ("uav.goal", goal)):
        for name, prim in zip(where, statics, strict=True):
            d = float(prim.signed_distance(point)[0])
            if d < body_r:
                raise ScenarioError(
                    f"{key}: {d:.6g} m from the surface of {name}, within the vehicle's body "
                    f"radius ({body_r:g} m): the vehicle would start or end in collision"
                )


def _static(table: Any, prefix: str) -> Cylinder | Box:
    if not isinstance(table, dict):
        raise ScenarioError(f"{prefix.rstrip('.')}: must be a table")
    kind = table.get("type")
    if kind not in STATIC_KEYS:
        close = difflib.get_close_matches(kind, sorted(STATIC_KEYS), n=1) if isinstance(
            kind, str) else []
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ScenarioError(
            f"{prefix}type: must be one of {', '.join(repr(k) for k in STATIC_KEYS)}, got "
            f"{_show(kind)}{hint}"
        )
    _check_keys(table, {"type", *STATIC_KEYS[kind]}, prefix)
    for key in STATIC_KEYS[kind]:
        if key == "velocity" and key in table:
            vel = _vector(table, key, prefix, required=False)
            _norm_at_most(vel, MAX_OBSTACLE_SPEED_MPS, prefix + key, "m/s",
                          "the obstacles' limit", "speed")
            if vel[2] != 0.0:
                raise ScenarioError(f"{prefix}velocity: a box drives on the ground: its down "
                                    f"component must be 0, got {vel[2]:.6g} m/s")
        elif key in ("base", "center", "size"):
            if key in table:
                limit = MAX_STATIC_SIZE_M if key == "size" else MAX_POSITION_M
                _vector(table, key, prefix, required=False, limit=limit)
        elif key in table:
            _as_float(table[key], prefix + key)
    try:
        prim = static_from_table(table, prefix)
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None
    sizes = (
        {"radius": prim.radius, "height": prim.height}
        if isinstance(prim, Cylinder)
        else {}
    )
    for key, value in sizes.items():
        _at_most(value, MAX_STATIC_SIZE_M, prefix + key, "m", "a city block")
    return prim


def _check_steps(duration: float, params: AllParams, n_obstacles: int = 0) -> None:
    """Joint limits of the step size: tick count and stiffness (MAX_STEP_RATE)."""
    dt = params.sim.dt_s
    ticks = duration / dt
    if ticks > MAX_CONTROL_TICKS:
        raise ScenarioError(
            f"duration_s: {duration:g} s at sim.dt_s = {dt:g} s is {ticks:.3g} control steps, "
            f"above the limit of {MAX_CONTROL_TICKS:,}"
        )
    pairs = ticks * n_obstacles
    if pairs > MAX_OBSTACLE_TICKS:
        raise ScenarioError(
            f"duration_s: {duration:g} s at sim.dt_s = {dt:g} s with {n_obstacles} obstacles "
            f"logs {pairs:.3g} obstacle-steps, above the limit of {MAX_OBSTACLE_TICKS:,} "
            f"(shorten the run or use fewer obstacles)"
        )
    v_avg = params.guidance_speed_mps  # guidance.v_avg, else the cruise speed
    if v_avg < MIN_CRUISE_SPEED_MPS:
        # eq. (13): the flight check samples t_go = |p - r| / v_avg at t_d
        raise ScenarioError(
            f"guidance.v_avg: {v_avg:g} m/s is below the limit of {MIN_CRUISE_SPEED_MPS:g} m/s "
            f"(the flight check samples |p - r| / v_avg seconds)"
        )
    veh, ctrl = params.vehicle, params.control
    ratio = veh.drag_torque_coeff / veh.thrust_coeff
    if ratio > MAX_TORQUE_THRUST_RATIO_M * (1.0 + 1e-9):
        raise ScenarioError(
            f"vehicle.drag_torque_coeff: {ratio:.4g} m times vehicle.thrust_coeff, above the "
            f"limit of {MAX_TORQUE_THRUST_RATIO_M:g} m (propellers: 0.01 to 0.05 m)"
        )
    rates = {
        "vehicle.motor_time_constant_s": 1.0 / veh.motor_time_constant_s,
        "vehicle.linear_drag_coeff_nspm": veh.linear_drag_coeff_nspm / veh.mass_kg,
        "vehicle.angular_drag_coeff_nmsprad": veh.angular_drag_coeff_nmsprad
        / min(veh.inertia_kgm2),
        "control.position_gain_per_s": ctrl.position_gain_per_s,
        "control.velocity_gain_per_s": ctrl.velocity_gain_per_s,
        "control.rate_gain_per_s": max(ctrl.rate_gain_per_s),
        "control.attitude_gain_per_s2": math.sqrt(max(ctrl.attitude_gain_per_s2)),
    }
    for key, rate in rates.items():
        if rate * dt > MAX_STEP_RATE * (1.0 + 1e-9):  # at the limit up to rounding
            raise ScenarioError(
                f"{key}: its rate {rate:.4g} 1/s times sim.dt_s = {dt:g} s is {rate * dt:.3g}, "
                f"above the stable limit of {MAX_STEP_RATE:g}; lower it or sim.dt_s"
            )


def override_params(default: Any, table: dict[str, Any], prefix: str = "") -> Any:
    """Return a copy of the frozen dataclass ``default`` with ``table``'s values.

    Types follow the defaults: float fields take finite numbers, int fields
    take integers, bool fields booleans, tuple fields lists of the same length.

    Raises
    ------
    ScenarioError
        Unknown field, wrong type or length, non-finite number.
    """
    fields = {f.name: f for f in dataclasses.fields(default)}
    _check_keys(table, set(fields), prefix, param_table=True)
    values: dict[str, Any] = {}
    for key, value in table.items():
        current = getattr(default, key)
        where = prefix + key
        if isinstance(current, bool):
            if not isinstance(value, bool):
                raise ScenarioError(f"{where}: must be true or false, got {_show(value)}")
        elif isinstance(current, int):
            if isinstance(value, bool) or not isinstance(value, int):
                raise ScenarioError(f"{where}: must be an integer, got {_show(value)}")
            if abs(value) > 2**53:
                # beyond float precision (the range check compares as floats)
                raise ScenarioError(f"{where}: must be at most 2**53 in size, got {_show(value)}")
        elif isinstance(current, float) or (current is None and _optional_float(default, key)):
            value = _as_float(value, where)
        elif isinstance(current, tuple):
            if not isinstance(value, list) or len(value) != len(current):
                raise ScenarioError(f"{where}: must be a list of {len(current)} numbers")
            value = tuple(_as_float(v, f"{where}[{i}]") for i, v in enumerate(value))
        elif isinstance(current, str):
            if not isinstance(value, str):
                raise ScenarioError(f"{where}: must be a string, got {_show(value)}")
        values[key] = value
    try:
        return dataclasses.replace(default, **values)
    except (ValueError, TypeError, OverflowError) as exc:
        raise ScenarioError(_name_field(str(exc), type(default).__name__, prefix)) from None


def _optional_float(default: Any, key: str) -> bool:
    """The field ``key`` of ``default`` is a ``float | None`` (None: derived elsewhere)."""
    return next(f for f in dataclasses.fields(default) if f.name == key).type == "float | None"


def _name_field(message: str, cls_name: str, prefix: str) -> str:
    """Turn "SimParams.dt_s must be ..." into "sim.dt_s: must be ..."."""
    head = cls_name + "."
    if message.startswith(head):
        field_name, _, rest = message[len(head):].partition(" ")
        return f"{prefix}{field_name}: {rest}"
    return f"{prefix.rstrip('.')}: {message}"


def _obstacle(raw: Any, prefix: str) -> ObstacleMotion:
    if not isinstance(raw, dict):
        raise ScenarioError(f"{prefix.rstrip('.')}: must be a table")
    _check_keys(raw, _OBSTACLE_KEYS, prefix)
    radius = _positive(_number(raw, "radius", prefix), prefix + "radius")
    _at_most(radius, MAX_OBSTACLE_RADIUS_M, prefix + "radius", "m",
             "an obstacle is a sphere around an aircraft, bird or balloon")
    position = _vector(raw, "position", prefix, required=True, limit=MAX_POSITION_M)
    velocity = _vector(raw, "velocity", prefix, required=False)
    _norm_at_most(velocity, MAX_OBSTACLE_SPEED_MPS, prefix + "velocity", "m/s",
                  "racing multirotors and birds", "speed")
    acceleration = _acceleration(raw, prefix)
    raw_man = raw.get("maneuvers", [])
    if not isinstance(raw_man, list):
        raise ScenarioError(f"{prefix}maneuvers: must be an array of tables")
    if len(raw_man) > MAX_MANEUVERS:
        raise ScenarioError(
            f"{prefix}maneuvers: {len(raw_man)} maneuvers, above the limit of {MAX_MANEUVERS}"
        )
    maneuvers = []
    last = 0.0
    for j, m in enumerate(raw_man):
        mp = f"{prefix}maneuvers[{j}]."
        if not isinstance(m, dict):
            raise ScenarioError(f"{mp.rstrip('.')}: must be a table")
        _check_keys(m, _MANEUVER_KEYS, mp)
        t_s = _number(m, "t_s", mp)
        if t_s < 0.0:
            raise ScenarioError(f"{mp}t_s: must be >= 0, got {t_s!r}")
        _at_most(t_s, MAX_DURATION_S, mp + "t_s", "s", "the longest scenario")
        if t_s <= last and j > 0:
            raise ScenarioError(f"{mp}t_s: maneuver times must increase")
        last = t_s
        maneuvers.append((t_s, _acceleration(m, mp, required=True)))
    return ObstacleMotion(
        radius=radius,
        position=position,
        velocity=velocity,
        acceleration=acceleration,
        maneuvers=tuple(maneuvers),
    )


def _acceleration(data: dict[str, Any], prefix: str, required: bool = False) -> np.ndarray:
    acc = _vector(data, "acceleration", prefix, required=required)
    _norm_at_most(acc, MAX_OBSTACLE_ACCEL_MPS2, prefix + "acceleration", "m/s^2",
                  "about 5 g", "magnitude")
    return acc


def _at_most(value: float, limit: float, where: str, unit: str, reason: str) -> None:
    """Raise ScenarioError naming ``where`` and the limit when ``value > limit``."""
    if value > limit:
        raise ScenarioError(
            f"{where}: {value:.6g} {unit} is above the limit of {limit:g} {unit} ({reason})"
        )


def _suggest(key: Any, allowed: set[str], prefix: str, param_table: bool) -> str:
    """' did you mean ...?' for an unknown key, or ''."""
    if not isinstance(key, str):
        return ""
    if param_table:
        if key in _KEY_HINTS:
            return f"; did you mean '{_KEY_HINTS[key]}'?"
        # a field of another parameter table, e.g. range_noise_std_m under [faults]
        here = prefix.rstrip(".")
        for table, cls in PARAM_TABLES.items():
            if table != here and key in {f.name for f in dataclasses.fields(cls)}:
                return f"; did you mean '{table}.{key}'?"
    close = difflib.get_close_matches(key, sorted(allowed), n=1)
    return f"; did you mean '{prefix}{close[0]}'?" if close else ""


def _check_keys(
    table: dict[str, Any], allowed: set[str], prefix: str, param_table: bool = False
) -> None:
    for key in table:
        if key not in allowed:
            hint = ", ".join(sorted(allowed))
            raise ScenarioError(
                f"{prefix}{_show_key(key)}: unknown key"
                f"{_suggest(key, allowed, prefix, param_table)} (allowed: {hint})"
            )


def _table(data: dict[str, Any], key: str, prefix: str, required: bool = False) -> dict:
    if key not in data:
        if required:
            raise ScenarioError(f"{prefix}{key}: missing required table")
        return {}
    value = data[key]
    if not isinstance(value, dict):
        raise ScenarioError(f"{prefix}{key}: must be a table")
    return value


def _string(data: dict[str, Any], key: str, prefix: str, required: bool) -> str:
    if key not in data:
        if required:
            raise ScenarioError(f"{prefix}{key}: missing required key")
        return ""
    value = data[key]
    if not isinstance(value, str):
        raise ScenarioError(f"{prefix}{key}: must be a string, got {_show(value)}")
    if required and not value.strip():
        raise ScenarioError(f"{prefix}{key}: must not be empty")
    return value


def _as_float(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ScenarioError(f"{where}: must be a number, got {_show(value)}")
    try:
        value = float(value)
    except OverflowError:  # an integer beyond float range
        raise ScenarioError(f"{where}: must be finite, got {_show(value)}") from None
    if not math.isfinite(value):
        raise ScenarioError(f"{where}: must be finite, got {value!r}")
    return value


def _number(data: dict[str, Any], key: str, prefix: str) -> float:
    if key not in data:
        raise ScenarioError(f"{prefix}{key}: missing required key")
    return _as_float(data[key], prefix + key)


def _positive(value: float, where: str) -> float:
    if value <= 0.0:
        raise ScenarioError(f"{where}: must be positive, got {value!r}")
    return value


def _vector(
    data: dict[str, Any], key: str, prefix: str, required: bool, limit: float | None = None
) -> np.ndarray:
    where = prefix + key
    if key not in data:
        if required:
            raise ScenarioError(f"{where}: missing required key")
        return np.zeros(3)
    value = data[key]
    if not isinstance(value, list) or len(value) != 3:
        raise ScenarioError(f"{where}: must be a list of 3 numbers [north, east, down]")
    out = np.array([_as_float(v, f"{where}[{i}]") for i, v in enumerate(value)])
    if limit is not None:
        for i, v in enumerate(out):
            if abs(v) > limit:
                raise ScenarioError(
                    f"{where}[{i}]: {v:.6g} m is beyond the limit of +-{limit:g} m"
                )
    return out


def _norm_at_most(
    vec: np.ndarray, limit: float, where: str, unit: str, reason: str, what: str
) -> None:
    """Raise ScenarioError when ``|vec| > limit``; components are checked first,
    so that the norm of a huge vector (1e308) is never formed (no overflow)."""
    if np.max(np.abs(vec)) > limit:
        value = ""
    else:
        norm = float(np.linalg.norm(vec))
        if norm <= limit:
            return
        value = f" {norm:.6g} {unit}"
    raise ScenarioError(
        f"{where}: {what}{value} is above the limit of {limit:g} {unit} ({reason})"
    )


def scenario_to_toml(scenario: Scenario) -> str:
    """Serialise the encounter part of a scenario (no parameter overrides) to TOML.

    Used by the campaign generator so that any encounter can be rerun alone.
    Parameter tables that differ from the defaults are written too.
    """
    lines = [f"name = {_toml_str(scenario.name)}"]
    if scenario.description:
        lines.append(f"description = {_toml_str(scenario.description)}")
    if scenario.notes:
        lines.append(f"notes = {_toml_str(scenario.notes)}")
    lines += [
        f"duration_s = {scenario.duration_s!r}",
        "",
        "[uav]",
        f"position = {_toml_vec(scenario.uav_position)}",
        f"goal = {_toml_vec(scenario.goal)}",
    ]
    defaults = AllParams()
    for table, _cls in PARAM_TABLES.items():
        group = getattr(scenario.params, table)
        base = getattr(defaults, table)
        changed = [
            f for f in dataclasses.fields(group) if getattr(group, f.name) != getattr(base, f.name)
        ]
        if changed:
            lines += ["", f"[{table}]"]
            for f in changed:
                lines.append(f"{f.name} = {_toml_value(getattr(group, f.name))}")
    ground = scenario.ground
    if ground is not None:
        lines += ["", "[world]", f"ground_z_m = {ground.ground_z_m!r}"]
        if ground.slope_deg != 0.0 or ground.slope_azimuth_deg != 0.0:
            lines += [
                f"ground_slope_deg = {ground.slope_deg!r}",
                f"ground_slope_azimuth_deg = {ground.slope_azimuth_deg!r}",
            ]
    for prim in scenario.statics:
        if isinstance(prim, Cylinder):
            lines += ["", "[[static]]", 'type = "cylinder"', f"base = {_toml_vec(prim.base)}",
                      f"radius = {prim.radius!r}", f"height = {prim.height!r}"]
        elif isinstance(prim, Box):
            lines += ["", "[[static]]", 'type = "box"', f"center = {_toml_vec(prim.center)}",
                      f"size = {_toml_vec(prim.size)}", f"yaw_deg = {prim.yaw_deg!r}"]
            if prim.moves:
                lines.append(f"velocity = {_toml_vec(prim.velocity)}")
    for obs in scenario.obstacles:
        lines += [
            "",
            "[[obstacles]]",
            f"radius = {float(obs.radius)!r}",
            f"position = {_toml_vec(obs.position)}",
            f"velocity = {_toml_vec(obs.velocity)}",
            f"acceleration = {_toml_vec(obs.acceleration)}",
        ]
        for t_s, acc in obs.maneuvers:
            lines += [
                "[[obstacles.maneuvers]]",
                f"t_s = {float(t_s)!r}",
                f"acceleration = {_toml_vec(acc)}",
            ]
    return "\n".join(lines) + "\n"


def _toml_str(s: str) -> str:
    """A TOML basic string; json's escapes (quotes, backslash, control characters) are TOML's."""
    return json.dumps(s, ensure_ascii=False)


def _toml_vec(v: np.ndarray) -> str:
    return "[" + ", ".join(repr(float(x)) for x in np.asarray(v, dtype=float)) + "]"


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return _toml_str(str(v))
