"""Scenario loading and strict validation."""

from __future__ import annotations

import copy
import math
import tomllib
import warnings

import numpy as np
import pytest

from tubeavoid import params as P
from tubeavoid import scenario as S
from tubeavoid.scenario import (
    PARAM_TABLES,
    ScenarioError,
    load_scenario,
    packaged_scenarios,
    scenario_from_dict,
    scenario_from_toml,
    scenario_to_toml,
)
from tubeavoid.sim.loop import simulate

BASE = {
    "name": "t",
    "duration_s": 10.0,
    "uav": {"position": [0.0, 0.0, 0.0], "goal": [30.0, 0.0, 0.0]},
    "obstacles": [
        {
            "radius": 2.0,
            "position": [20.0, 5.0, 0.0],
            "velocity": [0.0, -1.0, 0.0],
            "acceleration": [0.0, 0.0, 0.1],
        }
    ],
}


def _with(path: list, value, delete: bool = False) -> dict:
    data = copy.deepcopy(BASE)
    node = data
    for key in path[:-1]:
        node = node[key]
    if delete:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return data


def test_packaged_scenarios_load_by_name():
    assert {"sim1", "sim2"} <= set(packaged_scenarios())
    s1 = load_scenario("sim1")
    assert s1.name == "sim1"
    np.testing.assert_allclose(s1.goal, [30.0, 0.0, 0.0])
    assert len(s1.obstacles) == 1
    assert s1.obstacles[0].radius == 2.9
    np.testing.assert_allclose(s1.obstacles[0].acceleration, [0.7, 0.9, -1.2])
    s2 = load_scenario("sim2")
    assert sorted(o.radius for o in s2.obstacles) == [1.03, 1.85, 1.95]
    assert "Table 3" in s2.notes


def test_load_by_path(tmp_path):
    path = tmp_path / "enc.toml"
    path.write_text(scenario_to_toml(load_scenario("sim1")))
    s = load_scenario(str(path))
    np.testing.assert_allclose(s.obstacles[0].position, [23.5, 7.1, 38.4])
    assert s.source == str(path)


def test_obstacles_may_be_absent():
    s = scenario_from_dict(_with(["obstacles"], None, delete=True))
    assert s.obstacles == ()


def test_defaults_for_velocity_and_acceleration():
    data = copy.deepcopy(BASE)
    del data["obstacles"][0]["velocity"]
    del data["obstacles"][0]["acceleration"]
    s = scenario_from_dict(data)
    np.testing.assert_array_equal(s.obstacles[0].velocity, np.zeros(3))


@pytest.mark.parametrize(
    ("path", "value", "delete", "named"),
    [
        (["colour"], "red", False, "colour"),
        (["uav", "speed"], 3.0, False, "uav.speed"),
        (["obstacles", 0, "mass"], 1.0, False, "obstacles[0].mass"),
        (["duration_s"], "ten", False, "duration_s"),
        (["duration_s"], 0.0, False, "duration_s"),
        (["duration_s"], -1.0, False, "duration_s"),
        (["duration_s"], float("nan"), False, "duration_s"),
        (["duration_s"], None, True, "duration_s"),
        (["name"], None, True, "name"),
        (["name"], 3, False, "name"),
        (["uav"], None, True, "uav"),
        (["uav", "goal"], None, True, "uav.goal"),
        (["uav", "goal"], [1.0, 2.0], False, "uav.goal"),
        (["uav", "position"], [0.0, 0.0, float("inf")], False, "uav.position[2]"),
        (["uav", "position"], [0.0, "a", 0.0], False, "uav.position[1]"),
        (["obstacles", 0, "radius"], 0.0, False, "obstacles[0].radius"),
        (["obstacles", 0, "radius"], -2.0, False, "obstacles[0].radius"),
        (["obstacles", 0, "radius"], None, True, "obstacles[0].radius"),
        (["obstacles", 0, "radius"], True, False, "obstacles[0].radius"),
        (["obstacles", 0, "position"], None, True, "obstacles[0].position"),
        (["obstacles", 0, "velocity"], [1.0, 2.0, 3.0, 4.0], False, "obstacles[0].velocity"),
        (["obstacles"], {"radius": 1.0}, False, "obstacles"),
        (["sensor"], {"range_m": "far"}, False, "sensor.range_m"),
        (["sensor"], {"beams": 16}, False, "sensor.beams"),
        (["guidance"], {"n_phi": 2.5}, False, "guidance.n_phi"),
        (["vehicle"], {"inertia_kgm2": [1.0, 2.0]}, False, "vehicle.inertia_kgm2"),
        (["tracking"], {"safety_margin_m": float("inf")}, False, "tracking.safety_margin_m"),
    ],
)
def test_malformed_scenarios_name_the_key(path, value, delete, named):
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(_with(path, value, delete))
    assert str(info.value).startswith(named + ":")


