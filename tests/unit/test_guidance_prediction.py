"""Prediction models and the collision test of eqs. (2)-(4), (7); input validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tubeavoid.guidance import (
    ConeParams,
    ObstacleEstimate,
    TubeParams,
    cone_aiming_point,
    first_collision_times,
    predict_obstacle_position,
    predict_obstacle_velocity,
    predict_uav_position,
    tube_aiming_point,
)
from tubeavoid.guidance.prediction import (
    GUIDANCE_INPUT_LIMIT,
    MAX_DETECT_HORIZON_S,
    MAX_DETECT_SAMPLES,
    screen_threats,
    time_grid,
)


def _obs(p, v=(0.0, 0.0, 0.0), a=(0.0, 0.0, 0.0), radius=2.0):
    return ObstacleEstimate(np.array(p, float), np.array(v, float), np.array(a, float), radius)


def test_constant_acceleration_prediction_matches_kinematics():
    p, v, a = np.array([1.0, -2.0, 3.0]), np.array([0.5, 0.0, -1.0]), np.array([0.2, -0.4, 1.0])
    t = np.array([0.0, 0.5, 2.0])
    pos = predict_obstacle_position(p, v, a, t)
    vel = predict_obstacle_velocity(v, a, t)
    for k, tk in enumerate(t):
        assert np.allclose(pos[k], p + v * tk + 0.5 * a * tk**2)
        assert np.allclose(vel[k], v + a * tk)
    # The velocity of eq. (7) is the time derivative of eq. (2).
    h = 1e-6
    ahead = predict_obstacle_position(p, v, a, 1.3 + h)
    deriv = (ahead - predict_obstacle_position(p, v, a, 1.3 - h)) / (2 * h)
    assert np.allclose(deriv, predict_obstacle_velocity(v, a, 1.3), atol=1e-6)
    assert np.allclose(predict_uav_position(p, v, 2.0), p + 2.0 * v)


def test_detection_grid_has_401_points_as_in_table_1():
    t = time_grid(0.05, 20.0)
    assert t.size == 401
    assert t[0] == 0.0 and abs(t[-1] - 20.0) < 1e-12


@pytest.mark.parametrize(
    "distance, closing_obstacle_speed, radius",
    [(20.0, 2.0, 3.0), (12.0, 0.0, 4.9), (8.6, 5.0, 2.5), (15.0, 1.3, 1.7)],
)
def test_head_on_first_collision_time_is_first_grid_time_within_rs(
    distance, closing_obstacle_speed, radius
):
    # UAV at the origin flying +x at 3.4 m/s, obstacle on the x axis coming head on.
    uav_speed, step = 3.4, 0.05
    r, v = np.zeros(3), np.array([uav_speed, 0.0, 0.0])
    P = np.array([[distance, 0.0, 0.0]])
    V = np.array([[-closing_obstacle_speed, 0.0, 0.0]])
    A = np.zeros((1, 3))
    t1 = first_collision_times(r, v, P, V, A, np.array([radius]), step, 20.0)[0]
    # Closed form: distance - (v_uav + v_obs) t <= r_s from t* = (d - r_s) / closing speed.
    t_star = (distance - radius) / (uav_speed + closing_obstacle_speed)
    expected = math.ceil(t_star / step - 1e-9) * step
    assert t1 == pytest.approx(expected, abs=1e-12)
    # t1 is within r_s, the grid time before it is not.
    gap = lambda t: distance - (uav_speed + closing_obstacle_speed) * t  # noqa: E731
    assert gap(t1) <= radius + 1e-12
    assert gap(t1 - step) > radius


def test_exact_grid_touch_counts_as_collision():
    # Distance reaches exactly r_s at t = 1.0 s, a grid time: eq. (4) uses <=.
    r, v = np.zeros(3), np.array([4.0, 0.0, 0.0])
    t1 = first_collision_times(
        r, v, np.array([[6.0, 0.0, 0.0]]), np.zeros((1, 3)), np.zeros((1, 3)), np.array([2.0]),
        0.05, 20.0,
    )
    assert t1[0] == pytest.approx(1.0)


def test_miss_and_beyond_horizon_give_no_collision_course():
    r, v = np.zeros(3), np.array([3.4, 0.0, 0.0])
    P = np.array([[10.0, 5.0, 0.0], [200.0, 0.0, 0.0]])
    V = np.zeros((2, 3))
    A = np.zeros((2, 3))
    t1 = first_collision_times(r, v, P, V, A, np.array([4.9, 2.0]), 0.05, 20.0)
    assert np.isnan(t1[0])  # passes 5 m abeam of a 4.9 m sphere
    assert np.isnan(t1[1])  # 198 m away: needs 58 s, horizon is 20 s


def test_inside_sphere_now_gives_t1_zero():
    t1 = first_collision_times(
        np.zeros(3), np.zeros(3), np.array([[1.0, 0.0, 0.0]]), np.zeros((1, 3)),
        np.zeros((1, 3)), np.array([2.0]), 0.05, 20.0,
    )
    assert t1[0] == 0.0


def test_accelerating_obstacle_detected_where_constant_velocity_would_miss():
    # Obstacle 10 m to the side, at rest, accelerating onto the path it reaches at t = 5 s.
    r, v = np.zeros(3), np.array([3.4, 0.0, 0.0])
    P = np.array([[17.0, 10.0, 0.0]])
    V = np.zeros((1, 3))
    R = np.array([2.0])
    assert np.isnan(first_collision_times(r, v, P, V, np.zeros((1, 3)), R, 0.05, 20.0)[0])
    t1 = first_collision_times(r, v, P, V, np.array([[0.0, -0.8, 0.0]]), R, 0.05, 20.0)[0]
    assert np.isfinite(t1)
    # At t1 the predicted separation is within r_s (eqs. 2, 3, 4).
    sep = np.linalg.norm(r + v * t1 - (P[0] + 0.5 * np.array([0.0, -0.8, 0.0]) * t1**2))
    assert sep <= 2.0


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.floats(-30, 30), min_size=3, max_size=3),
    st.lists(st.floats(-5, 5), min_size=3, max_size=3),
    st.lists(st.floats(-2, 2), min_size=3, max_size=3),
    st.floats(0.5, 6.0),
)
def test_first_collision_time_agrees_with_direct_loop(p, vo, a, radius):
    r, v = np.array([0.0, 0.0, 0.0]), np.array([3.4, 0.0, 0.0])
    P, V, A = np.array([p]), np.array([vo]), np.array([a])
    t1 = first_collision_times(r, v, P, V, A, np.array([radius]), 0.05, 20.0)[0]
    expected = np.nan
    for k in range(401):  # Table 1's detection loop, written out
        t = k * 0.05
        d = np.linalg.norm(r + t * v - (P[0] + t * V[0] + 0.5 * t * t * A[0]))
        if d <= radius:
            expected = t
            break
    if np.isnan(expected):
        assert np.isnan(t1)
    else:
        assert t1 == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize("fn", [tube_aiming_point, cone_aiming_point])
def test_empty_obstacle_list_and_no_threat_mean_fly_to_goal(fn):
    r, v, g = np.zeros(3), np.array([3.4, 0.0, 0.0]), np.array([30.0, 0.0, 0.0])
    d = fn(r, v, g, [])
    assert d.avoid is False and d.aiming_point is None and d.threat_indices == ()
    # A sphere 6 m abeam of the straight path: no collision course.
    d = fn(r, v, g, [_obs((15.0, 6.0, 0.0), radius=4.0)])
    assert d.avoid is False and d.aiming_point is None
    assert d.candidates.shape == (0, 3)


@pytest.mark.parametrize("fn", [tube_aiming_point, cone_aiming_point])
@pytest.mark.parametrize(
    "args, message",
    [
        (dict(uav_position=[np.nan, 0.0, 0.0]), "uav_position must be finite"),
        (dict(uav_velocity=[0.0, np.inf, 0.0]), "uav_velocity must be finite"),
        (dict(goal=[1.0, 2.0]), r"goal must have shape \(3,\)"),
        (dict(uav_position=np.zeros((3, 1))), r"uav_position must have shape \(3,\)"),
        (dict(goal="north"), "goal must be a numeric 3-vector"),
    ],
)
def test_bad_vectors_raise_value_error_naming_argument(fn, args, message):
    kw = dict(uav_position=np.zeros(3), uav_velocity=np.zeros(3), goal=np.ones(3), obstacles=[])
    kw.update(args)
    with pytest.raises(ValueError, match=message):
        fn(**kw)


@pytest.mark.parametrize("fn", [tube_aiming_point, cone_aiming_point])
@pytest.mark.parametrize(
    "bad, message",
    [
        (dict(radius=-1.0), r"obstacles\[1\]\.radius must be positive"),
        (dict(radius=0.0), r"obstacles\[1\]\.radius must be positive"),
        (dict(radius=float("nan")), r"obstacles\[1\]\.radius must be finite"),
        (dict(velocity=np.array([0.0, np.nan, 0.0])), r"obstacles\[1\]\.velocity must be finite"),
        (dict(acceleration=np.zeros(2)), r"obstacles\[1\]\.acceleration must have shape"),
        (dict(position=np.full(3, np.inf)), r"obstacles\[1\]\.position must be finite"),
    ],
)
def test_bad_obstacle_raises_value_error_naming_field(fn, bad, message):
    good = _obs((10.0, 0.0, 0.0))
    fields = dict(position=good.position, velocity=good.velocity,
                  acceleration=good.acceleration, radius=good.radius)
    fields.update(bad)
    with pytest.raises(ValueError, match=message):
        fn(np.zeros(3), np.zeros(3), np.ones(3), [good, ObstacleEstimate(**fields)])


@pytest.mark.parametrize(
    "cls, bad",
    [
        (TubeParams, dict(n_phi=2)),
        (TubeParams, dict(v_avg=0.0)),
        (TubeParams, dict(tube_step=float("nan"))),
        (TubeParams, dict(tube_half_length=-1.0)),
        (ConeParams, dict(prune_horizon_s=-0.1)),
        (ConeParams, dict(n_phi=1)),
    ],
)
def test_invalid_parameters_are_rejected(cls, bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        cls(**bad)


@pytest.mark.parametrize("fn", [tube_aiming_point, cone_aiming_point])
@pytest.mark.parametrize("radius", [1e155, 1e308, GUIDANCE_INPUT_LIMIT * (1 + 1e-12)])
def test_radius_beyond_the_screen_limit_raises_instead_of_nan(fn, radius):
    # Issue 11: r_s >= 1e155 overflowed r_s^2 and gave a NaN aiming point.
    ob = _obs((radius + 20.0, 0.0, 0.0), v=(-1.0, 0.0, 0.0), radius=radius)
    with pytest.raises(ValueError, match=r"obstacles\[0\]\.(radius|position)"):
        fn(np.zeros(3), np.array([3.4, 0.0, 0.0]), np.array([1e3, 0.0, 0.0]), [ob])
    ob = _obs((20.0, 0.0, 0.0), radius=radius)
    with pytest.raises(ValueError, match=r"obstacles\[0\]\.radius must be at most 1e\+06"):
        fn(np.zeros(3), np.array([3.4, 0.0, 0.0]), np.array([30.0, 0.0, 0.0]), [ob])


@pytest.mark.parametrize("fn", [tube_aiming_point, cone_aiming_point])
@pytest.mark.parametrize(
    "where, message",
    [
        ("uav_position", "uav_position must have components within"),
        ("uav_velocity", "uav_velocity must have components within"),
        ("goal", "goal must have components within"),
        ("position", r"obstacles\[0\]\.position must have components within"),
        ("velocity", r"obstacles\[0\]\.velocity must have components within"),
        ("acceleration", r"obstacles\[0\]\.acceleration must have components within"),
    ],
)
def test_components_beyond_the_screen_limit_raise(fn, where, message):
    big = np.array([0.0, -2.0 * GUIDANCE_INPUT_LIMIT, 0.0])
    kw = dict(uav_position=np.zeros(3), uav_velocity=np.zeros(3), goal=np.ones(3))
    ob = dict(position=np.array([10.0, 0.0, 0.0]), velocity=np.zeros(3),
              acceleration=np.zeros(3), radius=2.0)
    (kw if where in kw else ob)[where] = big
    with pytest.raises(ValueError, match=message):
        fn(obstacles=[ObstacleEstimate(**ob)], **kw)


@pytest.mark.parametrize("fn", [tube_aiming_point, cone_aiming_point])
@pytest.mark.parametrize("radius", [10.0, 1e3])
def test_values_at_the_screen_limit_give_finite_results_without_warnings(fn, radius):
    import warnings

    lim = GUIDANCE_INPUT_LIMIT
    # Closing at 2e6 m/s from 1e6 m: the spheres meet at t = (1e6 - r_s) / 2e6 s.
    ob = ObstacleEstimate(np.array([lim, 0.0, 0.0]), np.array([-lim, 0.0, 0.0]),
                          np.zeros(3), radius)
    params = TubeParams(v_avg=lim) if fn is tube_aiming_point else ConeParams()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an overflow warning would fail the test
        d = fn(np.zeros(3), np.array([lim, 0.0, 0.0]), np.array([lim, 0.0, 0.0]), [ob], params)
    assert d.avoid and d.t1[0] == pytest.approx(math.ceil((lim - radius) / 2e6 / 0.05) * 0.05)
    assert np.all(np.isfinite(d.aiming_point))
    # lateral offset of the aiming point: r_s on the tube's circle around the path,
    # r_s sqrt(1 - (r_s/d)^2) on the cone's tangent circle of the sphere held at t1
    # (its centre d = 1e6 (1 - t1) m from the UAV)
    lateral = math.hypot(d.aiming_point[1], d.aiming_point[2])
    cone_lateral = radius * math.sqrt(1.0 - (radius / (lim * (1.0 - d.t1[0]))) ** 2)
    expected = radius if fn is tube_aiming_point else cone_lateral
    assert lateral == pytest.approx(expected, rel=1e-9)
    # the inside-the-sphere escape at the limit is finite too
    inside = ObstacleEstimate(np.array([lim, 0.0, 0.0]), np.zeros(3), np.zeros(3), lim)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        e = fn(np.zeros(3), np.zeros(3), np.full(3, lim), [inside], params)
    assert e.fallback == "escape" and np.all(np.isfinite(e.aiming_point))
    np.testing.assert_allclose(e.aiming_point, [-1.0, 0.0, 0.0])  # escape_margin 1 m outside


@pytest.mark.parametrize(
    "kw, message",
    [
        (dict(detect_step=0.05, detect_horizon=MAX_DETECT_HORIZON_S * 2), "detect_horizon"),
        (dict(detect_step=1e-5, detect_horizon=20.0), "samples, above the limit"),
        (dict(detect_step=float("nan"), detect_horizon=20.0), "detect_step"),
    ],
)
def test_screen_rejects_detection_grids_beyond_its_limits(kw, message):
    ob = _obs((10.0, 0.0, 0.0))
    with pytest.raises(ValueError, match=message):
        screen_threats(np.zeros(3), np.array([1.0, 0.0, 0.0]), np.ones(3), [ob], **kw)
    assert MAX_DETECT_SAMPLES >= 401  # Table 1's grid fits


@pytest.mark.parametrize("seed", range(3))
def test_first_collision_times_equal_the_sampled_definition(seed):
    """The compiled search gives, for every obstacle, the first grid time of
    eq. (4) evaluated sample by sample (distance <= r_s), NaN if none."""
    rng = np.random.default_rng(seed)
    n = 12
    r, v = rng.normal(0, 3, 3), rng.normal(0, 3, 3)
    P, V = rng.uniform(-30, 30, (n, 3)), rng.normal(0, 4, (n, 3))
    A, R = rng.normal(0, 1, (n, 3)), rng.uniform(1, 8, n)
    # Half of them meet the UAV's straight path at a time within the horizon.
    tc = rng.uniform(1.0, 15.0, n // 2)
    A[: n // 2] = 0.0
    P[: n // 2] = r + tc[:, None] * (v - V[: n // 2]) + rng.normal(0, 0.5, (n // 2, 3))
    t = np.arange(401) * 0.05
    want = np.full(n, np.nan)
    for j in range(n):
        c = P[j] + t[:, None] * V[j] + 0.5 * t[:, None] ** 2 * A[j]
        hit = np.flatnonzero(np.linalg.norm(r + t[:, None] * v - c, axis=1) <= R[j])
        if hit.size:
            want[j] = t[hit[0]]
    got = first_collision_times(r, v, P, V, A, R, 0.05, 20.0)
    assert np.array_equal(np.isnan(got), np.isnan(want))
    assert np.allclose(got[~np.isnan(want)], want[~np.isnan(want)], rtol=0, atol=1e-12)
    assert np.isfinite(want).sum() >= n // 2
