"""The reachability bound against closed form: straight at a sphere ahead."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tubeavoid.params import GRAVITY_MPS2, ControllerParams
from tubeavoid.reproduce.reach import closest_reachable_separation
from tubeavoid.scenario import scenario_from_dict
from tubeavoid.sim import simulate


def test_the_best_flight_runs_straight_at_the_sphere_at_the_tilt_limit():
    scen = scenario_from_dict({
        "name": "ahead", "duration_s": 3.0,
        "uav": {"position": [0, 0, 0], "goal": [60, 0, 0]},
        "obstacles": [{"radius": 2.0, "position": [30.0, 0.0, 0.0]}],
    })  # fmt: skip
    run = simulate(scen, "none", perception=False)
    t0, t1 = 0.5, 2.5
    k0 = int(round(t0 / run.dt))
    x0, v0 = run.state[k0, 0], run.state[k0, 3]
    c = ControllerParams()
    a = GRAVITY_MPS2 * math.tan(math.radians(c.max_tilt_deg))
    t_cap = (c.cruise_speed_mps - v0) / a  # accelerate to cruise, then hold it
    T = t1 - t0
    s = v0 * t_cap + 0.5 * a * t_cap**2 + c.cruise_speed_mps * (T - t_cap)
    expected = (30.0 - (x0 + s)) - 2.0
    sep, when = closest_reachable_separation(run, t0, t1)
    assert when == pytest.approx(t1)
    # Euler steps of 5 ms and a direction grid 2 degrees from +x: a few cm
    assert sep == pytest.approx(expected, abs=0.05)
    assert sep < float(np.min(run.separation[: int(round(t1 / run.dt)) + 1]))