@pytest.mark.parametrize(
    ("table", "values", "named"),
    [
        ("sim", {"dt_s": 0.0}, "sim.dt_s"),
        ("sim", {"sensor_every_ticks": 0}, "sim.sensor_every_ticks"),
        ("sensor", {"range_m": -5.0}, "sensor.range_m"),
        ("sensor", {"azimuth_resolution_deg": 0.0}, "sensor.azimuth_resolution_deg"),
        ("sensor", {"dropout_prob": 2.0}, "sensor.dropout_prob"),
        ("sensor", {"range_noise_std_m": -1.0}, "sensor.range_noise_std_m"),
        ("vehicle", {"mass_kg": 0.0}, "vehicle.mass_kg"),
        ("vehicle", {"inertia_kgm2": [0.03, -0.03, 0.05]}, "vehicle.inertia_kgm2"),
        ("control", {"max_tilt_deg": 95.0}, "control.max_tilt_deg"),
        ("tracking", {"center_estimator": "foo"}, "tracking.center_estimator"),
        ("tracking", {"cluster_cutoff_m": 0.0}, "tracking.cluster_cutoff_m"),
        ("faults", {"latency_s": -0.1}, "faults.latency_s"),
        ("faults", {"clutter_points": -1}, "faults.clutter_points"),
        ("guidance", {"n_phi": 2}, "guidance.n_phi"),
    ],
)
def test_out_of_range_parameters_name_the_key(table, values, named):
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(_with([table], values))
    assert str(info.value).startswith(named + ":"), str(info.value)


def test_sensor_rate_must_agree_with_loop_period():
    with pytest.raises(ScenarioError, match="sensor.rate_hz"):
        scenario_from_dict(_with(["sensor"], {"rate_hz": 10.0}))
    data = _with(["sensor"], {"rate_hz": 10.0})
    data["sim"] = {"sensor_every_ticks": 20}
    s = scenario_from_dict(data)
    assert s.params.sim.sensor_every_ticks * s.params.sim.dt_s == pytest.approx(0.1)


def test_v_avg_follows_cruise_speed_unless_set():
    s = scenario_from_dict(_with(["control"], {"cruise_speed_mps": 2.5}))
    assert s.params.guidance.v_avg is None and s.params.guidance_speed_mps == 2.5
    data = _with(["control"], {"cruise_speed_mps": 2.5})
    data["guidance"] = {"v_avg": 3.0}
    s = scenario_from_dict(data)
    assert s.params.guidance.v_avg == 3.0 and s.params.guidance_speed_mps == 3.0


@pytest.mark.parametrize("name", ["a/b", "../x", "", "with space"])
def test_name_must_be_file_safe(name):
    with pytest.raises(ScenarioError, match="name"):
        scenario_from_dict(_with(["name"], name))


def test_param_overrides_apply():
    data = _with(["sensor"], {"range_m": 15.0, "range_noise_std_m": 0.05})
    data["guidance"] = {"n_phi": 24}
    s = scenario_from_dict(data)
    assert s.params.sensor.range_m == 15.0
    assert s.params.sensor.range_noise_std_m == 0.05
    assert s.params.guidance.n_phi == 24
    assert s.params.tracking.safety_margin_m == 2.0


def test_maneuvers_parsed_and_times_checked():
    data = copy.deepcopy(BASE)
    data["obstacles"][0]["maneuvers"] = [
        {"t_s": 2.0, "acceleration": [1.0, 0.0, 0.0]},
        {"t_s": 4.0, "acceleration": [0.0, 1.0, 0.0]},
    ]
    s = scenario_from_dict(data)
    assert [m[0] for m in s.obstacles[0].maneuvers] == [2.0, 4.0]
    data["obstacles"][0]["maneuvers"][1]["t_s"] = 1.0
    with pytest.raises(ScenarioError, match=r"obstacles\[0\]\.maneuvers\[1\]\.t_s"):
        scenario_from_dict(data)


