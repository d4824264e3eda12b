"""The stale-data rule of tube-safe under a scan-dropout burst, in closed loop.

A sphere (radius 1.5 m) waits 7 m right of the path, 14 m ahead, and starts
crossing it at 3 m/s at t = 2 s. Every scan from t = 1.5 s to 4.0 s is lost.
Without the rule a law flies on the last tracks (a sphere at rest, off the
path) and into the sphere; with it, tube-safe brakes to a hold 0.3 s after the
last scan and resumes when scans return.
"""

from __future__ import annotations

import numpy as np
import pytest

from tubeavoid.avoider import Avoider
from tubeavoid.params import AllParams
from tubeavoid.vehicle.model import Hexacopter
from tubeavoid.world.lidar import lidar_scan

GOAL = np.array([30.0, 0.0, 0.0])
RADIUS = 1.5
BURST = (1.5, 4.0)


def _sphere(t: float) -> np.ndarray:
    return np.array([14.0, 7.0 - 3.0 * max(t - 2.0, 0.0), 0.0])


def _fly(algorithm: str, burst: tuple[float, float], duration_s: float = 8.0):
    prm = AllParams()
    avoider, hexa = Avoider(prm, algorithm), Hexacopter(prm.vehicle, prm.control)
    dt, every = prm.sim.dt_s, prm.sim.sensor_every_ticks
    x = hexa.hover_state(np.zeros(3)).tolist()
    desired = tuple(GOAL)
    seps, stale, speed = [], {}, {}
    for k in range(int(round(duration_s / dt))):
        t = k * dt
        p, c = np.array(x[:3]), _sphere(t)
        seps.append(np.linalg.norm(p - c) - RADIUS)
        speed[round(t, 3)] = float(np.linalg.norm(x[3:6]))
        if k % every == 0:
            lost = burst[0] <= t < burst[1]
            pts = None if lost else lidar_scan(p, c[None], np.array([RADIUS]), prm.sensor, t).points
            out = avoider.step(t, pts, p, np.array(x[3:6]), GOAL, None if lost else p)
            stale[round(t, 3)] = out.stale
            desired = tuple(out.setpoint.tolist())
        x = hexa.advance(x, desired, dt).state
    return np.array(seps), stale, speed


@pytest.mark.parametrize("algorithm", ["tube-safe", "tube"])
def test_without_the_burst_both_pass_clear(algorithm):
    seps, stale, _ = _fly(algorithm, (99.0, 99.0))
    assert not any(stale.values())
    assert seps.min() > 1.5  # tube 1.60 m, tube-safe 2.27 m measured


def test_a_scan_dropout_burst_makes_tube_safe_hold():
    seps, stale, speed = _fly("tube-safe", BURST)
    flags = [t for t, s in stale.items() if s]
    # 0.3 s after the last scan (1.45 s): stale from 1.8 s until scans return at 4.0 s.
    assert flags[0] == pytest.approx(1.8) and flags[-1] == pytest.approx(3.95)
    assert len(flags) == round((3.95 - 1.8) / 0.05) + 1
    assert speed[3.95] < 0.05  # braked to a hold (from 3.6 m/s)
    assert seps.min() > 2.0  # 4.13 m measured: the sphere crosses in front


@pytest.mark.parametrize("algorithm", ["tube", "cone", "vo", "orca"])
def test_without_the_rule_a_law_flies_on_old_tracks_into_the_sphere(algorithm):
    seps, stale, speed = _fly(algorithm, BURST)
    assert not any(stale.values())
    assert speed[3.95] > 3.0  # at cruise on the old tracks
    assert seps.min() < 0.0  # through the sphere (-1.08 m measured for each)
