"""3-D velocity-obstacle sampler: admissible set against brute force, closed-form
geometry, dynamic feasibility, fallbacks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tubeavoid.guidance.vo import (
    candidate_velocities,
    fibonacci_directions,
    preferred_velocity,
    velocity_slack,
    vo_aiming_point,
)
from tubeavoid.params import GRAVITY_MPS2, VOParams
from tubeavoid.types import ObstacleEstimate

SMALL = VOParams(n_directions=100, speed_fractions=(0.5, 1.0)).resolved()
"""Coarse sampling for the brute-force comparisons (202 candidates)."""


def _obs(p, v=(0.0, 0.0, 0.0), a=(0.0, 0.0, 0.0), radius=3.0):
    return ObstacleEstimate(np.array(p, float), np.array(v, float), np.array(a, float), radius)


def _brute_slack(r, velocities, obstacles, horizon, step):
    """Straightforward loops: each candidate, each obstacle, each time sample."""
    n_t = int(math.floor(horizon / step + 1e-9))
    slack, binding = [], []
    for v in velocities:
        worst, who = math.inf, -1
        for j, ob in enumerate(obstacles):
            p, w, a, rad = ob.position, ob.velocity, ob.acceleration, ob.radius
            c0 = math.dist(r, p) - rad
            least = math.inf
            for k in range(n_t + 1):
                t = k * step
                uav = [r[i] + t * v[i] for i in range(3)]
                centre = [p[i] + t * w[i] + 0.5 * t * t * a[i] for i in range(3)]
                least = min(least, math.dist(uav, centre) - rad)
            s = least - min(0.0, c0)
            if s < worst:
                worst, who = s, j
        slack.append(worst)
        binding.append(who)
    return np.array(slack), np.array(binding)


def _random_case(rng):
    r = rng.uniform(-5.0, 5.0, 3)
    v = rng.normal(size=3)
    v *= rng.uniform(0.0, 3.4) / np.linalg.norm(v)
    goal = r + rng.uniform(-40.0, 40.0, 3)
    obstacles = []
    for _ in range(int(rng.integers(1, 5))):
        rad = rng.uniform(2.5, 5.0)
        offset = rng.normal(size=3)
        # A few obstacles with the UAV already inside r_s.
        dist = rng.uniform(0.5, 0.95) * rad if rng.random() < 0.15 else rng.uniform(3.0, 15.0)
        offset *= dist / np.linalg.norm(offset)
        vel = rng.uniform(-4.0, 4.0, 3)
        if rng.random() < 0.7:  # mostly coming at the UAV
            vel = -offset / np.linalg.norm(offset) * rng.uniform(0.5, 4.0) + rng.normal(size=3)
        obstacles.append(_obs(r + offset, vel, rng.uniform(-1.0, 1.0, 3) / math.sqrt(3), rad))
    return r, v, goal, obstacles


def _reach(prm):
    return GRAVITY_MPS2 * math.tan(math.radians(prm.max_tilt_deg)) * prm.reaction_time_s


def test_fibonacci_directions_cover_the_sphere():
    """Unit vectors; every direction within the mean spacing sqrt(4 pi / N)
    of a sample (the resolution used by the closed-form test below)."""
    n = VOParams().n_directions
    dirs = fibonacci_directions(n)
    assert dirs.shape == (n, 3)
    assert np.allclose(np.linalg.norm(dirs, axis=1), 1.0)
    assert np.allclose(dirs.mean(axis=0), 0.0, atol=1e-3)
    probe = np.random.default_rng(0).normal(size=(20000, 3))
    probe /= np.linalg.norm(probe, axis=1)[:, None]
    worst = np.arccos(np.clip((probe @ dirs.T).max(axis=1), -1, 1)).max()
    assert worst <= math.sqrt(4 * math.pi / n)


def test_preferred_velocity_slows_like_the_position_loop():
    r, g = np.zeros(3), np.array([0.0, 30.0, 0.0])
    assert np.allclose(preferred_velocity(r, g, 3.4, 1.2), [0.0, 3.4, 0.0])
    assert np.allclose(preferred_velocity(r, np.array([0.0, 0.0, -2.0]), 3.4, 1.2),
                       [0.0, 0.0, -2.4])
    assert np.array_equal(preferred_velocity(r, r, 3.4, 1.2), np.zeros(3))


def test_slack_matches_brute_force_on_random_cases():
    """velocity_slack (vectorised over candidates x times x obstacles) gives the
    brute-force slack and binding obstacle for every candidate."""
    rng = np.random.default_rng(11)
    prm = SMALL
    n_inside = 0
    for _ in range(15):
        r, v, goal, obstacles = _random_case(rng)
        n_inside += any(np.linalg.norm(r - o.position) < o.radius for o in obstacles)
        vels = candidate_velocities(preferred_velocity(r, goal, 3.4, 1.2), prm)
        P = np.array([o.position for o in obstacles])
        V = np.array([o.velocity for o in obstacles])
        A = np.array([o.acceleration for o in obstacles])
        R = np.array([o.radius for o in obstacles])
        slack, binding = velocity_slack(r, vels, P, V, A, R, prm.time_horizon_s, prm.time_step_s)
        b_slack, b_binding = _brute_slack(r, vels, obstacles, prm.time_horizon_s,
                                          prm.time_step_s)
        assert np.allclose(slack, b_slack, rtol=0.0, atol=1e-9)
        clear = np.abs(b_slack) > 1e-9
        assert np.array_equal(slack[clear] >= 0.0, b_slack[clear] >= 0.0)
        assert np.array_equal(binding, b_binding)
    assert n_inside >= 2


def test_decision_against_brute_force_on_random_cases():
    """Reachable set, admissible set, n_pruned, the choice and its binding
    obstacle, all recomputed by brute force from the decision's candidates."""
    rng = np.random.default_rng(12)
    prm = SMALL
    n_decisions = 0
    while n_decisions < 25:
        r, v, goal, obstacles = _random_case(rng)
        dec = vo_aiming_point(r, v, goal, obstacles, params=prm)
        if not dec.avoid:
            continue
        n_decisions += 1
        v_pref = preferred_velocity(r, goal, prm.v_pref_mps, prm.goal_gain_per_s)
        every = candidate_velocities(v_pref, prm)
        reachable = np.linalg.norm(every - v, axis=1) <= _reach(prm) + 1e-9
        vels = (dec.candidates - r) / prm.lead_time_s
        assert np.allclose(vels, every[reachable], atol=1e-9)
        b_slack, b_binding = _brute_slack(r, vels, obstacles, prm.time_horizon_s,
                                          prm.time_step_s)
        admissible = b_slack >= 0.0
        assert dec.n_pruned == int((~admissible).sum())
        assert np.array_equal(dec.candidate_source, b_binding)
        if admissible.any():
            cost = np.where(admissible, np.linalg.norm(vels - v_pref, axis=1), np.inf)
            assert dec.fallback is None
            assert cost[dec.chosen_index] <= cost.min() + 1e-9
        else:
            assert dec.fallback == "max_slack"
            assert b_slack[dec.chosen_index] >= b_slack.max() - 1e-9
        assert dec.source_index == b_binding[dec.chosen_index]
        assert np.allclose(dec.aiming_point, r + prm.lead_time_s * vels[dec.chosen_index])


