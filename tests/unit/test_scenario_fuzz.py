"""Fuzzing the scenario loader (issue 11): random TOML trees, random types,
extreme floats, deep nesting, as dicts and as TOML text.

Every outcome must be a :class:`Scenario` that is within the documented
limits, or a :class:`ScenarioError` whose one-line message starts with the
offending key (or, for TOML text that does not parse, with the source).
Nothing else: no RecursionError, OverflowError, MemoryError, TypeError, no
numpy warning. A small sample of valid scenarios is also run for a fraction
of a simulated second under warnings-as-errors and a memory budget.
"""

from __future__ import annotations

import copy
import dataclasses
import datetime as dt
import json
import math
import re
import tracemalloc
import warnings

import numpy as np
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from tubeavoid import params as P
from tubeavoid import scenario as S
from tubeavoid.scenario import (
    PARAM_TABLES,
    Scenario,
    ScenarioError,
    scenario_from_dict,
    scenario_from_toml,
)
from tubeavoid.sim.loop import simulate

FIELDS = {t: [f.name for f in dataclasses.fields(c)] for t, c in PARAM_TABLES.items()}
KNOWN_KEYS = sorted(
    {"name", "description", "duration_s", "uav", "obstacles", "notes", "position", "goal",
     "radius", "velocity", "acceleration", "maneuvers", "t_s", "point_dropout_prob"}
    | set(PARAM_TABLES) | {k for names in FIELDS.values() for k in names}
)
EXTREME = [0.0, -0.0, 5e-324, 1e-300, 1e-9, 0.1, 1.0, 50.0, 50.0000001, 100.0, 600.0,
           600.0000001, 1e4, 1e6, 1e155, 1e300, 1e308, -1e308, 1.7976931348623157e308,
           math.inf, -math.inf, math.nan]

BASE = {
    "name": "fuzz",
    "duration_s": 0.3,
    "uav": {"position": [0.0, 0.0, 0.0], "goal": [30.0, 0.0, 0.0]},
    "obstacles": [
        {"radius": 2.0, "position": [8.0, 0.5, 0.0], "velocity": [-2.0, 0.0, 0.0],
         "acceleration": [0.0, 0.1, 0.0]},
    ],
}

numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(EXTREME),
    st.sampled_from(EXTREME).map(lambda x: -x),
    st.integers(-(2**70), 2**70),
    st.sampled_from([0, 1, -1, 2**53 + 1, 10**400]),
)
scalars = st.one_of(
    numbers,
    st.booleans(),
    st.text(max_size=12),
    st.datetimes(min_value=dt.datetime(1900, 1, 1), max_value=dt.datetime(2100, 1, 1)),
    st.dates(min_value=dt.date(1900, 1, 1), max_value=dt.date(2100, 1, 1)),
)
keys = st.one_of(st.sampled_from(KNOWN_KEYS), st.text(max_size=10))
trees = st.recursive(
    scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(keys, inner, max_size=4)),
    max_leaves=10,
)
vectors = st.lists(numbers, min_size=0, max_size=4)


def _nest(value, depth: int):
    for _ in range(depth):
        value = [value]
    return value


@st.composite
def mutated(draw) -> dict:
    """BASE with 1 to 4 random changes anywhere in the tree."""
    data = copy.deepcopy(BASE)
    for _ in range(draw(st.integers(1, 4))):
        where = draw(st.sampled_from(["top", "param", "uav", "obstacle", "maneuver", "delete"]))
        value = draw(st.one_of(trees, numbers, vectors, trees.map(lambda v: _nest(v, 2000))))
        if where == "top":
            data[draw(keys)] = value
        elif where == "param":
            table = draw(st.sampled_from(sorted(PARAM_TABLES)))
            key = draw(st.one_of(st.sampled_from(FIELDS[table]), keys))
            if isinstance(data.get(table), dict):
                data[table][key] = value
            else:
                data[table] = {key: value}
        elif where == "uav" and isinstance(data.get("uav"), dict):
            data["uav"][draw(st.sampled_from(["position", "goal"]) | keys)] = value
        elif where in ("obstacle", "maneuver") and isinstance(data.get("obstacles"), list):
            if not data["obstacles"] or not isinstance(data["obstacles"][0], dict):
                data["obstacles"] = [copy.deepcopy(BASE["obstacles"][0])]
            ob = data["obstacles"][0]
            if where == "obstacle":
                ob[draw(st.sampled_from(["radius", "position", "velocity", "acceleration"])
                        | keys)] = value
            else:
                ob["maneuvers"] = [{"t_s": draw(numbers), "acceleration": draw(vectors)}]
        elif where == "delete":
            key = draw(st.sampled_from(sorted(map(str, data))))
            data.pop(key, None)
    return data


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, dt.date):  # datetime is a date too
        return v.isoformat()
    if isinstance(v, list):
        depth = 0
        while isinstance(v, list) and len(v) == 1:  # _nest's chains, without recursion
            v, depth = v[0], depth + 1
        if depth:
            return "[" * depth + _toml_value(v) + "]" * depth
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"


def _toml_key(k) -> str:
    return json.dumps(str(k), ensure_ascii=False)


def to_toml(data: dict) -> str:
    """One ``key = value`` line per top-level key, nested values inline."""
    return "\n".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in data.items()) + "\n"


