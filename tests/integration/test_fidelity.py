"""The paper's timeline (issue 12): detection times, Sim I separation, the
baseline's first aiming point, and the JSON keys that carry it."""

from __future__ import annotations

import numpy as np
import pytest

from tubeavoid.scenario import load_scenario
from tubeavoid.sim import simulate

PAPER_CONE_AIM = np.array([15.5, -3.0, 3.6])  # paper Sim I, previous algorithm (Fig. 15)


@pytest.fixture(scope="module")
def sim1():
    return {alg: simulate(load_scenario("sim1"), alg).summary() for alg in ("tube", "cone")}


def test_sim1_detection_and_tube_separation_on_the_paper_timeline(sim1):
    tube = sim1["tube"]
    assert tube["obstacles"][0]["first_detected_s"] == pytest.approx(3.35, abs=0.05)
    assert tube["min_separation_m"] == pytest.approx(2.08, abs=0.3)
    assert tube["outcome"] == "goal_reached"


def test_cone_first_aiming_point_is_the_papers_and_named_in_the_json(sim1):
    av = sim1["cone"]["avoidance"]
    assert av["first_avoid_obstacle"] == 0
    aim = np.array(av["first_aiming_point"])
    assert np.linalg.norm(aim - PAPER_CONE_AIM) < 2.0
    assert av["first_avoid_s"] == pytest.approx(4.35, abs=0.05)  # the estimate is used at 4.35 s
    assert sim1["tube"]["avoidance"]["first_aiming_point"] is not None


def test_sim2_detections_on_the_paper_timeline():
    s = simulate(load_scenario("sim2"), "none", perception=False).summary()
    detected = [o["first_detected_s"] for o in s["obstacles"]]
    # obstacles in file order; the paper numbers tracks by detection (NOTES.md)
    assert sorted(detected) == pytest.approx([2.60, 3.15, 3.95], abs=0.1)
    assert s["avoidance"]["first_aiming_point"] is None