@pytest.mark.parametrize("d, r_s", [(8.0, 4.0), (10.0, 3.0), (7.0, 2.5), (9.0, 4.5)])
def test_static_obstacle_ahead_is_passed_on_the_tangent(d, r_s):
    """A static sphere on the way to the goal, flying at it at cruise speed V.
    Closed form: the admissible velocities closest to v_pref lie on the
    tangent cone of half-angle theta = asin(r_s / d) around the line of sight
    (the continuous optimum is v_pref projected on it: angle theta, speed
    V cos theta, distance V sin theta from v_pref). Sampled: the chosen
    direction is tangent to within the sampling resolution (one covering
    radius <= sqrt(4 pi / N) of the Fibonacci sphere), its speed is the
    sampled speed nearest to V cos(angle), and it cannot beat the continuous
    optimum."""
    prm = VOParams().resolved()
    r = np.array([2.0, -1.0, -6.0])
    los = np.array([1.0, 0.4, 0.2]) / np.linalg.norm([1.0, 0.4, 0.2])
    v_pref = prm.v_pref_mps * los
    dec = vo_aiming_point(r, v_pref, r + 50.0 * los, [_obs(r + d * los, radius=r_s)],
                          params=prm)
    assert dec.avoid and dec.fallback is None and dec.source_index == 0
    v = (dec.aiming_point - r) / prm.lead_time_s
    speed = float(np.linalg.norm(v))
    angle = math.acos(float(np.clip(v @ los / speed, -1.0, 1.0)))
    theta = math.asin(r_s / d)
    assert theta - 1e-3 <= angle <= theta + math.sqrt(4 * math.pi / prm.n_directions)
    assert angle - theta < math.radians(2.0)  # in practice far finer than the spacing
    speeds = np.array(prm.speed_fractions) * prm.v_pref_mps
    nearest = speeds[np.argmin(np.abs(speeds - prm.v_pref_mps * math.cos(angle)))]
    assert speed == pytest.approx(nearest, rel=1e-12)
    assert np.linalg.norm(v - v_pref) >= prm.v_pref_mps * math.sin(theta) - 1e-9


