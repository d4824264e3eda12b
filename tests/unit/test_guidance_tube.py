"""Bounding-tube guidance: geometry of eqs. (5)-(10) and the tube, pruning (12)-(14),
multi-obstacle pooling, the documented degenerate cases."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tubeavoid.guidance import (
    ObstacleEstimate,
    TubeParams,
    first_collision_times,
    nominal_circle,
    tube_aiming_point,
    tube_candidates,
)
from tubeavoid.guidance.tube import D_S_QUANTUM_M

UAV_SPEED = TubeParams().speed_mps  # the default v_avg: the cruise speed
GOAL = np.array([30.0, 0.0, 0.0])


def _obs(p, v=(0.0, 0.0, 0.0), a=(0.0, 0.0, 0.0), radius=3.0):
    return ObstacleEstimate(np.array(p, float), np.array(v, float), np.array(a, float), radius)


def _brute_clearance(r, p, obstacles, v_avg=UAV_SPEED, step=0.05):
    """Eqs. (12)-(14) written out: min over samples and obstacles of distance - r_s."""
    lp = np.linalg.norm(p - r)  # eq. (12)
    t_go = lp / v_avg  # eq. (13)
    vp = v_avg * (p - r) / lp if lp > 0 else np.zeros(3)  # eq. (14)
    ts = np.append(np.arange(int(np.floor(t_go / step)) + 1) * step, t_go)
    worst = np.inf
    for ob in obstacles:
        uav = r + ts[:, None] * vp
        obst = ob.position + ts[:, None] * ob.velocity + 0.5 * ts[:, None] ** 2 * ob.acceleration
        worst = min(worst, float(np.min(np.linalg.norm(uav - obst, axis=1)) - ob.radius))
    return worst


def _segment_distance(points, a, b):
    ab = b - a
    s = np.clip(((points - a) @ ab) / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(points - (a + s[:, None] * ab), axis=1)


def _random_encounter(rng, n_obstacles, accelerate=True):
    """Obstacles timed to cross the straight path of a UAV flying +x (NED, SI)."""
    r = np.zeros(3)
    v = np.array([UAV_SPEED, 0.0, 0.0])
    obs = []
    while len(obs) < n_obstacles:
        x_cross = rng.uniform(8.0, 20.0)
        t_cross = x_cross / UAV_SPEED
        speed = rng.uniform(2.0, 5.0)
        az = rng.uniform(0.0, 2.0 * np.pi)
        direction = np.array([rng.uniform(-0.5, 0.5), np.cos(az), np.sin(az)])
        direction /= np.linalg.norm(direction)
        radius = rng.uniform(2.5, 5.0)
        acc = rng.uniform(-0.6, 0.6, size=3) if accelerate else np.zeros(3)
        vel0 = speed * direction - acc * t_cross
        miss = rng.uniform(-0.5, 0.5, size=3) * radius
        p0 = np.array([x_cross, 0.0, 0.0]) + miss - vel0 * t_cross - 0.5 * acc * t_cross**2
        if 8.0 <= np.linalg.norm(p0) <= 20.0:
            obs.append(ObstacleEstimate(p0, vel0, acc, radius))
    return r, v, obs


def test_nominal_circle_follows_eqs_5_to_10():
    r = np.array([1.0, -0.5, 0.2])
    p, v, a = np.array([14.0, 6.0, -3.0]), np.array([-0.5, -2.0, 0.7]), np.array([0.3, 0.2, -0.4])
    radius, t1, prm = 3.5, 2.35, TubeParams(n_phi=36)
    cs = nominal_circle(r, p, v, a, radius, t1, prm)
    b = p + t1 * v + 0.5 * t1**2 * a  # B', eq. (2)
    vt1 = v + t1 * a  # eq. (7)
    n = vt1 / np.linalg.norm(vt1)
    r_a = (r - b) / np.linalg.norm(r - b)  # eq. (5)
    eta = np.arccos(r_a @ n)  # eq. (6)
    c = b + radius * np.cos(eta) * n  # eqs. (8)-(9)
    pts = cs.points[0]
    assert pts.shape == (36, 3)
    assert np.allclose(cs.centres[0], c)
    assert np.allclose(np.linalg.norm(pts - c, axis=1), radius)  # radius r_s
    assert np.allclose((pts - c) @ n, 0.0, atol=1e-12)  # plane normal to v_e(t1)
    # Uniform phi grid: consecutive points 10 degrees apart about C.
    u = (pts - c) / radius
    assert np.allclose(np.sum(u * np.roll(u, -1, axis=0), axis=1), np.cos(np.radians(10.0)))
    # The circle's plane contains the point of the sphere facing the UAV (l = r_s cos eta).
    assert abs((b + radius * r_a - c) @ n) < 1e-12
    assert not cs.degenerate[0]


def test_tube_circles_are_great_circles_normal_to_predicted_velocity():
    r = np.zeros(3)
    p, v, a = np.array([15.0, 8.0, 2.0]), np.array([0.0, -3.0, -0.5]), np.array([0.2, 0.5, 0.1])
    radius, prm = 4.0, TubeParams()
    for t1, expected_circles in ((2.5, 301), (7.0, 401)):
        cs = tube_candidates(r, p, v, a, radius, t1, prm)
        times = cs.times[1:]
        # Grid t1 + k t_p over [max(t1 - 5, 0), t1 + 5], plus the nominal circle in row 0.
        assert times.size == expected_circles
        assert times[0] == pytest.approx(max(t1 - 5.0, 0.0), abs=1e-9)
        assert times[-1] == pytest.approx(t1 + 5.0, abs=1e-9)
        assert np.allclose(np.diff(times), 0.025)
        centres = p + times[:, None] * v + 0.5 * times[:, None] ** 2 * a  # eq. (2)
        vel = v + times[:, None] * a  # eq. (7)
        assert np.allclose(cs.centres[1:], centres)
        off = cs.points[1:] - centres[:, None, :]
        assert np.allclose(np.linalg.norm(off, axis=2), radius)
        assert np.allclose(np.einsum("kpj,kj->kp", off, vel), 0.0, atol=1e-9)


@settings(max_examples=30, deadline=None)
@given(
    st.lists(st.floats(-15, 15), min_size=3, max_size=3),
    st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(lambda d: np.linalg.norm(d) > 0.1),
    st.floats(0.5, 6.0),
    st.floats(1.0, 6.0),
    st.floats(0.0, 8.0),
)
def test_straight_line_candidates_never_inside_swept_tube(p, direction, speed, radius, t1):
    d = np.array(direction) / np.linalg.norm(direction)
    p, v, a = np.array(p) + np.array([20.0, 0.0, 0.0]), speed * d, np.zeros(3)
    r = np.zeros(3)
    cs = tube_candidates(r, p, v, a, radius, t1, TubeParams(n_phi=12))
    lo, hi = max(t1 - 5.0, 0.0), t1 + 5.0
    dist = _segment_distance(cs.points.reshape(-1, 3), p + lo * v, p + hi * v)
    assert dist.min() >= radius - 1e-9


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 3), st.booleans())
def test_chosen_point_passes_pruning_check_against_every_obstacle(seed, n_threat, bystander):
    rng = np.random.default_rng(seed)
    r, v, obs = _random_encounter(rng, n_threat)
    if bystander:
        # A sphere off the path that threatens nothing but blocks some flights.
        obs.append(_obs(rng.uniform([5, -12, -12], [20, 12, 12]), rng.normal(0, 1, 3), radius=3.0))
    d = tube_aiming_point(r, v, GOAL, obs)
    assert d.avoid
    assert d.aiming_point is not None and d.aiming_point.shape == (3,)
    assert d.candidates.shape == (d.candidate_source.size, 3)
    assert set(np.unique(d.candidate_source)) == set(d.threat_indices)
    assert np.allclose(d.candidates[d.chosen_index], d.aiming_point)
    if d.fallback is None:
        assert _brute_clearance(r, d.aiming_point, obs) > 0.0
        assert d.source_index == d.candidate_source[d.chosen_index]
    # t1 as reported agrees with eq. (4).
    P = np.array([o.position for o in obs])
    V = np.array([o.velocity for o in obs])
    A = np.array([o.acceleration for o in obs])
    R = np.array([o.radius for o in obs])
    t1 = first_collision_times(r, v, P, V, A, R, 0.05, 20.0)
    assert d.threat_indices == tuple(np.flatnonzero(np.isfinite(t1)))
    assert np.allclose(d.t1, t1[np.isfinite(t1)])


@pytest.mark.parametrize("seed", [3, 11, 29])
def test_choice_is_first_passing_candidate_in_goal_distance_order(seed):
    # Coarse grids so that every candidate can be checked by brute force.
    prm = TubeParams(n_phi=8, tube_step=0.25)
    r, v, obs = _random_encounter(np.random.default_rng(seed), 2)
    d = tube_aiming_point(r, v, GOAL, obs, params=prm)
    assert d.fallback is None
    d_s = np.linalg.norm(d.candidates - GOAL, axis=1)  # eq. (11)
    order = np.lexsort((np.arange(d_s.size), np.rint(d_s / D_S_QUANTUM_M)))
    passing = [i for i in order if _brute_clearance(r, d.candidates[i], obs) > 0.0]
    assert d.chosen_index == passing[0]
    assert d.n_pruned == int(np.flatnonzero(order == passing[0])[0])
    assert d.n_pruned > 0  # the goal side of the tubes is infeasible here


def test_symmetric_head_on_choice_is_deterministic_lowest_index_tie():
    r, v = np.zeros(3), np.array([UAV_SPEED, 0.0, 0.0])
    obs = [_obs((15.0, 0.0, 0.0), (-2.0, 0.0, 0.0), radius=3.0)]
    d1 = tube_aiming_point(r, v, GOAL, obs)
    d2 = tube_aiming_point(r.copy(), v.copy(), GOAL.copy(), list(obs))
    assert np.array_equal(d1.aiming_point, d2.aiming_point)
    assert d1.chosen_index == d2.chosen_index
    # Every circle is normal to x and centred on the axis: its points tie in d_s.
    d_s = np.linalg.norm(d1.candidates - GOAL, axis=1)
    q = np.rint(d_s / D_S_QUANTUM_M)
    ties = np.flatnonzero(q == q[d1.chosen_index])
    assert ties.size >= 2
    passing = [i for i in ties if _brute_clearance(r, d1.candidates[i], obs) > 0.0]
    assert d1.chosen_index == min(passing)
    # The choice is off the axis by r_s (a tube point) and passes the check.
    assert np.hypot(d1.aiming_point[1], d1.aiming_point[2]) == pytest.approx(3.0)
    assert _brute_clearance(r, d1.aiming_point, obs) > 0.0


@pytest.mark.parametrize("velocity", [(0.0, 0.0, 0.0), (0.03, -0.02, 0.0)])
def test_static_or_slow_obstacle_uses_line_of_sight_tangent_plane_circle(velocity):
    r, v = np.zeros(3), np.array([UAV_SPEED, 0.0, 0.0])
    centre, radius = np.array([14.0, 1.0, -0.5]), 4.0
    obs = [_obs(centre, velocity, radius=radius)]
    prm = TubeParams()
    d = tube_aiming_point(r, v, GOAL, obs, params=prm)
    # Static: the tube collapses to the nominal circle, whose normal is the line of sight.
    assert d.candidates.shape == (prm.n_phi, 3)
    t1 = d.t1[0]
    b = centre + t1 * np.array(velocity)
    los = (r - b) / np.linalg.norm(r - b)
    c = b + radius * los  # eqs. (8)-(9) with eta = 0
    assert np.allclose(np.linalg.norm(d.candidates - c, axis=1), radius)
    assert np.allclose((d.candidates - c) @ los, 0.0, atol=1e-12)
    # Every straight flight to such a point clears the (static) sphere.
    assert _segment_distance(centre[None, :], r, d.candidates[0])[0] > radius
    for p in d.candidates:
        assert _segment_distance(centre[None, :], r, p)[0] > radius
    assert d.fallback == "los_normal" and d.source_index == d.candidate_source[d.chosen_index]
    assert _brute_clearance(r, d.aiming_point, obs) > 0.0


def test_reversing_obstacle_gets_line_of_sight_circles_only_where_slow():
    r = np.zeros(3)
    # Velocity (0, 2, 0) - t (0, 1, 0): zero at t = 2 s, inside the tube.
    p, vel, acc, radius = np.array([12.0, -3.0, 0.0]), np.array([0.0, 2.0, 0.0]), np.array(
        [0.0, -1.0, 0.0]
    ), 3.0
    cs = tube_candidates(r, p, vel, acc, radius, 1.0, TubeParams())
    speed = np.linalg.norm(vel + cs.times[:, None] * acc, axis=1)
    assert np.array_equal(cs.degenerate[1:], speed[1:] < 0.1)
    assert cs.degenerate[1:].sum() == 7  # t = 1.925 ... 2.075 s
    k = np.flatnonzero(cs.degenerate)[0]
    t = cs.times[k]
    b = p + t * vel + 0.5 * t**2 * acc
    los = (r - b) / np.linalg.norm(r - b)
    assert np.allclose(cs.centres[k], b + radius * los)
    assert np.allclose(np.linalg.norm(cs.points[k] - b, axis=1), radius * np.sqrt(2.0))


def test_uav_inside_rs_escapes_radially():
    r, v = np.array([1.0, 2.0, -1.0]), np.array([UAV_SPEED, 0.0, 0.0])
    centre, radius = np.array([3.0, 2.5, -1.0]), 4.0
    obs = [_obs(centre, (-1.0, 0.0, 0.0), radius=radius)]
    prm = TubeParams(escape_margin=1.0)
    d = tube_aiming_point(r, v, GOAL, obs, params=prm)
    assert d.avoid and d.fallback == "escape" and d.t1 == (0.0,)
    out = (r - centre) / np.linalg.norm(r - centre)
    step = d.aiming_point - r
    assert np.allclose(step / np.linalg.norm(step), out)
    assert np.linalg.norm(d.aiming_point - centre) == pytest.approx(radius + 1.0)
    assert d.source_index is None and d.chosen_index is None


def test_escape_from_two_overlapping_spheres_leaves_both():
    r = np.zeros(3)
    obs = [_obs((1.0, 1.0, 0.0), radius=3.0), _obs((1.0, -1.5, 0.0), radius=3.0)]
    d = tube_aiming_point(r, np.zeros(3), GOAL, obs)
    assert d.fallback == "escape"
    # Along the escape ray the point is 1 m past the last exit, so outside both spheres.
    step = (d.aiming_point - r) / np.linalg.norm(d.aiming_point - r)
    for ob in obs:
        assert np.linalg.norm(d.aiming_point - ob.position) > ob.radius
        assert np.linalg.norm(d.aiming_point - 1.0 * step - ob.position) >= ob.radius - 1e-9
    # It leaves away from both centres (penetration-weighted outward normals).
    for ob in obs:
        assert step @ (r - ob.position) > 0.0


def test_every_candidate_pruned_and_holding_is_safer_holds_position():
    # Boxed in by static spheres on all six sides, flying into the +x one:
    # every flight enters some r_s, holding at the centre keeps 0.5 m.
    r, v = np.zeros(3), np.array([UAV_SPEED, 0.0, 0.0])
    obs = [
        _obs(6.0 * np.eye(3)[k] * s, radius=5.5) for k in range(3) for s in (1.0, -1.0)
    ]
    d = tube_aiming_point(r, v, GOAL, obs)
    assert d.avoid and d.threat_indices == (0,)
    clear = np.array([_brute_clearance(r, p, obs) for p in d.candidates])
    assert clear.max() <= 0.0  # nothing passes
    assert d.n_pruned == len(d.candidates)
    assert d.fallback == "hold" and d.chosen_index is None
    np.testing.assert_array_equal(d.aiming_point, r)
    assert 0.5 - 1e-9 > clear.max()


def test_every_candidate_pruned_falls_back_to_largest_clearance():
    # A wall ahead and a fast sphere closing from behind: holding is hit,
    # every flight enters some r_s; the least-penetrating flight is taken.
    # (The geometry is built for flights at 3.4 m/s.)
    speed = 3.4
    r, v = np.zeros(3), np.array([speed, 0.0, 0.0])
    obs = [_obs((8.0, 0.0, 0.0), radius=6.0), _obs((-9.0, 0.0, 0.0), (8.0, 0.0, 0.0), radius=4.0)]
    d = tube_aiming_point(r, v, GOAL, obs, params=TubeParams(v_avg=speed))
    assert d.avoid
    clear = np.array([_brute_clearance(r, p, obs, v_avg=speed) for p in d.candidates])
    assert clear.max() <= 0.0  # nothing passes
    assert d.fallback == "max_clearance" and d.source_index == d.candidate_source[d.chosen_index]
    assert d.n_pruned == len(d.candidates)
    assert clear[d.chosen_index] >= clear.max() - 1e-9
    assert np.allclose(d.aiming_point, d.candidates[d.chosen_index])
    # holding would be worse: the closing sphere reaches the UAV's position
    t = np.arange(0.0, 3.0, 0.05)
    hold = np.min(np.abs(-9.0 + 8.0 * t) - 4.0)
    assert hold < clear[d.chosen_index]


def test_goal_inside_obstacle_tube():
    # The obstacle crosses the path at x = 20 m and sweeps the goal at (20, 0, 0).
    r, v = np.zeros(3), np.array([UAV_SPEED, 0.0, 0.0])
    goal = np.array([20.0, 0.0, 0.0])
    ob = _obs((20.0, -12.0, 0.0), (0.0, 2.0, 0.0), radius=3.0)
    d = tube_aiming_point(r, v, goal, [ob])
    assert d.avoid and d.fallback is None
    assert _brute_clearance(r, goal, [ob]) <= 0.0  # flying to the goal would fail
    assert _brute_clearance(r, d.aiming_point, [ob]) > 0.0
    # The aiming point is on the tube surface (r_s from the path line), not at the goal.
    assert _segment_distance(d.aiming_point[None, :], ob.position - 100 * ob.velocity,
                             ob.position + 100 * ob.velocity)[0] == pytest.approx(3.0)
    assert np.linalg.norm(d.aiming_point - goal) >= 3.0 - 1e-9


def test_candidates_are_pooled_and_checked_against_non_threatening_obstacles():
    r, v = np.zeros(3), np.array([UAV_SPEED, 0.0, 0.0])
    threat = _obs((16.0, 0.0, 0.0), (-1.0, 0.0, 0.0), radius=3.0)
    alone = tube_aiming_point(r, v, GOAL, [threat])
    best = alone.aiming_point
    # A static sphere around that point, far enough off the straight path not to threaten.
    blocker = _obs(best + 2.0 * (best - np.array([best[0], 0.0, 0.0])) / np.linalg.norm(best[1:]),
                   radius=2.5)
    both = tube_aiming_point(r, v, GOAL, [threat, blocker])
    assert both.threat_indices == (0,)
    assert _brute_clearance(r, best, [threat, blocker]) <= 0.0
    assert not np.allclose(both.aiming_point, best)
    assert _brute_clearance(r, both.aiming_point, [threat, blocker]) > 0.0
    # Two threats: both tubes contribute candidates.
    second = _obs((12.0, 6.0, 0.0), (0.0, -2.0, 0.0), radius=2.5)
    pooled = tube_aiming_point(r, v, GOAL, [threat, second])
    assert pooled.threat_indices == (0, 1)
    assert set(np.unique(pooled.candidate_source)) == {0, 1}
    assert _brute_clearance(r, pooled.aiming_point, [threat, second]) > 0.0


@pytest.mark.parametrize("goal_x", [30.0, 1e5, 1e9, 1e13])
def test_candidate_pass_gives_eq_10_points_goal_distances_and_ranking_keys(goal_x):
    from tubeavoid.guidance.selection import ranking_keys
    from tubeavoid.guidance.tube import D_S_QUANTUM_M, _circles, phi_grid

    prm = TubeParams()
    r = np.zeros(3)
    P = np.array([[15.0, 6.0, 0.0], [12.0, -5.0, 1.0]])
    V = np.array([[0.0, -2.0, 0.0], [0.5, 2.0, 0.0]])
    A = np.array([[0.0, 0.1, 0.0], [0.0, 0.0, 0.2]])
    R = np.array([3.0, 2.5])
    t1 = np.array([3.1, 2.2])
    circles = _circles(r, P, V, A, R, t1, prm)
    goal = np.array([goal_x, 0.0, 0.0])
    cand, d_s, source, keys = circles.candidates(prm.n_phi, goal, np.array([4, 7]))
    phi = phi_grid(prm.n_phi)
    want = (circles.centres[:, :, None] + np.cos(phi) * circles.d1[:, :, None]
            + np.sin(phi) * circles.d2[:, :, None]).reshape(3, -1)  # eq. (10)
    np.testing.assert_allclose(cand, want, rtol=0, atol=1e-12)
    np.testing.assert_allclose(d_s, np.linalg.norm(cand - goal[:, None], axis=0), rtol=1e-15)
    np.testing.assert_array_equal(source, np.where(circles.owner == 0, 4, 7).repeat(prm.n_phi))
    # The same keys as ranking_keys, also where the quantum must be coarsened (1e13 m).
    np.testing.assert_array_equal(keys, ranking_keys(d_s, D_S_QUANTUM_M))
    # Each candidate lies on its circle: distance r_s from the centre, in the plane.
    c = np.repeat(circles.centres, prm.n_phi, axis=1)
    n = np.repeat(circles.normals, prm.n_phi, axis=1)
    radii = np.repeat(circles.radii, prm.n_phi)
    np.testing.assert_allclose(np.linalg.norm(cand - c, axis=0), radii, atol=1e-9)
    np.testing.assert_allclose(((cand - c) * n).sum(axis=0), 0.0, atol=1e-9)