def test_unknown_packaged_name_and_bad_file(tmp_path):
    with pytest.raises(ScenarioError, match="unknown scenario"):
        load_scenario("sim99")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n")
    with pytest.raises(ScenarioError, match="TOML syntax"):
        load_scenario(str(bad))
    with pytest.raises(ScenarioError, match="no scenario file"):
        load_scenario(str(tmp_path / "missing.toml"))


def test_toml_round_trip_preserves_encounter_and_overrides():
    data = copy.deepcopy(BASE)
    data["obstacles"][0]["maneuvers"] = [{"t_s": 2.5, "acceleration": [1.0, 0.0, 0.0]}]
    data["faults"] = {"latency_s": 0.1}
    s = scenario_from_dict(data)
    import tomllib

    back = scenario_from_dict(tomllib.loads(scenario_to_toml(s)))
    np.testing.assert_array_equal(back.obstacles[0].position, s.obstacles[0].position)
    assert back.obstacles[0].maneuvers[0][0] == 2.5
    assert back.params.faults.latency_s == 0.1


# ----------------------------------------------------------------- limits (issue 11)
L = S.MAX_POSITION_M


def _obstacle_with(**kw) -> dict:
    ob = {"radius": 2.0, "position": [20.0, 5.0, 0.0]}
    ob.update(kw)
    return ob


# (path, value at the limit (accepted), value beyond it (rejected), key named, limit in message)
LIMITS = [
    (["duration_s"], S.MAX_DURATION_S, 1e9, "duration_s", "600 s"),
    (["duration_s"], S.MAX_DURATION_S, 1e300, "duration_s", "600 s"),
    (["uav"], {"position": [L, -L, L], "goal": [L - 30.0, -L, L]},
     {"position": [L * (1 + 1e-9), 0.0, 0.0], "goal": [L, 0.0, 0.0]}, "uav.position[0]",
     "10000 m"),
    (["uav", "goal"], [1000.0, 0.0, 0.0], [1000.001, 0.0, 0.0], "uav.goal", "1000 m"),
    (["uav", "goal"], [600.0, 800.0, 0.0], [1e9, 0.0, 0.0], "uav.goal[0]", "10000 m"),
    (["obstacles", 0, "radius"], 100.0, 100.0001, "obstacles[0].radius", "100 m"),
    (["obstacles", 0, "radius"], 100.0, 1e308, "obstacles[0].radius", "100 m"),
    (["obstacles", 0, "position"], [-L, L, -L], [0.0, 0.0, -1e308], "obstacles[0].position[2]",
     "10000 m"),
    (["obstacles", 0, "velocity"], [30.0, -40.0, 0.0], [30.0, -40.0, 0.1], "obstacles[0].velocity",
     "50 m/s"),
    (["obstacles", 0, "velocity"], [0.0, 0.0, 50.0], [1e308, -1e308, 0.0], "obstacles[0].velocity",
     "50 m/s"),
    (["obstacles", 0, "acceleration"], [0.0, 50.0, 0.0], [0.0, -1e308, 0.0],
     "obstacles[0].acceleration", "50 m/s^2"),
    (["obstacles", 0, "maneuvers"], [{"t_s": 600.0, "acceleration": [0.0, 0.0, -50.0]}],
     [{"t_s": 600.1, "acceleration": [0.0, 0.0, 1.0]}], "obstacles[0].maneuvers[0].t_s", "600 s"),
    (["obstacles", 0, "maneuvers"], [{"t_s": 1.0, "acceleration": [-40.0, 30.0, 0.0]}],
     [{"t_s": 1.0, "acceleration": [1e308, 0.0, 0.0]}], "obstacles[0].maneuvers[0].acceleration",
     "50 m/s^2"),
    (["obstacles", 0, "maneuvers"], [{"t_s": 0.1 * k, "acceleration": [0.0, 0.0, 0.0]}
                                     for k in range(100)],
     [{"t_s": 0.1 * k, "acceleration": [0.0, 0.0, 0.0]} for k in range(101)],
     "obstacles[0].maneuvers", "100"),
    (["obstacles"], [_obstacle_with(position=[L, L, float(k % 1000)]) for k in range(10_000)],
     [_obstacle_with(position=[L, L, float(k % 1000)]) for k in range(10_001)], "obstacles",
     "10000"),
    (["name"], "n" * 100, "n" * 101, "name", "100"),
    (["notes"], "x" * 100_000, "x" * 100_001, "notes", "100000"),
    (["sensor"], {"azimuth_resolution_deg": 0.1, "elevation_resolution_deg": 0.1},
     {"azimuth_resolution_deg": 0.001}, "sensor.azimuth_resolution_deg", "0.1"),
    (["faults"], {"clutter_points": 10_000}, {"clutter_points": 100_000_000},
     "faults.clutter_points", "10000"),
    (["faults"], {"latency_s": 1.0}, {"latency_s": 1e9}, "faults.latency_s", "1.0"),
    (["control"], {"cruise_speed_mps": 50.0}, {"cruise_speed_mps": 50.5},
     "control.cruise_speed_mps", "50"),
    (["control"], {"cruise_speed_mps": 0.1}, {"cruise_speed_mps": 1e-9},
     "control.cruise_speed_mps", "0.1"),
    (["tracking"], {"trajectory_samples": 1000}, {"trajectory_samples": 10**30},
     "tracking.trajectory_samples", "2**53"),
    (["sim"], {"dt_s": 0.0005, "sensor_every_ticks": 100},
     {"dt_s": 0.0004, "sensor_every_ticks": 125}, "duration_s", "1,200,000"),
]


