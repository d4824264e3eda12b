"""Encounter generator: reproducibility and the geometry of the design rules.

Every check recomputes the geometry from the written TOML file (what
``tubeavoid run`` flies), not from the generator's own bookkeeping.
"""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from tubeavoid.campaign.generator import (
    CLASSES,
    FaultConfig,
    GeneratorConfig,
    generate_encounter,
    generate_encounters,
    straight_arrival_time,
    straight_flight,
)
from tubeavoid.params import ControllerParams
from tubeavoid.scenario import load_scenario, scenario_from_dict

RANGE_M = 20.0
BODY_M = 0.4
MARGIN_M = 2.0
DT = 0.01
# The generator's kinematic straight flight: the vehicle's cruise and the
# config's acceleration and start delay.
KIN = (ControllerParams().cruise_speed_mps, GeneratorConfig().straight_accel_mps2,
       GeneratorConfig().straight_lag_s)  # fmt: skip


def _straight(scen):
    d = float(np.linalg.norm(scen.goal))
    t_goal = straight_arrival_time(d, *KIN)
    t = np.arange(0.0, t_goal, DT)
    path, _ = straight_flight(t, d, *KIN)
    return t, path


def _separations(scen):
    t, path = _straight(scen)
    return t, [np.linalg.norm(o.positions(t) - path, axis=1) - o.radius for o in scen.obstacles]


@pytest.fixture(scope="module")
def sample():
    return generate_encounters(60, 7)


def test_straight_flight_closed_form():
    t = np.array([0.0, 0.1, 0.2, 0.7, 1.2, 2.2, 5.2, 100.0])
    pos, speed = straight_flight(t, 30.0, 3.4, 3.4, 0.2)
    # rest for 0.2 s, 1 s of 3.4 m/s^2 (1.7 m), then 3.4 m/s; stop at 30 m
    expected = [0.0, 0.0, 0.0, 0.5 * 3.4 * 0.25, 1.7, 1.7 + 3.4, 1.7 + 4 * 3.4, 30.0]
    np.testing.assert_allclose(pos[:, 0], expected, atol=1e-12)
    np.testing.assert_allclose(pos[:, 1:], 0.0)
    np.testing.assert_allclose(speed, [0, 0, 0, 1.7, 3.4, 3.4, 3.4, 0.0], atol=1e-12)
    t_arr = straight_arrival_time(30.0, 3.4, 3.4, 0.2)
    assert t_arr == pytest.approx(0.2 + 1.0 + (30.0 - 1.7) / 3.4)
    assert straight_flight(np.array([t_arr - 1e-9]), 30.0, 3.4, 3.4, 0.2)[0][0, 0] == (
        pytest.approx(30.0, abs=1e-7))


def test_same_seed_same_files_other_seed_other_files():
    a = generate_encounters(8, 42)
    b = generate_encounters(8, 42)
    c = generate_encounters(8, 43)
    assert [e.toml.encode() for e in a] == [e.toml.encode() for e in b]
    assert all(x.toml != y.toml for x, y in zip(a, c, strict=True))
    # encounter i does not depend on how many are generated
    assert [e.toml for e in generate_encounters(3, 42)] == [e.toml for e in a[:3]]
    assert len({e.sim_seed for e in a}) == len(a)


def test_files_load_and_round_trip(sample, tmp_path):
    for enc in sample[:10]:
        path = tmp_path / f"{enc.id}.toml"
        path.write_text(enc.toml)
        scen = load_scenario(path)
        assert scen.name == enc.id
        assert len(scen.obstacles) == len(enc.obstacles)
        np.testing.assert_array_equal(scen.uav_position, 0.0)
        assert 30.0 <= scen.goal[0] <= 40.0 and scen.goal[1] == scen.goal[2] == 0.0
        assert f"--seed {enc.sim_seed}" in scen.notes


def test_every_encounter_obeys_the_design_rules(sample):
    classes = {e.encounter_class for e in sample}
    assert classes == set(CLASSES)
    n_clear = 0
    for enc in sample:
        scen = scenario_from_dict(tomllib.loads(enc.toml))
        t, seps = _separations(scen)
        for j, (sep, design) in enumerate(zip(seps, enc.obstacles, strict=True)):
            # starts outside the sensor range, enters it early enough
            assert sep[0] > RANGE_M, (enc.id, j)
            t_enter = t[np.argmax(sep <= RANGE_M)]
            assert sep.min() <= RANGE_M
            assert design.crossing_time_s - t_enter >= 2.5 - 0.05, (enc.id, j)
            if enc.clear:
                assert sep.min() >= MARGIN_M + 0.2, (enc.id, j)
            elif j == 0:
                assert sep.min() < BODY_M, (enc.id, j)
            else:
                assert sep.min() < MARGIN_M, (enc.id, j)
        n_clear += enc.clear
        if not enc.clear:
            # a collision course: the straight flight meets some obstacle's surface
            assert min(s.min() for s in seps) < BODY_M
    assert 1 <= n_clear <= 14  # 10 % of 60, binomial


def test_hit_geometry_at_the_planned_crossing(sample):
    for enc in sample:
        if enc.clear:
            continue
        scen = enc.scenario()
        obs, design = scen.obstacles[0], enc.obstacles[0]
        t_c = design.crossing_time_s
        p, _ = straight_flight(np.array([t_c]), float(scen.goal[0]), *KIN)
        offset = np.linalg.norm(obs.position_at(t_c) - p[0])
        assert offset <= 0.5 * obs.radius + 1e-3, enc.id


