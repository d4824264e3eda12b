"""The paper's two simulations flown with tube-safe: the 2 m margin is kept."""

from __future__ import annotations

import pytest

from tubeavoid.scenario import load_scenario
from tubeavoid.sim import simulate


@pytest.mark.parametrize(
    ("name", "sep_min_m", "goal_max_s"),
    [("sim1", 2.0, 11.5), ("sim2", 2.0, 11.0)],  # measured 2.12 m / 10.07 s, 2.14 m / 10.06 s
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
    [("sim1", 10.5), ("sim2", 10.3)],  # measured 10.07, 10.06 s; previous defaults 10.95, 10.32 s
)
def test_the_defaults_arrive_sooner_than_the_previous_defaults(name, goal_max_s):
    import dataclasses

    scen = load_scenario(name)
    # The defaults before the early tracks: goal ranking, slack 0.4 m, no pass
    # horizon, the tube's step, usable tracks only.
    old = dataclasses.replace(scen.params.tube_safe, ranking="goal", pass_horizon_s=0.0,
                              clearance_slack_m=0.4, tube_step_s=None, track_usable_s=0.0)
    previous = simulate(
        dataclasses.replace(scen, params=dataclasses.replace(scen.params, tube_safe=old)),
        "tube-safe").summary()
    s = simulate(scen, "tube-safe").summary()
    assert s["outcome"] == "goal_reached"
    assert s["goal_time_s"] < goal_max_s
    assert previous["goal_time_s"] > s["goal_time_s"]
    for ob in s["obstacles"]:
        assert ob["min_separation_m"] >= 2.0