@pytest.mark.parametrize(("path", "ok", "bad", "named", "limit"), LIMITS)
def test_limits_accept_the_limit_and_reject_beyond_naming_the_key(path, ok, bad, named, limit):
    data = _with(path, ok)
    if path == ["sim"]:
        data["duration_s"] = S.MAX_DURATION_S  # 600 s at 0.5 ms: exactly 1.2 M steps
    scenario_from_dict(data)
    data = _with(path, bad)
    if path == ["sim"]:
        data["duration_s"] = S.MAX_DURATION_S
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data)
    msg = str(info.value)
    assert msg.startswith(named + ":"), msg
    assert limit in msg and "\n" not in msg, msg


def test_stiff_parameters_need_a_small_enough_step():
    # 1 / 1 ms motor lag at the default 5 ms step: dt/tau = 5, RK4 diverges.
    data = _with(["vehicle"], {"motor_time_constant_s": 0.001})
    with pytest.raises(ScenarioError, match=r"^vehicle\.motor_time_constant_s: .* is 5, above"):
        scenario_from_dict(data)
    data["sim"] = {"dt_s": 0.001, "sensor_every_ticks": 50}  # dt/tau = 1: at the limit
    assert scenario_from_dict(data).params.sim.dt_s == 0.001
    with pytest.raises(ScenarioError, match=r"^control\.rate_gain_per_s: .* is 5, above"):
        scenario_from_dict(_with(["control"], {"rate_gain_per_s": [1000.0, 20.0, 6.0]}))
    with pytest.raises(ScenarioError, match=r"^guidance\.v_avg: .* below the limit of 0.1"):
        scenario_from_dict(_with(["guidance"], {"v_avg": 0.01}))
    with pytest.raises(ScenarioError, match=r"^vehicle\.drag_torque_coeff: 1000 m .* 0.1 m"):
        scenario_from_dict(_with(["vehicle"], {"drag_torque_coeff": 1e-2}))


@pytest.mark.parametrize(
    ("kt", "kq"), [(1e-5, 1e-6), (P.MAX_THRUST_COEFF, P.MAX_DRAG_TORQUE_COEFF)]
)
def test_drag_torque_at_its_joint_limit_runs_without_overflow(kt, kq):
    data = copy.deepcopy(_RUN_BASE)
    data["vehicle"] = {"thrust_coeff": kt, "drag_torque_coeff": kq}
    result = _run_clean(data)
    assert np.all(np.abs(result.state[:, 0:3]) < 100.0)  # stays near its start in 0.3 s


@pytest.mark.parametrize(
    ("table", "key", "suggested"),
    [
        ("faults", "point_dropout_prob", "sensor.dropout_prob"),  # the campaign's name
        ("faults", "range_noise_std_m", "sensor.range_noise_std_m"),  # another table's field
        ("sensor", "dropout_prb", "sensor.dropout_prob"),  # a typo
        ("sensor", "azimuth_res_deg", "sensor.azimuth_resolution_deg"),
        ("sim", "dt", "sim.dt_s"),
    ],
)
def test_unknown_parameter_key_suggests_the_closest_valid_key(table, key, suggested):
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(_with([table], {key: 0.1}))
    assert str(info.value).startswith(f"{table}.{key}: unknown key; did you mean '{suggested}'?")