def test_preferred_velocity_kept_when_safe_over_the_horizon():
    """A threat by eq. (4) (20 s) that the 5 s flights do not reach: the
    preferred velocity itself (row 0) is admissible and chosen."""
    prm = VOParams().resolved()
    dec = vo_aiming_point(np.zeros(3), np.array([3.4, 0.0, 0.0]), np.array([60.0, 0, 0]),
                          [_obs([40.0, 0.0, 0.0], radius=3.0)], params=prm)
    assert dec.avoid and dec.t1[0] > prm.time_horizon_s
    assert dec.chosen_index == 0
    assert np.allclose(dec.aiming_point, [prm.v_pref_mps * prm.lead_time_s, 0.0, 0.0])


def test_only_reachable_velocities_are_candidates():
    """Flying north at cruise with the goal behind: turning back (|dv| = 6.8 m/s)
    is out of reach (a_max Dt = g tan 20 deg x 1 s = 3.57 m/s); the choice is
    the reachable velocity closest to the preferred one."""
    prm = VOParams().resolved()
    v_now = np.array([3.4, 0.0, 0.0])
    goal = np.array([-30.0, 0.0, 0.0])
    dec = vo_aiming_point(np.zeros(3), v_now, goal, [_obs([8.0, 0.0, 0.0], radius=3.0)],
                          params=prm)
    assert dec.avoid
    vels = dec.candidates / prm.lead_time_s
    assert _reach(prm) == pytest.approx(3.569, abs=1e-3)
    assert np.all(np.linalg.norm(vels - v_now, axis=1) <= _reach(prm) + 1e-9)
    every = candidate_velocities(preferred_velocity(np.zeros(3), goal, 3.4, 1.2), prm)
    assert vels.shape[0] == int((np.linalg.norm(every - v_now, axis=1) <= _reach(prm)).sum())
    assert vels.shape[0] < every.shape[0] // 2
    v = dec.aiming_point / prm.lead_time_s
    assert np.linalg.norm(v - v_now) <= _reach(prm) + 1e-9
    assert v[0] < 0.5  # it brakes hard (hover is reachable: |0 - v_now| = 3.4)


def test_inside_a_sphere_never_goes_deeper():
    """Already inside a static r_s: admissible velocities keep the clearance at
    least the current one, so the choice leads out (or along), not in."""
    prm = VOParams().resolved()
    centre = np.array([4.0, 0.0, 0.0])
    r = np.array([2.0, 0.5, 0.0])
    dec = vo_aiming_point(r, np.array([3.0, 0.0, 0.0]), np.array([30.0, 0, 0]),
                          [_obs(centre, radius=3.0)], params=prm)
    assert dec.avoid and dec.fallback is None
    v = (dec.aiming_point - r) / prm.lead_time_s
    c0 = np.linalg.norm(r - centre) - 3.0
    slack, _ = _brute_slack(r, v[None], [_obs(centre, radius=3.0)], prm.time_horizon_s,
                            prm.time_step_s)
    assert slack[0] >= 0.0
    assert (r - centre) @ v >= 0.0
    t = np.arange(0, 101) * 0.05
    assert np.all(np.linalg.norm(r + t[:, None] * v - centre, axis=1) - 3.0 >= c0 - 1e-12)


def test_no_admissible_velocity_takes_the_most_slack():
    """A large sphere rushing head-on at 10 m/s: no reachable flight avoids it,
    so the one with the most slack is taken (fallback "max_slack")."""
    prm = SMALL
    r, v = np.zeros(3), np.array([3.4, 0.0, 0.0])
    obstacles = [_obs([9.0, 0.0, 0.0], v=(-10.0, 0.0, 0.0), radius=5.0)]
    dec = vo_aiming_point(r, v, np.array([30.0, 0, 0]), obstacles, params=prm)
    assert dec.fallback == "max_slack"
    vels = (dec.candidates - r) / prm.lead_time_s
    slack, _ = _brute_slack(r, vels, obstacles, prm.time_horizon_s, prm.time_step_s)
    assert slack.max() < 0.0 and dec.n_pruned == vels.shape[0]
    assert slack[dec.chosen_index] == pytest.approx(slack.max(), abs=1e-9)


def test_no_threat_means_no_avoidance():
    dec = vo_aiming_point(np.zeros(3), np.array([3.4, 0.0, 0.0]), np.array([30.0, 0, 0]),
                          [_obs([10.0, 8.0, 0.0], radius=3.0)])
    assert not dec.avoid and dec.aiming_point is None
    assert not vo_aiming_point(np.zeros(3), np.zeros(3), np.ones(3), []).avoid


def test_params_validate():
    with pytest.raises(ValueError, match="speed_fractions"):
        VOParams(speed_fractions=(0.5, 1.5))
    with pytest.raises(ValueError, match="n_directions"):
        VOParams(n_directions=10.5)
    with pytest.raises(ValueError, match="max_tilt_deg"):
        VOParams(max_tilt_deg=0.0)
