"""Scenes with the ground and static structure (issue 17), flown closed loop:
free flight over the ground as fast as without it, poles and a wall passed
without collision, and the true separation from the static geometry."""

import math

import numpy as np
import pytest

from tubeavoid.scenario import scenario_from_toml
from tubeavoid.sim import simulate
from tubeavoid.world.static import Cylinder

LAWS = ("tube", "tube-safe", "cone", "vo", "orca")

FREE = """name = "free"
duration_s = 20.0
[uav]
position = [0.0, 0.0, 0.0]   # Sim I's start and goal, no obstacle
goal = [30.0, 0.0, 0.0]
"""

STREET = FREE.replace('"free"', '"street"').replace("20.0", "25.0") + """
[world]
ground_z_m = 5.0
[[static]]
type = "cylinder"            # a pole 0.3 m right of the path
base = [12.0, 0.3, 5.0]
radius = 0.3
height = 12.0
[[static]]
type = "box"                 # a wall across the path from y = -3 to 1
center = [22.0, -1.0, 0.0]
size = [0.5, 4.0, 10.0]
"""


@pytest.fixture(scope="module")
def free_times():
    return {law: simulate(scenario_from_toml(FREE), law).goal_time_s for law in LAWS}


@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("ground_z", [3.0, 5.0, 10.0])
def test_free_flight_over_the_ground(law, ground_z, free_times):
    """Issue 17's measurement: with the ground 4 m below, the tube timed out
    (306 of 401 decisions avoiding it). Now every law reaches the goal within
    0.2 s of its time without the ground (measured: the same 8.93 s)."""
    scen = scenario_from_toml(FREE + f"[world]\nground_z_m = {ground_z}\n")
    r = simulate(scen, law)
    assert r.outcome == "goal_reached"
    assert abs(r.goal_time_s - free_times[law]) <= 0.2
    s = r.summary()
    assert s["avoidance"]["avoid_decisions"] == 0
    # The separation is the true distance to the plane: the flight is level.
    assert s["static_min_separation_m"] == pytest.approx(ground_z, abs=0.05)
    assert r.static_separation == pytest.approx(ground_z - r.state[:, 2], abs=1e-12)


def test_free_flight_over_noisy_sloped_ground():
    """Range noise 0.02 m and a 3-degree slope rising across the path."""
    scen = scenario_from_toml(
        FREE + "[sensor]\nrange_noise_std_m = 0.02\n[world]\nground_z_m = 3.0\n"
        "ground_slope_deg = 3.0\nground_slope_azimuth_deg = 90.0\n"
    )
    free = simulate(scenario_from_toml(FREE), "tube").goal_time_s
    r = simulate(scen, "tube", seed=1)
    assert r.outcome == "goal_reached" and abs(r.goal_time_s - free) <= 0.2
    assert r.summary()["avoidance"]["avoid_decisions"] == 0


@pytest.mark.parametrize("law", LAWS)
def test_poles_and_a_wall_are_passed(law):
    """A pole 0.3 m beside the path and a wall across it, both standing on
    the ground 5 m below. Straight flight hits the pole at 3.8 s; every law
    flies past both and reaches the goal. Measured static separations (m,
    on 1ebff6f): tube 2.57, tube-safe 2.70 (3.02 with its previous
    defaults), cone 2.48, vo 2.48, orca 2.47."""
    scen = scenario_from_toml(STREET)
    r = simulate(scen, law)
    s = r.summary()
    assert r.outcome == "goal_reached" and not r.collided
    assert s["static_min_separation_m"] > 2.0  # beyond the 2 m margin, not only the body
    assert r.goal_time_s < 15.0
    # and it is the true distance to the nearest surface at every tick
    g, pole, wall = scen.statics
    k = np.arange(0, r.t.size, 97)
    p = r.state[k, :3]
    truth = np.min([g.signed_distance(p), pole.signed_distance(p), wall.signed_distance(p)],
                   axis=0)
    np.testing.assert_allclose(r.static_separation[k], truth, atol=1e-12)


def test_straight_flight_hits_the_pole():
    r = simulate(scenario_from_toml(STREET), "none")
    assert r.outcome == "collision"
    # The body (0.4 m) touches the pole (0.3 m, centre 0.3 m off the path)
    # when the centre is 0.4 m from the pole's surface.
    pole = scenario_from_toml(STREET).statics[1]
    assert isinstance(pole, Cylinder)
    x = r.state[-1, 0]
    assert r.static_separation[-1] < 0.4 <= r.static_separation[-2]
    assert math.hypot(12.0 - x, 0.3) - 0.3 == pytest.approx(r.static_separation[-1], abs=1e-3)