def _assert_names_a_key(msg: str, data: dict, text: bool) -> None:
    assert "\n" not in msg and len(msg) < 1000, msg
    heads = {S._show_key(k) for k in data} | S._TOP_KEYS  # present keys, or missing ones
    if text:
        heads |= {"<text>"}
    head = re.split(r": | = ", msg, maxsplit=1)[0]
    assert any(head == h or head.startswith((h + ".", h + "[")) for h in heads), (msg, heads)


def _assert_within_limits(s: Scenario) -> None:
    assert 0.0 < s.duration_s <= S.MAX_DURATION_S
    assert s.duration_s / s.params.sim.dt_s <= S.MAX_CONTROL_TICKS * (1 + 1e-9)
    assert np.all(np.abs(s.uav_position) <= S.MAX_POSITION_M)
    assert np.linalg.norm(s.goal - s.uav_position) <= S.MAX_GOAL_DISTANCE_M
    assert len(s.obstacles) <= S.MAX_OBSTACLES
    for ob in s.obstacles:
        assert 0.0 < ob.radius <= S.MAX_OBSTACLE_RADIUS_M
        assert np.linalg.norm(ob.velocity) <= S.MAX_OBSTACLE_SPEED_MPS
        assert np.linalg.norm(ob.acceleration) <= S.MAX_OBSTACLE_ACCEL_MPS2
        assert len(ob.maneuvers) <= S.MAX_MANEUVERS
    assert s.params.faults.clutter_points <= P.MAX_CLUTTER_POINTS
    assert s.params.sensor.azimuth_resolution_deg >= P.MIN_LIDAR_RESOLUTION_DEG


def _outcome(load, data: dict, text: bool) -> Scenario | None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            s = load()
        except ScenarioError as exc:
            _assert_names_a_key(str(exc), data, text)
            event("ScenarioError")
            return None
    _assert_within_limits(s)
    event("Scenario")
    return s


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated())
def test_random_trees_give_a_scenario_or_a_scenario_error_naming_a_key(data):
    _outcome(lambda: scenario_from_dict(data), data, text=False)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated())
def test_random_trees_as_toml_text_give_a_scenario_or_a_scenario_error(data):
    _outcome(lambda: scenario_from_toml(to_toml(data)), data, text=True)


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 3000), st.sampled_from(["[", "{a = ", "[{b = "]))
def test_deeply_nested_toml_text_is_a_scenario_error(depth, opener):
    closer = {"[": "]", "{a = ": "}", "[{b = ": "}]"}[opener]
    doc = to_toml(BASE) + f"deep = {opener * depth}1{closer * depth}\n"
    try:
        scenario_from_toml(doc)
    except ScenarioError as exc:
        msg = str(exc)
        assert msg.startswith(("deep:", "<text>: TOML syntax error")), msg
    else:  # pragma: no cover - "deep" is not a scenario key
        raise AssertionError("an unknown key was accepted")


# --------------------------------------------------------- valid scenarios run
def _rules(cls) -> dict:
    seen: dict = {}
    real = P._check_ranges
    P._check_ranges = lambda obj, rules: (seen.update(rules), real(obj, rules))[1]
    try:
        cls()
    finally:
        P._check_ranges = real
    return seen


RULES = {t: _rules(PARAM_TABLES[t]) for t in ("vehicle", "control", "sensor", "tracking",
                                              "faults")}


@st.composite
def valid_overrides(draw) -> dict:
    """A few parameters of the vehicle, controller, sensor, tracking and fault
    tables at their limits, their defaults or anywhere between."""
    data = copy.deepcopy(BASE)
    data["duration_s"] = draw(st.sampled_from([0.1, 0.2]))
    for _ in range(draw(st.integers(1, 4))):
        table = draw(st.sampled_from(sorted(RULES)))
        key = draw(st.sampled_from(sorted(RULES[table])))
        if key == "rate_hz":
            continue  # tied to the loop's period; covered by test_scenario.py
        low, high, inclusive = RULES[table][key]
        low = low if inclusive else low + 1e-9 * max(1.0, abs(low))
        default = getattr(PARAM_TABLES[table](), key)
        ref = default[0] if isinstance(default, tuple) else default
        value = draw(st.one_of(st.sampled_from([low, high, ref]),
                               st.floats(low, high, allow_nan=False)))
        if isinstance(default, int):
            value = int(round(value))
        elif isinstance(default, tuple):
            value = [float(value)] * len(default)
        data.setdefault(table, {})[key] = value
    # the sample is kept cheap: one obstacle of up to 10 m, 5 to 20 m away
    data["obstacles"][0]["radius"] = draw(st.floats(0.1, 10.0))
    data["obstacles"][0]["position"] = [data["obstacles"][0]["radius"]
                                        + draw(st.floats(5.0, 20.0)), 0.5, 0.0]
    data["obstacles"][0]["velocity"] = [draw(st.floats(-50.0, 0.0)), 0.0, 0.0]
    return data


MEMORY_BUDGET_B = 300e6
"""Peak traced allocation of one short run: the default scenario needs a few MB."""


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(valid_overrides(), st.sampled_from(["tube", "cone"]))
def test_valid_scenarios_run_briefly_without_warnings_within_memory(data, algorithm):
    s = _outcome(lambda: scenario_from_dict(data), data, text=False)
    if s is None:  # e.g. a stiff gain at the default step: a ScenarioError naming it
        return
    tracemalloc.start()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            result = simulate(s, algorithm, seed=0)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < MEMORY_BUDGET_B, peak
    assert np.all(np.isfinite(result.state)) and result.t[-1] <= s.duration_s + 1e-9
    assert result.outcome in ("timeout", "collision", "goal_reached")
