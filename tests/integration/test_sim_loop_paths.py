"""The loop's fast paths change nothing: its compiled blocks of vehicle ticks
against the public functions (states, and the tick a run ends at), and the
world-only mode against the full loop."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from tubeavoid.scenario import load_scenario, scenario_from_dict
from tubeavoid.sim import simulate
from tubeavoid.vehicle import hover_state, position_control, rk4_step


def test_loop_vehicle_path_equals_public_controller_and_rk4():
    """Obstacle-free 30 m flight: the loop's state at every tick is the one the
    public position_control + rk4_step give, bit for bit."""
    scen = scenario_from_dict(
        {"name": "free", "duration_s": 3.0, "uav": {"position": [0, 0, 0], "goal": [30, 0, 0]}}
    )
    res = simulate(scen, "none")
    p = scen.params
    x = hover_state(np.zeros(3), math.radians(p.control.yaw_deg), p.vehicle)
    goal = np.array([30.0, 0.0, 0.0])
    for k in range(res.t.size):
        assert np.array_equal(res.state[k], x), f"tick {k}"
        cmd = position_control(x, goal, p.control, p.vehicle)
        assert np.array_equal(res.attitude_cmd[k], cmd.attitude_cmd), f"tick {k}"
        x = rk4_step(x, cmd.rotor_speed_cmd, p.sim.dt_s, p.vehicle)
    assert res.t.size == int(round(3.0 / p.sim.dt_s)) + 1


@pytest.fixture(scope="module")
def faulty_sim2():
    """Sim II with range noise, point and scan dropout, latency and clutter."""
    s = load_scenario("sim2")
    params = dataclasses.replace(
        s.params,
        sensor=dataclasses.replace(s.params.sensor, range_noise_std_m=0.02, dropout_prob=0.1),
        faults=dataclasses.replace(
            s.params.faults, scan_dropout_prob=0.1, latency_s=0.1, clutter_points=50
        ),
    )
    return dataclasses.replace(s, params=params)


def test_world_only_run_is_the_full_loop_without_tracks(faulty_sim2):
    full = simulate(faulty_sim2, "none", seed=7)
    world = simulate(faulty_sim2, "none", seed=7, perception=False)
    assert np.array_equal(world.state, full.state)
    assert np.array_equal(world.separation, full.separation)
    assert np.array_equal(world.scan_points_per_obstacle, full.scan_points_per_obstacle)
    assert np.array_equal(world.scan_lost, full.scan_lost)
    assert world.outcome == full.outcome
    assert world.first_detected_s() == full.first_detected_s()
    assert all(t is not None for t in world.first_detected_s())
    assert full.track_id.size > 0 and full.step_t.size > 0
    assert world.track_id.size == 0 and world.step_t.size == 0


@pytest.mark.parametrize("algorithm", ["tube", "cone"])
def test_world_only_needs_the_straight_flight(algorithm):
    with pytest.raises(ValueError, match="perception=False"):
        simulate(load_scenario("sim1"), algorithm, perception=False)


def test_a_noisy_run_without_seed_reports_the_seed_that_repeats_it(faulty_sim2):
    short = dataclasses.replace(faulty_sim2, duration_s=4.0)
    first = simulate(short, "tube")
    assert isinstance(first.seed, int) and first.summary()["seed"] == first.seed
    again = simulate(short, "tube", seed=first.seed)
    assert np.array_equal(first.state, again.state)
    assert np.array_equal(first.scan_n_points, again.scan_n_points)
    assert np.array_equal(first.scan_lost, again.scan_lost) and first.scan_n_points.max() > 0
    other = simulate(short, "tube")
    assert other.seed != first.seed
    assert not np.array_equal(other.scan_n_points, first.scan_n_points)
    # a run that draws no random numbers keeps "seed": null
    assert simulate(dataclasses.replace(load_scenario("sim1"), duration_s=0.5), "none").seed is None


def test_many_far_obstacles_take_the_array_path_with_the_same_result():
    """Beyond 16 obstacles the collision test runs on arrays: 30 far spheres
    fly the same path as one of them alone."""
    data = {
        "name": "many", "duration_s": 12.0,
        "uav": {"position": [0, 0, 0], "goal": [30, 0, 0]},
        "obstacles": [{"radius": 1.0, "position": [500.0 + 10 * i, 500.0, 0.0]}
                      for i in range(30)],
    }  # fmt: skip
    many = simulate(scenario_from_dict(data), "tube")
    few = simulate(scenario_from_dict({**data, "obstacles": data["obstacles"][:1]}), "tube")
    assert many.outcome == few.outcome == "goal_reached"
    assert np.array_equal(many.state, few.state)
    assert many.obstacle_centers.shape == (many.t.size, 30, 3)
    np.testing.assert_allclose(many.separation.min(axis=0)[:1], few.separation.min(axis=0))


def _sphere_separation(res) -> np.ndarray:
    """Per-tick separation to sphere 0 in the loop's arithmetic, m."""
    d = res.obstacle_centers[:, 0, :] - res.state[:, 0:3]
    return np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2]) - res.radii[0]


