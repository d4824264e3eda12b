"""The paper's two simulations flown with tube-safe: the 2 m margin is kept."""

from __future__ import annotations

import pytest

from tubeavoid.scenario import load_scenario
from tubeavoid.sim import simulate


@pytest.mark.parametrize(
    ("name", "sep_min_m", "goal_max_s"),
    [("sim1", 2.0, 11.5), ("sim2", 2.0, 11.0)],  # measured 2.69 m / 10.95 s, 2.47 m / 10.32 s
)
def test_tube_safe_keeps_the_margin_in_the_paper_simulations(name, sep_min_m, goal_max_s):
    result = simulate(load_scenario(name), "tube-safe")
    s = result.summary()
    assert s["outcome"] == "goal_reached"
    assert s["goal_time_s"] < goal_max_s
    assert s["min_separation_m"] >= sep_min_m
    for ob in s["obstacles"]:  # every obstacle, not only the nearest
        assert ob["min_separation_m"] >= sep_min_m


@pytest.mark.parametrize(
    ("name", "goal_max_s"),
    [("sim1", 10.8), ("sim2", 10.0)],  # measured 2.13 m / 10.56 s, 2.15 m / 9.71 s
)
def test_the_faster_setting_keeps_the_margin_and_arrives_sooner(name, goal_max_s):
    import dataclasses

    scen = load_scenario(name)
    fast = dataclasses.replace(scen.params.tube_safe, ranking="path", pass_horizon_s=5.0,
                               clearance_slack_m=0.1, tube_step_s=0.04)
    scen = dataclasses.replace(scen, params=dataclasses.replace(scen.params, tube_safe=fast))
    s = simulate(scen, "tube-safe").summary()
    default = simulate(load_scenario(name), "tube-safe").summary()
    assert s["outcome"] == "goal_reached"
    assert s["goal_time_s"] < min(goal_max_s, default["goal_time_s"] - 0.2)
    for ob in s["obstacles"]:
        assert ob["min_separation_m"] >= 2.0