def test_unknown_top_level_and_obstacle_keys_suggest_too():
    with pytest.raises(ScenarioError, match=r"^duraton_s: unknown key; did you mean 'duration_s'"):
        scenario_from_dict(_with(["duraton_s"], 3.0))
    with pytest.raises(ScenarioError,
                       match=r"^obstacles\[0\]\.velocty: unknown key; did you mean "
                             r"'obstacles\[0\]\.velocity'"):
        scenario_from_dict(_with(["obstacles", 0, "velocty"], [0.0, 0.0, 0.0]))
    with pytest.raises(ScenarioError) as info:  # nothing close: no suggestion
        scenario_from_dict(_with(["zzzz"], 1))
    assert "did you mean" not in str(info.value)


def test_deeply_nested_toml_is_a_scenario_error():
    for inner in ("[" * 1000 + "]" * 1000, "{a = " * 1000 + "1" + "}" * 1000):
        with pytest.raises(ScenarioError, match="TOML syntax error: .* nested too deeply"):
            scenario_from_toml(f'name = "x"\nduration_s = 1.0\nbad = {inner}\n')
    deep: list = []
    for _ in range(100_000):  # far beyond the recursion limit, built as a dict
        deep = [deep]
    with pytest.raises(ScenarioError, match=r"^obstacles\[0\]\.position: must be a list of 3"):
        scenario_from_dict(_with(["obstacles", 0, "position"], deep))
    with pytest.raises(ScenarioError, match=r"^duration_s: must be a number, got \[\[\["):
        scenario_from_dict(_with(["duration_s"], deep))


@pytest.mark.parametrize(
    ("text", "named"),
    [
        ("duration_s = 1e400", "duration_s: must be finite"),  # tomllib gives inf
        ("duration_s = 99999999999999999999999999999999999999" + "9" * 300, "duration_s: must be"),
        ("[tracking]\nmin_cluster_points = 99999999999999999999999", "tracking.min_cluster_points"),
        ("[sim]\ndt_s = 1979-05-27T07:32:00Z", "sim.dt_s: must be a number"),
        ("[sensor]\nrange_m = [1.0]", "sensor.range_m: must be a number"),
        ("[sensor]\nrange_m = {a = 1}", "sensor.range_m: must be a number"),
        ("[control]\nrate_gain_per_s = [1.0, true, 2.0]", "control.rate_gain_per_s[1]"),
        ("[tracking]\ncenter_estimator = 3", "tracking.center_estimator: must be a string"),
        ("[faults]\nclutter_points = 2.0", "faults.clutter_points: must be an integer"),
        ("sensor = 3", "sensor: must be a table"),
        ("[[uav]]\nposition = [0.0, 0.0, 0.0]", "uav: must be a table"),
    ],
)
def test_toml_edge_cases_name_the_key(text, named):
    head = 'name = "x"\n'
    body = 'duration_s = 5.0\n' if not text.startswith("duration_s") else ""
    uav = '\n[uav]\nposition = [0.0, 0.0, 0.0]\ngoal = [1.0, 0.0, 0.0]\n'
    doc = head + body + text + "\n" + ("" if "[[uav]]" in text else uav)
    with pytest.raises(ScenarioError) as info:
        scenario_from_toml(doc)
    msg = str(info.value)
    assert msg.startswith(named), msg
    assert "\n" not in msg and len(msg) < 500


def test_huge_velocity_toml_is_rejected_without_overflow_warnings():
    doc = (
        'name = "x"\nduration_s = 5.0\n[uav]\nposition = [0.0, 0.0, 0.0]\ngoal = [30.0, 0.0, 0.0]\n'
        "[[obstacles]]\nradius = 1.0\nposition = [10.0, 0.0, 0.0]\n"
        "velocity = [1e308, 1e308, -1e308]\n"
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ScenarioError, match=r"^obstacles\[0\]\.velocity: speed is above"):
            scenario_from_toml(doc)