def test_collision_and_goal_ticks_are_the_first_per_tick_events_at_every_phase():
    """The loop flies a scan period per compiled call: a collision or the goal
    between two scans still ends the run at the first tick it happens, at any
    phase of the 10-tick period, with the logs cut there."""
    phases_hit, phases_goal = set(), set()
    for j in range(12):
        scen = scenario_from_dict({
            "name": "hit", "duration_s": 12.0, "uav": {"position": [0, 0, 0], "goal": [30, 0, 0]},
            "obstacles": [{"radius": 1.0, "position": [15.0 + 0.0173 * j, 0.0, 0.0]}],
        })  # fmt: skip
        res = simulate(scen, "none", perception=False)
        sep = _sphere_separation(res)
        body, n = res.body_radius_m, res.t.size
        assert res.outcome == "collision" and sep[-1] < body and np.all(sep[:-1] >= body)
        assert res.collision_time_s == (n - 1) * scen.params.sim.dt_s
        assert res.desired.shape == res.attitude_cmd.shape == (n, 3)
        phases_hit.add((n - 1) % scen.params.sim.sensor_every_ticks)

        free = scenario_from_dict({
            "name": "free", "duration_s": 14.0,
            "uav": {"position": [0, 0, 0], "goal": [30.0 + 0.0171 * j, 0, 0]},
        })  # fmt: skip
        res = simulate(free, "none", perception=False)
        dist = np.linalg.norm(res.state[:, 0:3] - res.goal, axis=1)
        tol = free.params.sim.goal_tolerance_m
        assert res.outcome == "goal_reached" and dist[-1] <= tol and np.all(dist[:-1] > tol)
        assert res.goal_time_s == (res.t.size - 1) * free.params.sim.dt_s
        phases_goal.add((res.t.size - 1) % free.params.sim.sensor_every_ticks)
    assert len(phases_hit) >= 6 and 0 in phases_hit | phases_goal
    assert len(phases_goal) >= 6


def test_moving_box_collision_is_tested_every_tick_as_before():
    """A lorry driving across the path: the static separation log is, bit for
    bit, the per-tick distance to the box placed at each tick, and the run
    ends at the first tick below the body radius."""
    from tubeavoid.scenario import scenario_from_toml
    from tubeavoid.world.static import static_separation, statics_at

    scen = scenario_from_toml(
        'name = "lorry"\nduration_s = 20.0\n[uav]\nposition = [0.0, 0.0, 0.0]\n'
        "goal = [30.0, 0.0, 0.0]\n[world]\nground_z_m = 5.0\n[[static]]\n"
        'type = "box"\ncenter = [14.0, 14.0, 2.0]\nsize = [10.0, 2.5, 5.0]\n'
        "velocity = [0.0, -3.0, 0.0]\n"
    )
    res = simulate(scen, "none")
    dt = scen.params.sim.dt_s
    truth = np.array([static_separation(p, statics_at(scen.statics, k * dt))
                      for k, p in enumerate(res.state[:, 0:3])])  # fmt: skip
    assert np.array_equal(res.static_separation, truth)
    body = res.body_radius_m
    assert res.outcome == "collision" and truth[-1] < body and np.all(truth[:-1] >= body)
    assert res.collision_time_s == (res.t.size - 1) * dt
    assert (res.t.size - 1) % scen.params.sim.sensor_every_ticks != 0  # between two scans