def _angle_deg(a, b):
    return math.degrees(math.acos(np.clip(np.dot(a, b) / np.linalg.norm(a) / np.linalg.norm(b),
                                          -1, 1)))


@pytest.mark.parametrize("cls", ["head_on", "crossing", "overtaking", "vertical"])
def test_class_directions(cls):
    cfg = GeneratorConfig(classes=(cls,), clear_fraction=0.0)
    for i in range(12):
        enc = generate_encounter(np.random.default_rng([3, i]), i, cfg)
        obs, design = enc.scenario().obstacles[0], enc.obstacles[0]
        _, v, _ = obs.state(design.crossing_time_s)
        assert np.linalg.norm(v) == pytest.approx(design.speed_mps, abs=2e-3)
        assert 1.0 <= design.speed_mps <= 6.0
        assert 1.0 <= obs.radius <= 3.0
        along = _angle_deg(v, [1.0, 0.0, 0.0])
        elevation = math.degrees(math.asin(-v[2] / np.linalg.norm(v)))
        if cls == "head_on":
            assert along >= 180.0 - 22.5
        elif cls == "crossing":
            assert 60.0 - 1e-6 <= math.degrees(math.atan2(abs(v[1]), v[0])) <= 120.0 + 1e-6
            assert abs(elevation) <= 15.0 + 1e-6
        elif cls == "overtaking":
            assert along <= 18.0
        else:
            assert 30.0 - 1e-6 <= abs(elevation) <= 70.0 + 1e-6
        assert design.maneuvering is False and not obs.maneuvers


def test_multi_threat_and_maneuvering():
    cfg = GeneratorConfig(classes=("multi_threat",), clear_fraction=0.0, n_obstacles=(2, 8))
    counts = []
    for i in range(10):
        enc = generate_encounter(np.random.default_rng([4, i]), i, cfg)
        scen = enc.scenario()
        counts.append(len(scen.obstacles))
        # the spheres are apart within 1 s of each planned crossing
        for a in range(len(scen.obstacles)):
            for b in range(a):
                oa, ob = scen.obstacles[a], scen.obstacles[b]
                ta, tb = enc.obstacles[a].crossing_time_s, enc.obstacles[b].crossing_time_s
                t = np.concatenate([np.arange(ta - 1, ta + 1, DT), np.arange(tb - 1, tb + 1, DT)])
                t = t[t >= 0]
                gap = np.linalg.norm(oa.positions(t) - ob.positions(t), axis=1) - oa.radius \
                    - ob.radius
                assert gap.min() >= 0.5 - 0.05
    assert min(counts) >= 2 and max(counts) <= 8 and len(set(counts)) >= 3

    cfg = GeneratorConfig(classes=("maneuvering",), clear_fraction=0.0)
    for i in range(6):
        enc = generate_encounter(np.random.default_rng([5, i]), i, cfg)
        obs = enc.scenario().obstacles[0]
        assert 1 <= len(obs.maneuvers) <= 3
        assert all(0.5 <= t <= enc.obstacles[0].crossing_time_s + 1.0 for t, _ in obs.maneuvers)
        assert all(np.linalg.norm(a) <= 2.0 for _, a in obs.maneuvers)
        assert "[[obstacles.maneuvers]]" in enc.toml


def test_maneuvering_fraction_and_clear_fraction():
    cfg = GeneratorConfig(classes=("crossing", "head_on"), maneuvering_fraction=1.0,
                          clear_fraction=1.0)
    encs = generate_encounters(6, 9, cfg)
    assert all(e.clear for e in encs)
    assert all(o.maneuvers for e in encs for o in e.scenario().obstacles)
    cfg = GeneratorConfig(clear_fraction=0.0)
    assert not any(e.clear for e in generate_encounters(12, 9, cfg))


def test_faults_are_written_into_the_file():
    faults = FaultConfig(range_noise_std_m=0.05, point_dropout_prob=0.1, scan_dropout_prob=0.2,
                         latency_s=0.1, clutter_points=7)
    enc = generate_encounters(1, 1, faults=faults)[0]
    p = enc.scenario().params
    assert p.sensor.range_noise_std_m == 0.05 and p.sensor.dropout_prob == 0.1
    assert p.faults.scan_dropout_prob == 0.2 and p.faults.latency_s == 0.1
    assert p.faults.clutter_points == 7
    # the encounter geometry does not depend on the faults
    plain = generate_encounters(1, 1)[0].scenario()
    np.testing.assert_array_equal(plain.obstacles[0].position, enc.scenario().obstacles[0].position)


def test_reference_encounter_has_no_obstacles():
    enc = generate_encounters(1, 2)[0]
    ref = enc.reference().scenario()
    assert ref.obstacles == ()
    np.testing.assert_array_equal(ref.goal, enc.scenario().goal)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"classes": ("zigzag",)},
        {"classes": ()},
        {"speed_mps": (5.0, 1.0)},
        {"radius_m": (0.0, 1.0)},
        {"n_obstacles": (2.5, 4)},
        {"clear_fraction": 1.5},
        {"duration_s": 0.0},
    ],
)
def test_invalid_config_is_rejected(kwargs):
    with pytest.raises(ValueError):
        GeneratorConfig(**kwargs)


def test_invalid_faults_are_rejected():
    with pytest.raises(ValueError):
        FaultConfig(scan_dropout_prob=1.0)
    with pytest.raises(ValueError):
        FaultConfig(clutter_points=2.5)
    with pytest.raises(ValueError):
        FaultConfig(latency_s=-0.1)
