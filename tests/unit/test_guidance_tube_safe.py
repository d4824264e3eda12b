"""tube-safe: each change against the geometry it claims, and all off = the tube."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _synthetic_clouds import scan_spheres
from hypothesis import given, settings
from hypothesis import strategies as st

from tubeavoid.avoider import Avoider, estimates_at
from tubeavoid.guidance import ObstacleEstimate, TubeParams, tube_aiming_point
from tubeavoid.guidance.registry import get_law
from tubeavoid.guidance.selection import path_clearances
from tubeavoid.guidance.tube_safe import TurnChecker, escape_direction, tube_safe_aiming_point
from tubeavoid.params import AllParams, TrackingParams, TubeSafeParams
from tubeavoid.types import TrackerOutput, TrackSnapshot

GOAL = np.array([30.0, 0.0, 0.0])
TUBE = TubeParams()
SPEED = TUBE.speed_mps
ALL_OFF = TubeSafeParams(
    clearance_slack_m=0.0, goal_path_threats=False, lead_time_s=0.0, min_lookahead_s=0.0,
    full_speed_escape=False, occlusion_coast_s=0.0, stale_scan_hold_s=0.0, turn_check=False,
    ranking="goal", pass_horizon_s=0.0, tube_step_s=None,
)  # fmt: skip


LEGACY = dict(ranking="goal", pass_horizon_s=0.0, clearance_slack_m=0.4, tube_step_s=None)
"""The previous defaults (the faster setting's switches off), pinned by the
tests written on them."""
FASTER = dict(ranking="path", pass_horizon_s=5.0, clearance_slack_m=0.1, tube_step_s=0.04)
"""The faster setting of docs/SAFETY.md, part of the defaults since the early tracks."""


def test_defaults_are_the_faster_setting_with_early_tracks():
    # On the evaluation encounters (docs/SAFETY.md) the faster setting alone
    # collided 3 times in 1000; with the early tracks, none.
    sp = TubeSafeParams()
    assert {k: getattr(sp, k) for k in FASTER} == FASTER
    assert (sp.track_usable_s, sp.young_age_s, sp.young_threat_s) == (0.5, 1.0, 1.5)
    assert sp.resolved().young_track_s == 1.0
    # Young means "not yet usable by the run's tracker": it follows its period.
    slow = TrackingParams(convergence_time_s=2.0)
    assert sp.resolved(tracking=slow).young_track_s == 2.0
    assert TubeSafeParams(young_track_s=0.8).resolved(tracking=slow).young_track_s == 0.8
    legacy = TubeSafeParams(**LEGACY)
    assert (legacy.ranking, legacy.pass_horizon_s, legacy.tube_step_s) == ("goal", 0.0, None)


def _obs(p, v=(0.0, 0.0, 0.0), a=(0.0, 0.0, 0.0), radius=3.0):
    return ObstacleEstimate(np.array(p, float), np.array(v, float), np.array(a, float), radius)


def _arrays(obstacles):
    P = np.array([o.position for o in obstacles])
    V = np.array([o.velocity for o in obstacles])
    A = np.array([o.acceleration for o in obstacles])
    R = np.array([o.radius for o in obstacles])
    return P, V, A, R


@settings(max_examples=40, deadline=None)
@given(
    st.floats(8.0, 25.0), st.floats(-4.0, 4.0), st.floats(-3.0, 3.0),
    st.floats(-3.0, 3.0), st.floats(1.5, 4.0),
)  # fmt: skip
def test_all_changes_off_is_the_paper_tube(x, y, vy, vz, radius):
    obs = [_obs((x, y, 0.0), (0.0, vy, vz), radius=radius)]
    r, v = np.zeros(3), np.array([SPEED, 0.0, 0.0])
    a = tube_aiming_point(r, v, GOAL, obs, params=TUBE)
    b = tube_safe_aiming_point(r, v, GOAL, obs, params=TUBE, safe=ALL_OFF)
    assert a.avoid == b.avoid
    if a.avoid:
        np.testing.assert_array_equal(a.aiming_point, b.aiming_point)
        assert a.fallback == b.fallback and a.n_pruned == b.n_pruned


def test_goal_path_threat_keeps_avoiding_when_velocity_points_past():
    """The vehicle flies 30 degrees left of a sphere that sits on the straight line
    to the goal: eq. (4) along its velocity sees no threat, the goal flight does."""
    obs = [_obs((12.0, 0.0, 0.0), radius=3.0)]
    r = np.zeros(3)
    v = SPEED * np.array([math.cos(math.radians(30)), -math.sin(math.radians(30)), 0.0])
    assert not tube_aiming_point(r, v, GOAL, obs, params=TUBE).avoid
    off = TubeSafeParams(goal_path_threats=False)
    assert not tube_safe_aiming_point(r, v, GOAL, obs, params=TUBE, safe=off).avoid
    d = tube_safe_aiming_point(r, v, GOAL, obs, params=TUBE, safe=TubeSafeParams())
    assert d.avoid and d.threat_indices == (0,)
    P, V, A, R = _arrays(obs)
    # the chosen flight clears r_s; flying to the goal would not
    assert path_clearances(r, GOAL[None], P, V, A, R, SPEED, 0.05)[0] <= 0.0
    assert path_clearances(r, d.aiming_point[None], P, V, A, R, SPEED, 0.05)[0] > 0.0


def test_slack_is_kept_by_the_chosen_flight_and_lookahead_sets_its_length():
    obs = [_obs((15.0, 6.0, 0.0), (0.0, -2.0, 0.0), radius=3.0)]
    r, v = np.zeros(3), np.array([SPEED, 0.0, 0.0])
    safe = TubeSafeParams(lead_time_s=0.0)
    d = tube_safe_aiming_point(r, v, GOAL, obs, params=TUBE, safe=safe)
    assert d.avoid and d.fallback is None
    P, V, A, R = _arrays(obs)
    clear = path_clearances(r, d.aiming_point[None], P, V, A, R, SPEED, 0.05)[0]
    assert clear > safe.clearance_slack_m  # r_s plus the full slack
    plain = tube_aiming_point(r, v, GOAL, obs, params=TUBE)
    plain_clear = path_clearances(r, plain.aiming_point[None], P, V, A, R, SPEED, 0.05)[0]
    assert plain_clear < clear  # the tube takes the candidate that just clears
    assert np.linalg.norm(d.aiming_point - r) >= SPEED * safe.min_lookahead_s - 1e-9


def test_pass_horizon_checks_the_flight_past_a_crossing_sphere():
    """A sphere crosses the goal line 15 m ahead at 2 m/s. Ranked by flight length
    alone, the tube-safe pick is a point on the goal line short of the sphere's
    path (11.6 m out): its flight clears r_s only because it ends there, and
    flown on for the 5 s it goes 2.6 m into r_s. With the pass horizon the
    checked and flown point lies 5 s of cruise out, that whole flight keeps the
    slack, and it is still shorter to the goal than the tube's eq. (11) pick."""
    obs = [_obs((15.0, 8.0, 0.0), (0.0, -2.0, 0.0), radius=3.0)]
    r, v = np.zeros(3), np.array([SPEED, 0.0, 0.0])
    P, V, A, R = _arrays(obs)

    def flown_on(aim, seconds):
        u = (aim - r) / np.linalg.norm(aim - r)
        return r + u * (SPEED * seconds)

    def length(aim):
        return np.linalg.norm(aim - r) + np.linalg.norm(GOAL - aim)

    base = dict(clearance_slack_m=0.4, tube_step_s=None)
    myopic = tube_safe_aiming_point(
        r, v, GOAL, obs, params=TUBE,
        safe=TubeSafeParams(ranking="path", pass_horizon_s=0.0, **base))
    assert myopic.fallback is None
    assert np.linalg.norm(myopic.aiming_point - r) < 12.0
    assert path_clearances(r, myopic.aiming_point[None], P, V, A, R, SPEED, 0.05)[0] > 0.0
    on = flown_on(myopic.aiming_point, 5.0)
    assert path_clearances(r, on[None], P, V, A, R, SPEED, 0.05)[0] < -2.0

    safe = TubeSafeParams(ranking="path", pass_horizon_s=5.0, **base)
    d = tube_safe_aiming_point(r, v, GOAL, obs, params=TUBE, safe=safe)
    assert d.fallback is None
    assert np.linalg.norm(d.aiming_point - r) == pytest.approx(SPEED * 5.0, abs=1e-9)
    clear = path_clearances(r, d.aiming_point[None], P, V, A, R, SPEED, 0.05)[0]
    assert clear > safe.clearance_slack_m  # r_s plus the full slack, over the 5 s
    goal_pick = tube_safe_aiming_point(
        r, v, GOAL, obs, params=TUBE,
        safe=TubeSafeParams(ranking="goal", pass_horizon_s=0.0, **base))
    assert length(d.aiming_point) < length(goal_pick.aiming_point) - 0.3


def test_path_ranking_is_the_flight_length_through_the_moved_candidate():
    """The compiled pass's "path" scores are |c - r0| + |g - c| of the moved
    candidates (numpy, 1e-9 m), their keys order them as ranking_keys does, and
    the eq. (11) scores of the same call without path_rank are unchanged."""
    from tubeavoid.guidance.selection import ranking_keys
    from tubeavoid.guidance.tube import _circles

    rng = np.random.default_rng(7)
    for _ in range(20):
        r0 = rng.normal(size=3)
        P = rng.uniform(-20.0, 20.0, size=(2, 3))
        V, A = rng.normal(size=(2, 3)) * 2.0, rng.normal(size=(2, 3)) * 0.3
        R = rng.uniform(1.5, 4.0, 2)
        circles = _circles(r0, P, V, A, R, rng.uniform(0.0, 6.0, 2), TUBE)
        reach = rng.uniform(0.0, 20.0)
        cand, d_s, _, keys = circles.candidates(TUBE.n_phi, GOAL, None, r0, reach, path_rank=True)
        cand, d_s, keys = cand.copy(), d_s.copy(), keys.copy()
        want = (np.linalg.norm(cand - r0[:, None], axis=0)
                + np.linalg.norm(GOAL[:, None] - cand, axis=0))
        np.testing.assert_allclose(d_s, want, rtol=0.0, atol=1e-9)
        np.testing.assert_array_equal(np.argsort(keys), np.argsort(ranking_keys(d_s, 1e-6)))
        plain, d_goal, _, _ = circles.candidates(TUBE.n_phi, GOAL, None, r0, reach)
        np.testing.assert_array_equal(plain, cand)  # the same moved points
        d_goal = d_goal.copy()  # a work array: the next call reuses it
        raw = circles.points(TUBE.n_phi).reshape(3, -1)
        np.testing.assert_allclose(d_goal, np.linalg.norm(raw - GOAL[:, None], axis=0), atol=1e-9)


def test_pass_horizon_ends_at_the_goal():
    """10 m from the goal, the 5 s horizon (18 m) is cut at the goal's distance:
    the vehicle stops there, so obstacles beyond it are not its concern."""
    goal = np.array([10.0, 0.0, 0.0])
    obs = [_obs((7.0, 4.0, 0.0), (0.0, -1.0, 0.0), radius=2.0)]
    r, v = np.zeros(3), np.array([SPEED, 0.0, 0.0])
    near = tube_safe_aiming_point(
        r, v, goal, obs, params=TUBE, safe=TubeSafeParams(ranking="path", pass_horizon_s=0.0))
    assert np.linalg.norm(near.aiming_point - r) == pytest.approx(SPEED * 1.5, abs=1e-9)
    d = tube_safe_aiming_point(
        r, v, goal, obs, params=TUBE, safe=TubeSafeParams(ranking="path", pass_horizon_s=5.0))
    assert d.avoid and d.fallback is None
    assert np.linalg.norm(d.aiming_point - r) == pytest.approx(10.0, abs=1e-9)


@pytest.mark.parametrize("value", [-0.1, 20.5, float("nan")])
def test_pass_horizon_is_validated(value):
    with pytest.raises(ValueError, match="pass_horizon_s"):
        TubeSafeParams(pass_horizon_s=value)


def test_tube_step_sets_the_sweep_of_the_tube():
    """A sphere 30 m ahead coming at 1 m/s (t1 about 5.6 s, so the whole +-5 s
    tube lies ahead): at the tube's 0.025 s there are 1 + 401 circles of 24
    candidates, at 0.05 s 1 + 201, their centres |v| t_p = 0.05 m apart along
    the obstacle's path."""
    from tubeavoid.guidance.tube import _circles

    obs = [_obs((30.0, 0.0, 0.0), (-1.0, 0.0, 0.0), radius=3.0)]
    r, v = np.zeros(3), np.array([SPEED, 0.0, 0.0])
    d = tube_safe_aiming_point(r, v, GOAL, obs, params=TUBE,
                               safe=TubeSafeParams(tube_step_s=None))
    half = tube_safe_aiming_point(r, v, GOAL, obs, params=TUBE,
                                  safe=TubeSafeParams(tube_step_s=0.05))
    assert d.candidates.shape[0] == TUBE.n_phi * 402
    assert half.candidates.shape[0] == TUBE.n_phi * 202
    P, V, A, R = _arrays(obs)
    c = _circles(r, P, V, A, R, np.array([5.6]), TUBE, 0.05)
    np.testing.assert_allclose(np.diff(c.times[1:]), 0.05, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(np.diff(c.centres[:, 1:], axis=1), axis=0), 0.05,
                               atol=1e-12)
    with pytest.raises(ValueError, match="tube_step_s"):
        TubeSafeParams(tube_step_s=0.0)


def test_slack_is_capped_by_the_current_clearance():
    """0.3 m outside r_s, a 0.4 m slack would put the vehicle inside its own
    inflated sphere; the cap keeps a decision that is not an escape."""
    obs = [_obs((3.3 + 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), radius=3.0)]
    r, v = np.zeros(3), np.array([0.5, 0.0, 0.0])
    d = tube_safe_aiming_point(r, v, GOAL, obs, params=TUBE, safe=TubeSafeParams())
    assert d.avoid and d.fallback != "escape"
    P, V, A, R = _arrays(obs)
    # the flight may not go deeper than 0.3 m - 1 cm above r_s... nor below r_s at all
    clear = path_clearances(r + 0.3 * v, d.aiming_point[None], P, V, A, R, SPEED, 0.05)[0]
    assert clear > 0.0


def test_inside_r_s_the_escape_leaves_at_cruise_along_the_best_exit():
    obs = [_obs((1.0, 0.0, 0.0), (-1.0, 0.0, 0.0), radius=3.0)]
    r, v = np.zeros(3), np.zeros(3)
    sp = TubeSafeParams()
    d = tube_safe_aiming_point(r, v, GOAL, obs, params=TUBE, safe=sp)
    assert d.fallback == "escape"
    assert np.linalg.norm(d.aiming_point - r) == pytest.approx(SPEED * sp.escape_lead_s)
    P, V, A, R = _arrays(obs)
    u, score = escape_direction(r, v, P, V, A, R, SPEED, sp)
    np.testing.assert_allclose(d.aiming_point, r + u * SPEED * sp.escape_lead_s)
    # the obstacle comes from +x: the best exit runs away from it, and beats
    # the other sampled directions by construction (checked against brute force)
    assert u[0] < -0.5
    best = -np.inf
    acc = sp.turn_accel
    for w in np.random.default_rng(0).normal(size=(100, 3)):
        w /= np.linalg.norm(w)
        best = max(best, _ramp_min_clearance(
            r, v, w, P, V, R, acc, sp.turn_delay_s, sp.escape_settle_s, sp.escape_horizon_s,
            dt=5e-3))
    assert score >= best - 0.6  # the 256-direction grid is within its spacing of any direction
    # the tube's own escape aims only 1 m beyond the surface
    old = tube_aiming_point(r, v, GOAL, obs, params=TUBE)
    assert np.linalg.norm(old.aiming_point - r) < np.linalg.norm(d.aiming_point - r)


def test_pipeline_options_coast_longer_and_hold_on_stale_scans():
    law = get_law("tube-safe")
    p = law.pipeline_params(AllParams())
    assert p.tracking.max_coast_s == TubeSafeParams().occlusion_coast_s == 2.0
    assert p.tracking.stale_scan_hold_s == TubeSafeParams().stale_scan_hold_s
    assert get_law("tube").pipeline_params(AllParams()).tracking.stale_scan_hold_s == 0.0

    goal = np.array([30.0, 0.0, 0.0])
    pos, vel = np.array([5.0, 0.0, 0.0]), np.array([3.0, 0.0, 0.0])
    for name, holds in (("tube-safe", True), ("tube", False)):
        avoider = Avoider(algorithm=name)
        avoider.step(0.0, np.zeros((0, 3)), pos, vel, goal)
        outs = [avoider.step(0.05 * k, None, pos, vel, goal) for k in range(1, 10)]
        stale = [o.stale for o in outs]
        if holds:
            # 0.3 s without a scan: the seventh lost period (t = 0.35 s) holds
            assert stale == [False] * 6 + [True] * 3
            np.testing.assert_array_equal(outs[-1].setpoint, pos)
        else:
            assert not any(stale)
            np.testing.assert_array_equal(outs[-1].setpoint, goal)
        out = avoider.step(0.5, np.zeros((0, 3)), pos, vel, goal)  # a scan again
        assert not out.stale and np.array_equal(out.setpoint, goal)


def _snapshot(track_id, first_s, filter_s, usable):
    x = np.zeros(9)
    x[0], x[3] = 10.0, -1.0
    return TrackSnapshot(id=track_id, x=x, P=np.eye(9), radius=3.0, usable=usable,
                         first_detected_s=first_s, measured_center=x[:3].copy(), n_points=50,
                         filter_start_s=filter_s)


def test_estimates_at_adds_young_tracks_by_their_filter_age():
    out = TrackerOutput(time_s=2.0, cl_case="CL5", n_clusters=3, tracks=(
        _snapshot(1, 0.0, 0.0, True),   # converged
        _snapshot(2, 1.4, 1.4, False),  # filter 0.6 s old at the scan
        _snapshot(3, 0.2, 1.7, False),  # restarted on the sphere fit 0.3 s ago
    ))  # fmt: skip
    est, ids = estimates_at(out, 2.1)
    assert ids == [1] and est[0].age_s == pytest.approx(2.1)
    est, ids = estimates_at(out, 2.1, young_after_s=0.5)
    assert ids == [1, 2]
    assert est[1].age_s == pytest.approx(0.7)
    np.testing.assert_allclose(est[1].position, [9.9, 0.0, 0.0])  # predicted 0.1 s (eq. 2)
    est, ids = estimates_at(out, 2.1, young_after_s=0.3)
    assert ids == [1, 2, 3] and est[2].age_s == pytest.approx(0.4)


def test_pipeline_hands_young_tracks_to_tube_safe_only():
    assert get_law("tube-safe").pipeline_params(AllParams()).tracking.young_tracks_after_s == 0.5
    off = AllParams(tube_safe=TubeSafeParams(track_usable_s=0.0))
    assert get_law("tube-safe").pipeline_params(off).tracking.young_tracks_after_s is None
    for name in ("tube", "vo", "cone", "orca"):
        assert get_law(name).pipeline_params(AllParams()).tracking.young_tracks_after_s is None
    # In the loop: a sphere first seen at t = 0 reaches guidance at 0.5 s, not 1 s.
    pos, vel, goal = np.zeros(3), np.array([3.0, 0.0, 0.0]), np.array([30.0, 0.0, 0.0])
    centre = np.array([[12.0, 0.0, 0.0]])
    first = {}
    for name in ("tube-safe", "tube"):
        avoider = Avoider(algorithm=name)
        for k in range(25):
            pts, _ = scan_spheres(pos, centre, np.array([1.0]))
            if avoider.step(0.05 * k, pts, pos, vel, goal).estimates:
                first[name] = round(0.05 * k, 2)
                break
    assert first == {"tube-safe": 0.5, "tube": 1.0}


def _turn_checker(r, v, cand, obstacles, accel, delay):
    P, V, A, R = _arrays(obstacles)
    return TurnChecker(
        r, cand, P, V, A, R, SPEED, 0.05, None,
        r_now=r, v_now=v, P_now=P, V_now=V, accel=accel, delay=delay,
    )


def _fly_turn(r, v, w, accel, delay, dt, n_steps):
    """The turn model by explicit integration: v held for ``delay``, then the
    velocity moved at ``accel`` towards ``w``. Yields (time, position) after
    each of ``n_steps`` steps of ``dt``."""
    x, vel = r.astype(float).copy(), v.astype(float).copy()
    for k in range(n_steps):
        if k * dt >= delay:
            gap = w - vel
            n = np.linalg.norm(gap)
            if n > 0.0:
                vel = vel + gap * min(1.0, accel * dt / n)
        x = x + vel * dt
        yield (k + 1) * dt, x


def _integrated_clearance(r, v, p, obstacles, accel, delay, dt=1e-4):
    """Clearance to static spheres of the integrated turn towards
    ``SPEED * unit(p - r)``, until the straight time plus delay plus half the turn."""
    w = (p - r) * (SPEED / np.linalg.norm(p - r))
    turn = np.linalg.norm(w - v) / accel
    horizon = np.linalg.norm(p - r) / SPEED + delay + 0.5 * turn
    return min(
        np.linalg.norm(x - o.position) - o.radius
        for _, x in _fly_turn(r, v, w, accel, delay, dt, math.ceil(horizon / dt))
        for o in obstacles
    )


def test_turn_check_follows_the_turning_flight_and_rejects_a_cut_corner():
    """Flying +x at cruise towards an aiming point 5.4 m to the right (+y): the
    straight flight from here passes 3 m from the sphere's centre at (3, 2.5),
    2 m clear of its 1 m radius, but the vehicle first carries on along +x while
    it turns (0.1 s, then 3.57 m/s^2), and that curve runs through the sphere."""
    r, v = np.zeros(3), np.array([SPEED, 0.0, 0.0])
    obs = [_obs((3.0, 2.5, 0.0), radius=1.0)]
    p = np.array([[0.0], [1.5 * SPEED], [0.0]])
    accel = 9.80665 * math.tan(math.radians(20.0))
    chk = _turn_checker(r, v, p, obs, accel, 0.1)
    straight = path_clearances(r, p.T, *_arrays(obs), SPEED, 0.05)
    assert straight[0] == pytest.approx(2.0, abs=1e-3)  # sampled every 0.18 m
    turn = chk.turn_clearances(np.array([0]))[0]
    assert turn < -0.3  # the corner of the turn is inside the sphere
    assert chk.clearance(np.array([0]))[0] == pytest.approx(turn)
    # The closed form matches an explicit integration of the same model (0.05 s samples).
    assert turn == pytest.approx(_integrated_clearance(r, v, p[:, 0], obs, accel, 0.1), abs=0.03)


def test_turn_check_changes_nothing_when_already_flying_at_the_candidate():
    """Velocity already w: the turning flight is the straight one from here."""
    obs = [_obs((6.0, 4.0, 1.0), v=(0.0, -1.0, 0.0), radius=2.0)]
    r = np.zeros(3)
    p = np.array([[8.0], [0.0], [0.0]])
    v = np.array([SPEED, 0.0, 0.0])
    chk = _turn_checker(r, v, p, obs, 3.57, 0.0)
    P, V, A, R = _arrays(obs)
    straight = path_clearances(r, p.T, P, V, A, R, SPEED, 0.05)[0]
    turn = chk.turn_clearances(np.array([0]))[0]
    assert turn == pytest.approx(straight, abs=2e-3)


def test_turn_check_steers_tube_safe_away_from_a_candidate_it_cannot_fly():
    """A sphere (r_s 2.5 m) 8 m ahead, drifting left at 1 m/s, the vehicle at
    cruise along +x. Without the turn check the chosen flight's turning path
    enters r_s (by 0.14 m with the last release's defaults, 0.03 m with
    today's); with it, the chosen one's keeps the slack (0.4 m, 0.1 m)."""
    r, v = np.zeros(3), np.array([SPEED, 0.0, 0.0])
    obs = [_obs((8.0, 0.5, 0.0), v=(0.0, -1.0, 0.0), radius=2.5)]
    accel = 9.80665 * math.tan(math.radians(20.0))
    on = tube_safe_aiming_point(r, v, GOAL, obs, params=TUBE, safe=TubeSafeParams(**LEGACY))
    off = tube_safe_aiming_point(
        r, v, GOAL, obs, params=TUBE, safe=TubeSafeParams(turn_check=False, **LEGACY))
    assert on.avoid and off.avoid and on.fallback is None and off.fallback is None

    def turn(d):
        return _turn_checker(r, v, d.aiming_point[:, None], obs, accel, 0.1).turn_clearances(
            np.array([0]))[0]

    assert turn(off) < -0.1
    assert turn(on) > 0.39
    # The defaults (0.1 m slack, ranking "path", pass horizon): the same, smaller.
    on = tube_safe_aiming_point(r, v, GOAL, obs, params=TUBE, safe=TubeSafeParams())
    off = tube_safe_aiming_point(
        r, v, GOAL, obs, params=TUBE, safe=TubeSafeParams(turn_check=False))
    assert on.fallback is None and off.fallback is None
    assert turn(off) < -0.02
    assert turn(on) > 0.099


def _ramp_min_clearance(r, v, u, P, V, R, accel, delay, t0, t1, dt=1e-3):
    """Least clearance over [t0, t1] of the turn onto ``u * SPEED``, integrated."""
    return min(
        float(np.min(np.linalg.norm(x - (P + t * V), axis=1) - R))
        for t, x in _fly_turn(r, v, u * SPEED, accel, delay, dt, int(round(t1 / dt)))
        if t >= t0 - 1e-12
    )


def test_escape_with_the_turn_model_picks_an_exit_the_vehicle_can_fly():
    """A head-on sphere closing at 8.6 m/s: the instant-turn model picks a flight
    back and to the side (it assumes the 3.6 m/s forward speed vanishes at
    once); flown as the vehicle really turns (0.1 s, then 3.57 m/s^2) that exit
    comes closer to the sphere than the exit the turn model picks."""
    r, v = np.zeros(3), np.array([SPEED, 0.0, 0.0])
    P, V = np.array([[10.0, 0.0, 0.0]]), np.array([[-5.0, 0.0, 0.0]])
    A, R = np.zeros((1, 3)), np.array([4.6])
    on = TubeSafeParams().resolved()
    off = TubeSafeParams(turn_check=False)
    u_on, _ = escape_direction(r, v, P, V, A, R, SPEED, on)
    u_off, _ = escape_direction(r, v, P, V, A, R, SPEED, off)
    assert u_off[0] < -0.5 and u_on[0] > 0.0  # back versus onward and aside
    acc = on.turn_accel_mps2
    assert acc == pytest.approx(9.80665 * math.tan(math.radians(20.0)))
    c_on = _ramp_min_clearance(r, v, u_on, P, V, R, acc, 0.1, 0.5, 2.0)
    c_off = _ramp_min_clearance(r, v, u_off, P, V, R, acc, 0.1, 0.5, 2.0)
    assert c_on > c_off + 0.5


@pytest.mark.parametrize("seed", range(6))
def test_the_compiled_walk_picks_the_first_candidate_passing_both_checks(seed):
    """first_passing with a TurnChecker: the lowest-ranked candidate whose
    straight check and turning flight both pass (brute force over all)."""
    from tubeavoid.guidance.selection import first_passing, ranking_keys

    rng = np.random.default_rng(seed)
    r, v = np.zeros(3), np.array([SPEED, rng.uniform(-1, 1), rng.uniform(-1, 1)])
    obs = [_obs(rng.uniform([6, -5, -3], [14, 5, 3]), v=rng.uniform(-2, 2, 3),
                radius=rng.uniform(1.5, 3.5)) for _ in range(3)]
    cand = np.ascontiguousarray(rng.uniform([-2, -12, -8], [18, 12, 8], (2000, 3)).T)
    P, V, A, R = _arrays(obs)
    # With owners, the walk's coarse turn probe tests the owner alone first.
    source = rng.integers(0, 3, cand.shape[1]) if seed % 2 else None
    chk = TurnChecker(r, cand, P, V, A, R, SPEED, 0.05, source,
                      r_now=r, v_now=v, P_now=P, V_now=V, accel=3.57, delay=0.1)
    keys = ranking_keys(np.linalg.norm(cand.T - GOAL, axis=1), 1e-6)
    res = first_passing(keys, chk, find_best=False)
    order = np.argsort(keys)
    both = chk.clearance(order) > 0.0
    straight_only = path_clearances(r, cand.T[order], P, V, A, R, SPEED, 0.05) > 0.0
    assert np.any(straight_only & ~both)  # the turn rejects some straight survivors
    if both.any():
        assert res.passed and res.index == order[int(np.argmax(both))]
        # The walk without the turn probe (kept for the largest-clearance
        # fallback) chooses the same candidate with the same clearance.
        full = first_passing(keys, chk, find_best=True)
        assert full.index == res.index and full.clearance == res.clearance
        assert full.n_rejected == res.n_rejected
    else:
        assert not res.passed


def test_push_out_moves_near_candidates_onto_the_lookahead_sphere_only():
    from tubeavoid.guidance.tube import pushed_out

    r0 = np.array([1.0, -2.0, 0.5])
    reach = 5.1
    rng = np.random.default_rng(3)
    d = rng.normal(size=(3, 200))
    d /= np.linalg.norm(d, axis=0)
    dist = rng.uniform(0.1, 12.0, 200)
    cand = r0[:, None] + d * dist
    cand[:, 0] = r0  # a candidate at the vehicle itself stays there
    out = np.array([pushed_out(*cand[:, i], r0, reach) for i in range(cand.shape[1])]).T
    rel = out - r0[:, None]
    lp = np.linalg.norm(rel, axis=0)
    near = dist < reach
    near[0] = False
    np.testing.assert_allclose(lp[near], reach, rtol=1e-12)
    np.testing.assert_allclose(lp[1:][~near[1:]], dist[1:][~near[1:]], rtol=1e-12)
    np.testing.assert_allclose(rel[:, 1:] / lp[1:], d[:, 1:], atol=1e-12)  # same direction
    np.testing.assert_array_equal(out[:, 0], r0)



def test_slack_levels_skip_half_only_when_no_slack_fails_too():
    """The decision equals walking the slack levels in order (full, half, none):
    half the slack is skipped only when no slack fails too (monotone radii)."""
    import tubeavoid.guidance.tube_safe as ts
    from tubeavoid.guidance.selection import first_passing
    from tubeavoid.guidance.tube import _default_tube
    from tubeavoid.types import ObstacleEstimate

    sp, prm = TubeSafeParams(**LEGACY).resolved(), _default_tube()
    keys_seen = []

    def spy(keys, checker, find_best=True):
        keys_seen.append(keys.copy())
        return first_passing(keys, checker, find_best)

    r, v, goal = np.zeros(3), np.array([3.4, 0.0, 0.0]), np.array([30.0, 0.0, 0.0])
    rng = np.random.default_rng(3)
    counts = {}
    ts.first_passing = spy
    try:
        for _ in range(400):
            obs = []
            for _ in range(rng.integers(1, 4)):
                p = rng.normal(size=3) * np.array([6, 4, 2]) + np.array([9, 0, 0])
                radius = rng.uniform(2, 4)
                dist = np.linalg.norm(p)
                if dist < radius + 0.3:
                    p = p / dist * (radius + rng.uniform(0.3, 1.0))
                obs.append(ObstacleEstimate(p, rng.normal(size=3) * 1.5, np.zeros(3), radius))
            keys_seen.clear()
            d = ts.tube_safe_aiming_point(r, v, goal, obs, safe=sp)
            if not keys_seen:
                continue  # no collision course, or an escape from inside an r_s
            P = np.array([o.position for o in obs])
            V = np.array([o.velocity for o in obs])
            A = np.array([o.acceleration for o in obs])
            R = np.array([o.radius for o in obs])
            clear_now = np.linalg.norm(r - P, axis=1) - R
            slack = np.minimum(sp.clearance_slack_m,
                               np.maximum(sp.slack_fraction * clear_now - 0.01, 0.0))  # fmt: skip
            tau = sp.lead_time_s
            r0, P0, V0 = r + v * tau, P + V * tau + 0.5 * A * tau**2, V + A * tau
            cand = np.ascontiguousarray(d.candidates.T)
            want = ("best_exit", None, None)
            for f, name in ((1.0, None), (0.5, "half_slack"), (0.0, "no_slack")):
                chk = ts.TurnChecker(r0, cand, P0, V0, A, R + f * slack, prm.speed_mps,
                                     prm.detect_step, d.candidate_source, r_now=r, v_now=v,
                                     P_now=P, V_now=V, accel=sp.turn_accel,
                                     delay=sp.turn_delay_s)  # fmt: skip
                res = first_passing(keys_seen[0], chk, find_best=False)
                if res.passed:
                    want = (name, cand[:, res.index], res.n_rejected)
                    break
            got = None if d.fallback == "los_normal" else d.fallback
            counts[want[0]] = counts.get(want[0], 0) + 1
            assert got == want[0]
            if want[1] is not None:
                np.testing.assert_array_equal(d.aiming_point, want[1])
                assert d.n_pruned == want[2]
    finally:
        ts.first_passing = first_passing
    # The encounters exercise every branch of the level logic.
    assert counts.get("half_slack", 0) >= 3 and counts.get("no_slack", 0) >= 3
    assert counts.get("best_exit", 0) >= 3 and counts.get(None, 0) >= 50


@pytest.mark.parametrize("seed", range(4))
def test_fallback_with_a_turn_model_takes_the_largest_exact_clearance(seed):
    """No candidate passes, and the fallback may rank them (find_best): the
    choice is the largest clearance of TurnChecker.clearance (straight, and
    the turn where the straight check passes), ties to the lowest key, also
    for candidates that pass straight and fail only on the turn."""
    from tubeavoid.guidance.selection import first_passing, ranking_keys
    from tubeavoid.guidance.tube_safe import TurnChecker

    rng = np.random.default_rng(seed)
    found = 0
    for _ in range(30):
        n_obs = int(rng.integers(1, 4))
        P = rng.uniform([6.0, -6.0, -2.0], [16.0, 6.0, 2.0], (n_obs, 3))
        V = rng.normal(size=(n_obs, 3))
        A = np.zeros((n_obs, 3))
        R = rng.uniform(3.0, 7.0, n_obs)
        r, v = np.zeros(3), np.array([3.4, 0.0, 0.0])
        if np.any(np.linalg.norm(P - r, axis=1) <= R):
            continue
        cand = rng.uniform([2.0, -15.0, -6.0], [25.0, 15.0, 6.0], (400, 3)).T.copy()
        keys = ranking_keys(np.linalg.norm(cand - np.array([[30.0], [0.0], [0.0]]), axis=0), 1e-6)
        chk = TurnChecker(r, cand, P, V, A, R, 3.4, 0.05, None, r_now=r, v_now=v, P_now=P,
                          V_now=V, accel=0.5, delay=1.0)  # fmt: skip
        res = first_passing(keys, chk, find_best=True)
        clear = chk.clearance(np.arange(cand.shape[1]))
        if res.passed:
            assert clear[res.index] > 0.0
            continue
        straight_only = np.flatnonzero(
            (super(TurnChecker, chk).clearance(np.arange(cand.shape[1])) > 0.0) & (clear <= 0.0))
        found += straight_only.size > 0
        near = np.flatnonzero(clear >= clear.max() - 1e-9)
        best = int(near[np.argmin(keys[near])])
        assert res.index == best and res.clearance == clear[best]
    assert found >= 3  # cases where only the turn rejects some candidates


def _young(o, age_s):
    return ObstacleEstimate(o.position, o.velocity, o.acceleration, o.radius, age_s=age_s)


def test_a_young_track_threatens_only_when_its_contact_is_near():
    """A sphere at rest on the goal line: contact (eq. 4, r_s 3 m) at
    (12 - 3) / 3.4 = 2.6 s, beyond the 1.5 s a young track's course is trusted
    for; at 6 m ahead, 0.9 s, within it. A converged track is a threat either way."""
    r, v = np.zeros(3), np.array([SPEED, 0.0, 0.0])
    sp = TubeSafeParams()
    far, near = _obs((12.0, 0.0, 0.0)), _obs((6.0, 0.0, 0.0))
    assert tube_safe_aiming_point(r, v, GOAL, [far], params=TUBE, safe=sp).avoid
    assert not tube_safe_aiming_point(r, v, GOAL, [_young(far, 0.6)], params=TUBE, safe=sp).avoid
    d = tube_safe_aiming_point(r, v, GOAL, [_young(near, 0.6)], params=TUBE, safe=sp)
    assert d.avoid and d.threat_indices == (0,) and 0.0 < d.t1[0] <= sp.young_threat_s
    # Old enough (young_track_s), or the rule off: the far sphere is a threat.
    assert tube_safe_aiming_point(r, v, GOAL, [_young(far, 1.0)], params=TUBE, safe=sp).avoid
    off = TubeSafeParams(young_threat_s=0.0)
    assert tube_safe_aiming_point(r, v, GOAL, [_young(far, 0.6)], params=TUBE, safe=off).avoid


def test_a_young_track_that_is_no_threat_still_prunes_candidates():
    """A converged threat ahead; a young sphere at rest where the choice without
    it would fly. The young one is no threat (not on the flight to the goal),
    but the flight chosen with it clears its r_s."""
    r, v = np.zeros(3), np.array([SPEED, 0.0, 0.0])
    sp = TubeSafeParams()
    threat = _obs((15.0, 0.0, 0.0), (0.0, 0.0, 0.0), radius=3.0)
    d1 = tube_safe_aiming_point(r, v, GOAL, [threat], params=TUBE, safe=sp)
    assert d1.avoid and d1.threat_indices == (0,)
    young = _young(_obs(tuple(d1.aiming_point), radius=2.5), 0.6)
    d2 = tube_safe_aiming_point(r, v, GOAL, [threat, young], params=TUBE, safe=sp)
    assert d2.avoid and d2.threat_indices == (0,)
    P, V, A, R = _arrays([young])
    assert path_clearances(r, d1.aiming_point[None], P, V, A, R, SPEED, 0.05)[0] <= 0.0
    assert path_clearances(r, d2.aiming_point[None], P, V, A, R, SPEED, 0.05)[0] > 0.0
