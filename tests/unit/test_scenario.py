"""Scenario loading and strict validation."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from tubeavoid.scenario import (
    ScenarioError,
    load_scenario,
    packaged_scenarios,
    scenario_from_dict,
    scenario_to_toml,
)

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