def _range_rules(monkeypatch, cls) -> dict:
    """The rule dict that ``cls`` passes to params._check_ranges."""
    seen: dict = {}
    real = P._check_ranges

    def spy(obj, rules):
        seen.update(rules)
        return real(obj, rules)

    monkeypatch.setattr(P, "_check_ranges", spy)
    cls()
    monkeypatch.setattr(P, "_check_ranges", real)
    return seen


def _limit_cases():
    """(table, key, end) of every range rule of the vehicle, controller, sensor,
    tracking and fault tables. rate_hz's low end is left out: the loop's scan
    period (at most 0.05 s x 10,000 ticks) bounds it from below, not its rule."""
    return [(t, k, end) for t in ("vehicle", "control", "sensor", "tracking", "faults")
            for k in _RULE_KEYS[t] for end in ("low", "high")
            if (t, k, end) != ("sensor", "rate_hz", "low")]


_RULE_KEYS = {
    "vehicle": ["mass_kg", "arm_length_m", "inertia_kgm2", "thrust_coeff", "drag_torque_coeff",
                "rotor_speed_max_radps", "motor_time_constant_s", "linear_drag_coeff_nspm",
                "angular_drag_coeff_nmsprad", "body_radius_m"],
    "control": ["cruise_speed_mps", "position_gain_per_s", "velocity_gain_per_s", "max_tilt_deg",
                "max_vertical_accel_mps2", "braking_accel_mps2", "attitude_gain_per_s2",
                "rate_gain_per_s", "yaw_deg"],
    "sensor": ["range_m", "rate_hz", "azimuth_resolution_deg", "elevation_resolution_deg",
               "range_noise_std_m", "dropout_prob", "max_incidence_deg"],
    "tracking": ["cluster_cutoff_m", "safety_margin_m", "convergence_time_s",
                 "process_noise_jerk", "measurement_noise_std_m", "min_cluster_points",
                 "sphere_fit_min_points", "sphere_fit_max_center_std_m", "sphere_fit_max_rms_m",
                 "sphere_fit_max_radius_m", "initial_velocity_std_mps", "initial_accel_std_mps2",
                 "association_gate_m", "trajectory_samples", "max_coast_s",
                 "fragment_surface_tol_m", "stale_scan_hold_s"],
    "faults": ["scan_dropout_prob", "latency_s", "clutter_points"],
}

_RUN_BASE = {
    "name": "edge",
    "duration_s": 0.3,
    "uav": {"position": [0.0, 0.0, 0.0], "goal": [30.0, 0.0, 0.0]},
    "obstacles": [{"radius": 2.0, "position": [8.0, 0.5, 0.0], "velocity": [-2.0, 0.0, 0.0]}],
    "tracking": {"convergence_time_s": 0.0},  # guidance sees the track from the first scan
}


def _run_clean(data: dict, algorithm: str = "tube"):
    """Validate and run under warnings-as-errors; return the result."""
    scenario = scenario_from_dict(data)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a numpy overflow warning fails the test
        result = simulate(scenario, algorithm, seed=3)
    assert np.all(np.isfinite(result.state))
    assert np.all(np.isfinite(result.separation))
    return result


def test_every_parameter_rule_is_covered(monkeypatch):
    for table, keys in _RULE_KEYS.items():
        rules = _range_rules(monkeypatch, PARAM_TABLES[table])
        missing = set(rules) - set(keys) - {"rotor_speed_min_radps"}
        assert not missing, (table, missing)
        for key in keys:
            assert math.isfinite(rules[key][1]), f"{table}.{key} has no upper limit"


