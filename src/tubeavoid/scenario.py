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

Every error names the offending key (``obstacles[0].radius: must be positive``).
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from tubeavoid.params import (
    AllParams,
    ConeParams,
    ControllerParams,
    FaultParams,
    LidarParams,
    ORCAParams,
    SimParams,
    TrackingParams,
    TubeParams,
    TubeSafeParams,
    VehicleParams,
    VOParams,
)
from tubeavoid.world.obstacles import ObstacleMotion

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
}
"""Scenario table name -> parameter dataclass it overrides."""

_TOP_KEYS = {"name", "description", "duration_s", "uav", "obstacles", "notes"} | set(PARAM_TABLES)
_UAV_KEYS = {"position", "goal"}
_OBSTACLE_KEYS = {"radius", "position", "velocity", "acceleration", "maneuvers"}
_MANEUVER_KEYS = {"t_s", "acceleration"}
_NAME_RE = re.compile(r"[A-Za-z0-9_.-]+")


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
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: TOML syntax error: {exc}") from None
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
    if not _NAME_RE.fullmatch(name):
        raise ScenarioError(
            f"name: must be letters, digits, '.', '_' or '-' (it names output files), got {name!r}"
        )
    duration = _positive(_number(data, "duration_s", ""), "duration_s")
    uav = _table(data, "uav", "", required=True)
    _check_keys(uav, _UAV_KEYS, "uav.")
    position = _vector(uav, "position", "uav.", required=True)
    goal = _vector(uav, "goal", "uav.", required=True)

    raw_obstacles = data.get("obstacles", [])
    if not isinstance(raw_obstacles, list):
        raise ScenarioError("obstacles: must be an array of tables ([[obstacles]])")
    obstacles = tuple(_obstacle(o, f"obstacles[{i}].") for i, o in enumerate(raw_obstacles))

    groups: dict[str, Any] = {}
    for table, cls in PARAM_TABLES.items():
        if table in data:
            groups[table] = override_params(cls(), _table(data, table, ""), f"{table}.")
    try:
        params = AllParams(**groups)
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None
    return Scenario(
        name=name,
        duration_s=duration,
        uav_position=position,
        goal=goal,
        obstacles=obstacles,
        params=params,
        description=_string(data, "description", "", required=False),
        notes=_string(data, "notes", "", required=False),
        source=source,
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
    _check_keys(table, set(fields), prefix)
    values: dict[str, Any] = {}
    for key, value in table.items():
        current = getattr(default, key)
        where = prefix + key
        if isinstance(current, bool):
            if not isinstance(value, bool):
                raise ScenarioError(f"{where}: must be true or false, got {value!r}")
        elif isinstance(current, int):
            if isinstance(value, bool) or not isinstance(value, int):
                raise ScenarioError(f"{where}: must be an integer, got {value!r}")
        elif isinstance(current, float) or (current is None and _optional_float(default, key)):
            value = _as_float(value, where)
        elif isinstance(current, tuple):
            if not isinstance(value, list) or len(value) != len(current):
                raise ScenarioError(f"{where}: must be a list of {len(current)} numbers")
            value = tuple(_as_float(v, f"{where}[{i}]") for i, v in enumerate(value))
        elif isinstance(current, str):
            if not isinstance(value, str):
                raise ScenarioError(f"{where}: must be a string, got {value!r}")
        values[key] = value
    try:
        return dataclasses.replace(default, **values)
    except (ValueError, TypeError) as exc:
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
    position = _vector(raw, "position", prefix, required=True)
    velocity = _vector(raw, "velocity", prefix, required=False)
    acceleration = _vector(raw, "acceleration", prefix, required=False)
    raw_man = raw.get("maneuvers", [])
    if not isinstance(raw_man, list):
        raise ScenarioError(f"{prefix}maneuvers: must be an array of tables")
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
        if t_s <= last and j > 0:
            raise ScenarioError(f"{mp}t_s: maneuver times must increase")
        last = t_s
        maneuvers.append((t_s, _vector(m, "acceleration", mp, required=True)))
    return ObstacleMotion(
        radius=radius,
        position=position,
        velocity=velocity,
        acceleration=acceleration,
        maneuvers=tuple(maneuvers),
    )


def _check_keys(table: dict[str, Any], allowed: set[str], prefix: str) -> None:
    for key in table:
        if key not in allowed:
            hint = ", ".join(sorted(allowed))
            raise ScenarioError(f"{prefix}{key}: unknown key (allowed: {hint})")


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
        raise ScenarioError(f"{prefix}{key}: must be a string, got {value!r}")
    if required and not value.strip():
        raise ScenarioError(f"{prefix}{key}: must not be empty")
    return value


def _as_float(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ScenarioError(f"{where}: must be a number, got {value!r}")
    value = float(value)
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


def _vector(data: dict[str, Any], key: str, prefix: str, required: bool) -> np.ndarray:
    where = prefix + key
    if key not in data:
        if required:
            raise ScenarioError(f"{where}: missing required key")
        return np.zeros(3)
    value = data[key]
    if not isinstance(value, list) or len(value) != 3:
        raise ScenarioError(f"{where}: must be a list of 3 numbers [north, east, down]")
    return np.array([_as_float(v, f"{where}[{i}]") for i, v in enumerate(value)])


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
