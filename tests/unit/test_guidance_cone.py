"""Collision-cone baseline (the paper's previous algorithm [24]).

The cone is built on the bounding sphere predicted at the eq. (4) collision
time t1 and held there; candidates are pruned by the motion over
(t1, t1 + prune_horizon_s]. The instantaneous construction is the
``cone_instant_aiming_point`` ablation.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tubeavoid.guidance import (
    ConeParams,
    ObstacleEstimate,
    cone_aiming_point,
    short_term_clearance,
    tangent_circle,
)
from tubeavoid.guidance.cone import (
    cone_candidate_clearance,
    cone_instant_aiming_point,
    cone_spheres,
)

GOAL = np.array([30.0, 0.0, 0.0])


def _obs(p, v=(0.0, 0.0, 0.0), a=(0.0, 0.0, 0.0), radius=3.0):
    return ObstacleEstimate(np.array(p, float), np.array(v, float), np.array(a, float), radius)


def _centre(ob, t):
    return ob.position + t * ob.velocity + 0.5 * t * t * ob.acceleration  # eq. (2)


def _angle(r, p, ref):
    u = (p - r) / np.linalg.norm(p - r, axis=-1)[..., None]
    return np.arccos(np.clip(u @ (ref / np.linalg.norm(ref)), -1.0, 1.0))


def _first_hit(r, v, ob, step=0.05, horizon=20.0):
    """eq. (4) by a plain loop over the grid 0:step:horizon."""
    for k in range(int(round(horizon / step)) + 1):
        t = k * step
        if np.linalg.norm(r + t * v - _centre(ob, t)) <= ob.radius:
            return t
    return None


def _covered(points, ob, step, h, t_start=0.0, tol=1e-9):
    """True where the predicted sphere covers the point at some t in (t_start, t_start + h]."""
    n = int(np.floor(h / step + 1e-9))
    ts = t_start + np.append(np.arange(1, n + 1) * step, h)
    out = np.zeros(len(points), dtype=bool)
    for t in ts:
        out |= np.linalg.norm(points - _centre(ob, t), axis=1) < ob.radius - tol
    return out


# --- geometry of the tangent circle --------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.floats(-20, 20), min_size=3, max_size=3),
    st.lists(st.floats(-20, 20), min_size=3, max_size=3),
    st.floats(0.5, 6.0),
    st.integers(3, 48),
)
def test_candidates_lie_on_the_circle_of_tangency(r, c, radius, n_phi):
    r, c = np.array(r), np.array(c)
    d = np.linalg.norm(c - r)
    if d <= radius * 1.01:
        return
    pts, centre, rho = tangent_circle(r, c, radius, n_phi)
    assert pts.shape == (n_phi, 3)
    scale = max(1.0, d)
    axis = (c - r) / d
    # Closed form: circle centre r_s^2 / d before the sphere centre on the line of sight,
    # radius r_s sqrt(d^2 - r_s^2) / d, in the plane normal to the line of sight.
    assert np.allclose(centre, c - axis * radius**2 / d, atol=1e-12 * scale)
    assert rho == pytest.approx(radius * np.sqrt(d * d - radius * radius) / d, rel=1e-12)
    assert np.allclose((pts - centre) @ axis, 0.0, atol=1e-9 * scale)
    assert np.allclose(np.linalg.norm(pts - centre, axis=1), rho)
    assert np.allclose(np.linalg.norm(pts - c, axis=1), radius, atol=1e-9 * scale)
    # Each candidate - uav is tangent to the sphere: perpendicular to candidate - centre.
    assert np.allclose(np.sum((pts - r) * (pts - c), axis=1), 0.0, atol=1e-8 * scale**2)
    assert np.allclose(np.linalg.norm(pts - r, axis=1), np.sqrt(d * d - radius * radius))
    # The cone's half-angle is asin(r_s / d).
    assert np.allclose(_angle(r, pts, c - r), np.arcsin(radius / d))
    # Evenly spaced: consecutive points subtend 2 pi / n_phi about the circle centre.
    u = (pts - centre) / rho
    cosines = np.sum(u * np.roll(u, -1, axis=0), axis=1)
    assert np.allclose(cosines, np.cos(2 * np.pi / n_phi), atol=1e-9)


def test_tangent_circle_refuses_an_apex_inside_the_sphere():
    with pytest.raises(ValueError, match="outside"):
        tangent_circle(np.zeros(3), np.array([1.0, 0.0, 0.0]), 2.0, 12)


# --- the predicted sphere, held there ------------------------------------------------------


def test_candidates_are_on_the_sphere_predicted_at_t1_held_there():
    r, v = np.zeros(3), np.array([3.4, 0.0, 0.0])
    # Crosses the path from +y with a lateral and a vertical acceleration.
    ob = _obs((14.0, 12.0, -1.0), (0.0, -4.0, 0.5), (0.2, 0.3, -0.4), radius=3.5)
    prm = ConeParams(n_phi=24)
    d = cone_aiming_point(r, v, GOAL, [ob], params=prm)
    t1 = _first_hit(r, v, ob)
    assert d.avoid and d.threat_indices == (0,)
    assert d.t1[0] == pytest.approx(t1, abs=1e-12) and t1 > 1.0
    c1 = _centre(ob, t1)
    expected, _, _ = tangent_circle(r, c1, ob.radius, prm.n_phi)
    assert np.allclose(d.candidates, expected, atol=1e-12)
    # Not the current sphere: the obstacle moves more than 4 m before t1.
    assert np.all(np.abs(np.linalg.norm(d.candidates - ob.position, axis=1) - ob.radius) > 1.0)
    assert np.allclose(np.linalg.norm(d.candidates - c1, axis=1), ob.radius)
    assert np.allclose(d.aiming_point, d.candidates[d.chosen_index])
    # Held there: without pruning, the decision is the one for a sphere standing still at p(t1).
    still = _obs(c1, radius=ob.radius)
    a = cone_aiming_point(r, v, GOAL, [ob], params=ConeParams(n_phi=24, prune_horizon_s=0.0))
    b = cone_aiming_point(r, v, GOAL, [still], params=ConeParams(n_phi=24, prune_horizon_s=0.0))
    assert np.allclose(a.candidates, b.candidates, atol=1e-12)
    assert a.chosen_index == b.chosen_index
    assert a.chosen_index == int(np.argmin(_angle(r, a.candidates, v)))
    assert cone_spheres(r, np.array([ob.position]), np.array([ob.velocity]),
                        np.array([ob.acceleration]), np.array([ob.radius]),
                        np.array([t1]))[1][0] == t1


def test_obstacle_at_rest_is_the_instantaneous_cone_without_pruning():
    r, v = np.zeros(3), np.array([3.4, 0.5, 0.0])
    ob = _obs((15.0, 0.0, 1.0), radius=4.0)
    d = cone_aiming_point(r, v, GOAL, [ob])
    inst = cone_instant_aiming_point(r, v, GOAL, [ob])
    assert d.avoid and d.fallback is None and d.n_pruned == 0
    assert np.allclose(d.candidates, inst.candidates, atol=1e-12)
    assert np.allclose(d.candidates, tangent_circle(r, ob.position, 4.0, 36)[0], atol=1e-12)
    assert d.chosen_index == inst.chosen_index == int(np.argmin(_angle(r, d.candidates, v)))
    assert np.all(cone_candidate_clearance(r, [ob], d) == pytest.approx(0.0, abs=1e-9))
    # With the velocity tilted to +y, the chosen generator passes on the +y side.
    assert d.aiming_point[1] > 0.0


# --- pruning by the motion just after t1 ---------------------------------------------------


def test_pruning_uses_the_motion_just_after_t1():
    # The obstacle rises (-z in NED) across the path: the sphere at t1 moves on upwards, so
    # its upper candidates get covered, the lower ones are left behind.
    r, v = np.zeros(3), np.array([3.4, 0.0, 0.0])
    ob = _obs((10.0, 0.0, 11.0), (0.0, 0.0, -3.0), (0.0, 0.0, -0.5), radius=4.0)
    prm = ConeParams(prune_horizon_s=1.0)
    d = cone_aiming_point(r, v, GOAL, [ob], params=prm)
    t1 = d.t1[0]
    assert t1 == pytest.approx(_first_hit(r, v, ob), abs=1e-12)
    covered = _covered(d.candidates, ob, prm.detect_step, prm.prune_horizon_s, t_start=t1)
    assert d.avoid and d.fallback is None and covered.any() and not covered.all()
    clear = cone_candidate_clearance(r, [ob], d, prm)
    assert np.array_equal(clear < -1e-9, covered)
    # The covered ones are the leading (upper, -z) side of the held sphere.
    lead = (d.candidates - _centre(ob, t1)) @ (ob.velocity + t1 * ob.acceleration)
    assert np.all(lead[covered] > 0.0)
    assert not covered[d.chosen_index]
    ang = _angle(r, d.candidates, v)
    # Smallest angle among the uncovered; every candidate closer to the velocity is covered.
    assert ang[d.chosen_index] == pytest.approx(ang[~covered].min())
    assert np.all(covered[ang < ang[d.chosen_index] - 1e-12])
    assert d.n_pruned == int(np.sum(covered & (ang < ang[d.chosen_index] - 1e-12)))
    # Only after t1: points the sphere swept before t1 are not pruned for it.
    before = _covered(d.candidates, ob, prm.detect_step, t1 - prm.detect_step)
    assert np.any(before & ~covered)
    # Without pruning it would pick a covered generator.
    d0 = cone_aiming_point(r, v, GOAL, [ob], params=ConeParams(prune_horizon_s=0.0))
    assert covered[d0.chosen_index]


def test_short_term_clearance_windows_per_point():
    P, V = np.array([[0.0, 0.0, 0.0]]), np.array([[1.0, 0.0, 0.0]])
    A, R = np.zeros((1, 3)), np.array([1.0])
    pts = np.array([[3.0, 0.0, 0.0], [3.0, 0.0, 0.0], [0.0, 5.0, 0.0]])
    clear = short_term_clearance(pts, P, V, A, R, 0.5, 1.0, t_start=np.array([0.0, 2.0, 1.0]))
    # Point 0 over (0, 1]: centre reaches x = 1, clearance 2 - 1 = 1. Point 1 over (2, 3]: the
    # centre reaches x = 3 at t = 3, clearance -1. Point 2 over (1, 2], sampled at 1.5 and 2:
    # nearest centre x = 1.5.
    assert clear == pytest.approx([1.0, -1.0, np.hypot(1.5, 5.0) - 1.0])
    one = [short_term_clearance(pts[i:i + 1], P, V, A, R, 0.5, 1.0, t_start=t)[0]
           for i, t in enumerate((0.0, 2.0, 1.0))]
    assert clear == pytest.approx(one)
    assert np.all(short_term_clearance(pts, P, V, A, R, 0.5, 0.0) == np.inf)


def test_pruning_considers_other_obstacles():
    r, v = np.zeros(3), np.array([3.4, 0.0, 0.0])
    threat = _obs((15.0, 0.0, 0.0), radius=3.0)
    alone = cone_aiming_point(r, v, GOAL, [threat])
    blocker = _obs(alone.aiming_point, radius=1.0)  # covers the favourite generator
    both = cone_aiming_point(r, v, GOAL, [threat, blocker])
    assert both.threat_indices == (0,)
    assert not np.allclose(both.aiming_point, alone.aiming_point)
    assert short_term_clearance(both.aiming_point[None, :], np.array([blocker.position]),
                                np.zeros((1, 3)), np.zeros((1, 3)), np.array([1.0]),
                                0.05, 1.0, t_start=both.t1[0])[0] >= 0.0


@settings(max_examples=30, deadline=None)
@given(
    st.lists(st.floats(8.0, 25.0), min_size=1, max_size=1),
    st.lists(st.floats(-12.0, 12.0), min_size=2, max_size=2),
    st.lists(st.floats(-5.0, 5.0), min_size=3, max_size=3),
    st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3),
    st.floats(1.5, 5.0),
)
def test_every_decision_follows_the_construction(x, yz, vel, acc, radius):
    r, v = np.zeros(3), np.array([3.4, 0.0, 0.0])
    ob = _obs((x[0], yz[0], yz[1]), vel, acc, radius)
    if np.linalg.norm(ob.position) <= radius:
        return
    prm = ConeParams(n_phi=18)
    d = cone_aiming_point(r, v, GOAL, [ob], params=prm)
    t1 = _first_hit(r, v, ob)
    assert d.avoid == (t1 is not None)
    if t1 is None:
        assert d.aiming_point is None
        return
    assert d.t1[0] == pytest.approx(t1, abs=1e-12)
    c1 = _centre(ob, t1)
    held = np.linalg.norm(r - c1) > radius
    sphere, t_ref = (c1, t1) if held else (ob.position, 0.0)
    assert np.allclose(np.linalg.norm(d.candidates - sphere, axis=1), radius, atol=1e-9)
    assert np.allclose(np.sum((d.candidates - r) * (d.candidates - sphere), axis=1), 0.0,
                       atol=1e-7)
    covered = _covered(d.candidates, ob, prm.detect_step, prm.prune_horizon_s, t_ref, tol=1e-6)
    if d.fallback == "max_clearance":
        assert _covered(d.candidates, ob, prm.detect_step, prm.prune_horizon_s, t_ref,
                        tol=-1e-6).all()
        return
    assert d.fallback == (None if held else "instant_sphere")
    assert not covered[d.chosen_index]
    ang = _angle(r, d.candidates, v)
    loose = _covered(d.candidates, ob, prm.detect_step, prm.prune_horizon_s, t_ref, tol=-1e-6)
    assert np.all(loose[ang < ang[d.chosen_index] - 1e-9])


# --- degenerate cases ----------------------------------------------------------------------


def test_apex_inside_the_predicted_sphere_uses_the_instantaneous_sphere():
    # A slow vehicle and a sphere coming from behind on a curving path: where the sphere will
    # be at t1 already contains the vehicle, so no cone to it exists.
    r, v = np.zeros(3), np.array([0.6, 0.0, 0.0])
    ob = _obs((-7.0, 7.0, -4.0), (2.0, -3.0, 0.0), (1.0, 0.0, 1.0), radius=3.0)
    d = cone_aiming_point(r, v, GOAL, [ob])
    t1 = _first_hit(r, v, ob)
    assert d.t1[0] == pytest.approx(t1) and np.linalg.norm(r - _centre(ob, t1)) < 3.0
    inst = cone_instant_aiming_point(r, v, GOAL, [ob])
    assert np.allclose(d.candidates, tangent_circle(r, ob.position, 3.0, 36)[0], atol=1e-12)
    assert np.allclose(d.aiming_point, inst.aiming_point)
    assert d.fallback == "instant_sphere" and inst.fallback is None
    # Pruned over (0, prune_horizon_s], as the instantaneous construction.
    covered = _covered(d.candidates, ob, 0.05, 1.0)
    assert covered.any() and not covered[d.chosen_index]
    assert np.array_equal(cone_candidate_clearance(r, [ob], d) < -1e-9, covered)


def test_hovering_uav_uses_goal_direction():
    # Slow enough (0.05 m/s) that the velocity is not a reference; the sphere at rest
    # 0.5 m ahead of the vehicle's reach is hit at t1 = 10 s.
    r = np.zeros(3)
    goal = np.array([0.0, 30.0, 0.0])
    ob = _obs((3.5, 0.0, 0.0), radius=3.0)
    v = np.array([0.05, 0.0, 0.0])
    d = cone_aiming_point(r, v, goal, [ob])
    assert d.avoid and d.t1[0] == pytest.approx(10.0) and d.fallback is None
    ang = _angle(r, d.candidates, goal - r)
    assert d.chosen_index == int(np.argmin(ang))
    assert d.chosen_index != int(np.argmin(_angle(r, d.candidates, v)))


def test_inside_sphere_escapes():
    r, v = np.zeros(3), np.array([3.4, 0.0, 0.0])
    d = cone_aiming_point(r, v, GOAL, [_obs((1.0, 0.0, 0.0), radius=2.0)])
    assert d.fallback == "escape" and d.chosen_index is None and d.t1 == (0.0,)
    # Radially out of the current sphere, escape_margin (1 m) beyond its surface.
    assert np.allclose(d.aiming_point, [-2.0, 0.0, 0.0])


def test_no_threat_flies_to_the_goal():
    r, v = np.zeros(3), np.array([3.4, 0.0, 0.0])
    assert cone_aiming_point(r, v, GOAL, []).aiming_point is None
    away = _obs((10.0, 8.0, 0.0), (0.0, 4.0, 0.0), radius=3.0)  # leaving the path
    d = cone_aiming_point(r, v, GOAL, [away])
    assert not d.avoid and d.aiming_point is None and d.threat_indices == ()
    with pytest.raises(ValueError, match="uav_velocity"):
        cone_aiming_point(r, np.array([np.nan, 0.0, 0.0]), GOAL, [away])


def test_same_input_same_output_and_head_on_takes_the_fallback():
    r, v = np.zeros(3), np.array([3.4, 0.0, 0.0])
    obs = [_obs((15.0, 0.0, 0.0), (-2.0, 0.0, 0.0), radius=3.0)]
    a = cone_aiming_point(r, v, GOAL, obs)
    b = cone_aiming_point(r, v, GOAL, obs)
    assert np.array_equal(a.aiming_point, b.aiming_point)
    # Head-on, the sphere held at t1 keeps coming after t1 and covers every tangent point
    # (all on its leading side); all generators tie in angle and in clearance, so the
    # lowest index is taken.
    assert a.fallback == "max_clearance" and a.chosen_index == 0
    assert a.n_pruned == a.candidates.shape[0]
    assert np.all(cone_candidate_clearance(r, obs, a) < 0.0)
    ang = _angle(r, a.candidates, v)
    assert np.ptp(ang) < 1e-12


# --- the paper's Simulation I, first avoidance decision ------------------------------------

# Logged by `simulate(load_scenario("sim1"), "cone")` at its first avoiding decision
# (res.dec_t = 4.40 s; res.dec_uav_position / dec_uav_velocity and the est_* rows with
# est_dec == that decision), on branch `cone` at commit e8b1181 (vehicle and tracker of
# main b1498c4). Fixed here so that later changes to the vehicle's timing do not move it.
SIM1_UAV_POSITION = np.array([12.604881996531743, 1.0814845227877846e-06, -0.011231930187266297])
SIM1_UAV_VELOCITY = np.array([3.400010454896021, -2.1142234840434538e-07, 0.0022112604531047365])
SIM1_ESTIMATE = ObstacleEstimate(
    np.array([18.83589887875609, -0.9081571066956728, 12.703719531768497]),
    np.array([0.4796915780607234, 0.15944472466566295, -8.482130051760038]),
    np.array([0.7004671527900586, 0.9004447329663636, -1.2034120251786327]),
    4.90033700214939,
)
PAPER_SIM1_AIMING = np.array([15.5, -3.0, 3.6])  # Sec. V-A, Fig. 15, at 4.35 s, NED m


def test_sim1_first_decision_matches_the_papers_aiming_point():
    d = cone_aiming_point(SIM1_UAV_POSITION, SIM1_UAV_VELOCITY, GOAL, [SIM1_ESTIMATE])
    assert d.avoid and d.fallback is None
    assert d.t1 == (pytest.approx(1.05, abs=1e-12),)  # 5.45 s on the run's clock
    c1 = _centre(SIM1_ESTIMATE, 1.05)
    assert np.linalg.norm(d.aiming_point - c1) == pytest.approx(SIM1_ESTIMATE.radius)
    assert np.allclose(d.aiming_point, [16.5625, -3.9095, 2.3760], atol=1e-3)
    # issue 12: within 2.0 m of the paper's point, on its side (-y, below the path)
    assert np.linalg.norm(d.aiming_point - PAPER_SIM1_AIMING) == pytest.approx(1.859, abs=1e-3)
    assert d.aiming_point[1] < 0.0 and d.aiming_point[2] > 0.0
    assert d.n_pruned == 20
    # The ablation on the instantaneous sphere lands on the other side, 10.8 m away.
    inst = cone_instant_aiming_point(SIM1_UAV_POSITION, SIM1_UAV_VELOCITY, GOAL,
                                     [SIM1_ESTIMATE])
    assert np.allclose(inst.aiming_point, [16.0862, 3.1402, 12.4518], atol=1e-3)
    assert np.linalg.norm(inst.aiming_point - PAPER_SIM1_AIMING) > 10.0