@pytest.mark.parametrize(("table", "key", "end"), _limit_cases())
def test_parameters_at_their_limits_run_without_overflow(monkeypatch, table, key, end):
    low, high, inclusive = _range_rules(monkeypatch, PARAM_TABLES[table])[key]
    value = high if end == "high" else (low if inclusive else max(low, 0.0) + 1e-9)
    default = getattr(PARAM_TABLES[table](), key)
    if isinstance(default, int):
        value = int(value)
    if isinstance(default, tuple):
        value = [float(value)] * len(default)
    data = copy.deepcopy(_RUN_BASE)
    data.setdefault(table, {})[key] = value
    if table == "faults" and key == "clutter_points":
        data["duration_s"] = 0.1  # 0.25 s of clustering per scan at 10,000 points
    if key == "rate_hz":  # the loop's scan period must match: one scan per step
        data["sim"] = {"dt_s": 1.0 / value, "sensor_every_ticks": 1}
        data["duration_s"] = 0.1
    for _ in range(3):  # adapt what the joint limits need, then it must validate
        try:
            scenario_from_dict(data)
            break
        except ScenarioError as exc:
            msg = str(exc)
            if msg.startswith("vehicle.drag_torque_coeff:"):
                # k_Q / k_T within scenario.MAX_TORQUE_THRUST_RATIO_M: a propeller's 0.016 m
                if key == "thrust_coeff":
                    data["vehicle"]["drag_torque_coeff"] = value * 0.016
                else:
                    data["vehicle"]["thrust_coeff"] = min(P.MAX_THRUST_COEFF, value / 0.016)
                continue
            # a stiff value needs a smaller step (scenario.MAX_STEP_RATE): give it that step
            rate = float(msg.split("its rate ")[1].split(" ")[0])
            every = math.ceil(0.05 * rate / S.MAX_STEP_RATE)
            data["sim"] = {"dt_s": 0.05 / every, "sensor_every_ticks": every}
    result = _run_clean(data)
    assert result.t[-1] <= data["duration_s"] + 1e-9


def test_scenario_limits_run_without_overflow():
    # obstacle at the speed and acceleration limits, 100 maneuvers, goal 1 km away
    fast = copy.deepcopy(_RUN_BASE)
    fast["uav"]["goal"] = [1000.0, 0.0, 0.0]
    fast["obstacles"] = [{
        "radius": 0.5, "position": [15.0, 0.0, 0.0], "velocity": [-30.0, -40.0, 0.0],
        "acceleration": [-30.0, 0.0, 40.0],
        "maneuvers": [{"t_s": 0.1 + 0.002 * i, "acceleration": [0.0, 50.0 * (-1) ** i, 0.0]}
                      for i in range(100)],
    }]
    r = _run_clean(fast)
    assert r.obstacle_centers.shape[1] == 1
    # start and obstacles at the position limit; the largest sphere at the longest range
    corner = copy.deepcopy(_RUN_BASE)
    corner["uav"] = {"position": [L, -L, L], "goal": [L - 1000.0, -L, L]}
    corner["sensor"] = {"range_m": 500.0}
    corner["obstacles"] = [
        {"radius": 100.0, "position": [L - 400.0, -L, L], "velocity": [50.0, 0.0, 0.0],
         "acceleration": [0.0, 0.0, -50.0]},
        {"radius": 1.0, "position": [-L, L, -L], "velocity": [0.0, 0.0, -50.0]},
    ]
    r = _run_clean(corner)
    assert r.scan_points_per_obstacle[:, 0].max() > 0  # the big sphere is seen
    # many obstacles, all far out of range
    many = copy.deepcopy(_RUN_BASE)
    many["obstacles"] = [{"radius": 100.0, "position": [L * (-1) ** k, L, -L + k],
                          "velocity": [0.0, 50.0, 0.0]} for k in range(S.MAX_OBSTACLES)]
    many["duration_s"] = 0.1
    r = _run_clean(many, "none")
    assert r.outcome == "timeout" and r.radii.size == S.MAX_OBSTACLES


def test_packaged_and_round_tripped_scenarios_stay_valid():
    for name in packaged_scenarios():
        s = load_scenario(name)
        back = scenario_from_dict(tomllib.loads(scenario_to_toml(s)))
        assert back.duration_s == s.duration_s <= S.MAX_DURATION_S


def test_obstacle_steps_limit_bounds_the_truth_log():
    """Every obstacle's centre is logged every tick: obstacles x steps is capped."""
    base = {"name": "x", "uav": {"position": [0, 0, 0], "goal": [30, 0, 0]}}
    obstacles = [{"radius": 1.0, "position": [500.0 + 0.5 * k, 500.0, 0.0]} for k in range(10_000)]
    ok = scenario_from_dict({**base, "duration_s": 50.0, "obstacles": obstacles})
    assert len(ok.obstacles) == 10_000  # 10,000 x 10,000 steps: at the limit
    with pytest.raises(ScenarioError, match=r"duration_s: .*obstacle-steps, above the limit"):
        scenario_from_dict({**base, "duration_s": 50.5, "obstacles": obstacles})
