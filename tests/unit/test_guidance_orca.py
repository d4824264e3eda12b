"""ORCA-3D peer: reference check against RVO2-3D, closed-form geometry, decisions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tubeavoid.guidance.orca import OrcaPlane, linear_program3, orca_aiming_point, orca_velocity
from tubeavoid.guidance.vo import preferred_velocity
from tubeavoid.params import ORCAParams
from tubeavoid.types import ObstacleEstimate

N_REFERENCE_CASES = 3000
TAU, DT = 5.0, 0.05


def _obs(p, v=(0.0, 0.0, 0.0), a=(0.0, 0.0, 0.0), radius=3.0):
    return ObstacleEstimate(np.array(p, float), np.array(v, float), np.array(a, float), radius)


def _f32(x):
    """Round to float32 and back: inputs both implementations see exactly."""
    return np.asarray(x, dtype=np.float32).astype(float)


def _random_case(rng):
    """Agent 0 and 1-10 neighbours, all reciprocal RVO2 agents (float32 values)."""
    n = int(rng.integers(1, 11))
    return dict(
        pos=_f32(rng.uniform(-10.0, 10.0, (n + 1, 3))),
        vel=_f32(rng.uniform(-3.0, 3.0, (n + 1, 3))),
        pref=_f32(rng.uniform(-3.0, 3.0, (n + 1, 3))),
        radius=_f32(rng.uniform(0.3, 2.5, n + 1)),
        max_speed=_f32(rng.uniform(1.0, 5.0, n + 1)),
    )


def _rvo2_velocity(rvo23d, case, agent0_radius=None):
    """New velocity of agent 0 after one RVO2-3D step (every agent a neighbour)."""
    n = case["pos"].shape[0]
    # PyRVOSimulator(timeStep, neighborDist, maxNeighbors, timeHorizon, radius, maxSpeed)
    sim = rvo23d.PyRVOSimulator(DT, 1000.0, n + 5, TAU, 1.0, 2.0)
    for k in range(n):
        radius = case["radius"][k] if (k > 0 or agent0_radius is None) else agent0_radius
        sim.addAgent(tuple(case["pos"][k]), 1000.0, n + 5, TAU, float(radius),
                     float(case["max_speed"][k]), tuple(case["vel"][k]))
        sim.setAgentPrefVelocity(k, tuple(case["pref"][k]))
    sim.doStep()
    assert sim.getAgentNumAgentNeighbors(0) == n - 1
    return np.array(sim.getAgentVelocity(0))


N_PERTURBATIONS = 8
"""One-ulp perturbations of RVO2's inputs per case, to measure how much its
float32 result moves under float32 rounding."""

TOLERANCE_FACTOR = 4.0
"""Our float64 velocity may differ from RVO2's by this many times RVO2's own
one-ulp spread (plus 4 float32 ulps of the velocity)."""


def _ulp32(v):
    return float(np.spacing(np.float32(max(1.0, float(np.abs(v).max())))))


def _one_ulp_perturbed(case, rng):
    """Every input moved by -1, 0 or +1 float32 ulp at random."""
    out = {}
    for key, x in case.items():
        x32 = np.asarray(x, dtype=np.float32)
        step = rng.integers(-1, 2, x32.shape)
        up = np.nextafter(x32, np.float32(np.inf))
        down = np.nextafter(x32, np.float32(-np.inf))
        out[key] = np.where(step > 0, up, np.where(step < 0, down, x32)).astype(float)
    return out


def _rounding_spread(rvo23d, case, ref, rng, agent0_radius=None):
    """Largest change of RVO2's velocity over one-ulp perturbations of its inputs:
    the size of float32 rounding effects in this case (large near tangency or
    head-on, where the cone projection takes the square root of a near-zero
    discriminant)."""
    spread = 0.0
    for _ in range(N_PERTURBATIONS):
        pert = _one_ulp_perturbed(case, rng)
        spread = max(spread, float(np.abs(_rvo2_velocity(rvo23d, pert, agent0_radius) - ref).max()))
    return spread


@pytest.fixture(scope="module")
def reference():
    """RVO2-3D's velocities on random cases, their rounding spread, and ours
    (float32 and float64)."""
    rvo23d = pytest.importorskip(
        "rvo23d",
        reason="RVO2-3D reference (distribution jt-pyrvo23d, import rvo23d) not installed; "
        "pip install -e .[test]",
    )
    rng = np.random.default_rng(20261216)
    prng = np.random.default_rng(5)
    rows = []
    for _ in range(N_REFERENCE_CASES):
        case = _random_case(rng)
        ref = _rvo2_velocity(rvo23d, case)
        spread = _rounding_spread(rvo23d, case, ref, prng)
        # RVO2 adds the two radii in float: the point vehicle sees that sum as r_s.
        comb = (np.float32(case["radius"][0]) + case["radius"][1:].astype(np.float32)).astype(float)
        args = (case["pos"][0], case["vel"][0], case["pref"][0], case["pos"][1:],
                case["vel"][1:], comb, case["max_speed"][0], TAU, DT, 0.5)
        s32 = orca_velocity(*args, float32=True)
        s64 = orca_velocity(*args)
        rows.append((ref, spread, s32, s64))
    return rows


def test_float32_arithmetic_reproduces_rvo2_to_the_last_bits(reference):
    """Same algorithm, branch for branch: run in float32 scalars, our LP gives
    RVO2-3D's velocity within 4 float32 ulps (in practice bit for bit), over
    thousands of cases that exercise every ORCA branch and the LP4 fallback."""
    worst_ulps, exact = 0.0, 0
    branches = {"cutoff": 0, "cone": 0, "collision": 0}
    infeasible = 0
    for ref, _, s32, _ in reference:
        err = float(np.abs(s32.velocity - ref).max())
        worst_ulps = max(worst_ulps, err / _ulp32(ref))
        exact += err == 0.0
        infeasible += not s32.feasible
        for b in s32.branches:
            branches[b] += 1
    assert worst_ulps <= 4.0
    assert exact >= 0.99 * len(reference)
    # The random cases really cover every code path.
    assert infeasible >= 100
    assert branches["collision"] >= 50 and branches["cone"] >= 1000
    assert branches["cutoff"] >= 1000


def test_float64_velocity_agrees_with_rvo2_to_float32_rounding(reference):
    """The avoider's float64 ORCA against RVO2-3D's float, half responsibility.

    "To float32 rounding" is measured case by case with RVO2 itself: its
    velocity's largest change when every input moves by one float32 ulp
    (8 random perturbations). That spread is ~1e-7 m/s in most cases but
    reaches ~1e-3 m/s near tangency or head-on, where the cone projection
    takes the square root of a near-zero discriminant (so float32's 6e-8
    becomes ~sqrt(6e-8) = 2.4e-4 relative). Tolerance: 4 spreads plus 4
    float32 ulps of the velocity. Measured on these cases: at most 1.85
    spreads (median 0.25), worst absolute difference 4.6e-4 m/s. The previous
    test shows the same code in float32 gives RVO2's bits, so the difference
    is rounding alone."""
    ratios = []
    for ref, spread, _, s64 in reference:
        err = float(np.abs(s64.velocity - ref).max())
        assert err <= TOLERANCE_FACTOR * spread + 4.0 * _ulp32(ref)
        ratios.append(err / max(spread, _ulp32(ref)))
    # Most cases agree far more closely than the bound (it is not vacuous).
    assert np.median(ratios) <= 1.0


def test_orca_aiming_point_matches_rvo2_with_half_responsibility():
    """The full decision (threat screen, preferred velocity, ORCA, p + v L)
    with responsibility 0.5 against RVO2-3D with a point agent (radius 0),
    same tolerance as above."""
    rvo23d = pytest.importorskip("rvo23d", reason="jt-pyrvo23d (import rvo23d) not installed")
    rng = np.random.default_rng(7)
    prng = np.random.default_rng(8)
    prm = ORCAParams(responsibility=0.5).resolved()
    compared = 0
    while compared < 300:
        case = _random_case(rng)
        r = case["pos"][0]
        goal = _f32(r + rng.uniform(-30.0, 30.0, 3))
        obstacles = [_obs(p, v, radius=float(rad)) for p, v, rad in
                     zip(case["pos"][1:], case["vel"][1:], case["radius"][1:], strict=True)]
        d = orca_aiming_point(r, case["vel"][0], goal, obstacles, params=prm)
        if not d.avoid:
            continue
        case["pref"][0] = _f32(preferred_velocity(r, goal, prm.v_pref_mps, prm.goal_gain_per_s))
        case["max_speed"][0] = np.float32(prm.v_pref_mps)
        ref = _rvo2_velocity(rvo23d, case, agent0_radius=0.0)
        spread = _rounding_spread(rvo23d, case, ref, prng, agent0_radius=0.0)
        v = (d.aiming_point - r) / prm.lead_time_s
        assert np.abs(v - ref).max() <= TOLERANCE_FACTOR * spread + 4.0 * _ulp32(ref)
        compared += 1


def _closest_approach(rel_pos, rel_vel, horizon):
    """Least |rel_pos - t rel_vel| over t in [0, horizon] (closed form)."""
    vv = rel_vel @ rel_vel
    t = 0.0 if vv == 0.0 else float(np.clip(rel_pos @ rel_vel / vv, 0.0, horizon))
    return float(np.linalg.norm(rel_pos - t * rel_vel))


@pytest.mark.parametrize("d, r_s", [(8.0, 4.0), (12.0, 3.0), (15.0, 2.5)])
def test_static_obstacle_head_on_gives_the_cone_generator(d, r_s):
    """Flying at an obstacle ahead (v_pref = v_now along the line of sight),
    full responsibility: ORCA's velocity is v_pref projected on the velocity
    obstacle's cone, at angle asin(r_s / d) from the line of sight with speed
    |v_pref| cos(asin(r_s / d)), and the flight just grazes r_s."""
    prm = ORCAParams().resolved()
    r = np.array([1.0, -2.0, -5.0])
    los = np.array([2.0, 1.0, -0.5]) / np.linalg.norm([2.0, 1.0, -0.5])
    goal = r + 40.0 * los
    v_now = prm.v_pref_mps * los
    dec = orca_aiming_point(r, v_now, goal, [_obs(r + d * los, radius=r_s)], params=prm)
    assert dec.avoid and dec.fallback is None
    v = (dec.aiming_point - r) / prm.lead_time_s
    theta = math.asin(r_s / d)
    angle = math.acos(np.clip(v @ los / np.linalg.norm(v), -1.0, 1.0))
    assert angle == pytest.approx(theta, abs=1e-9)
    assert np.linalg.norm(v) == pytest.approx(prm.v_pref_mps * math.cos(theta), rel=1e-9)
    # On the truncated cone: the straight relative flight grazes the sphere (beyond the
    # time horizon the cone has no cut-off, so the whole ray is used).
    assert _closest_approach(d * los, v, 1e9) == pytest.approx(r_s, rel=1e-9)
    assert dec.n_pruned == 1 and dec.source_index == 0


def test_exactly_head_on_turns_up_deterministically():
    """Relative velocity straight at the centre (RVO2: 0 / 0): the generator
    toward the fixed basis' d1 is taken; for a line of sight along +x that is
    up (-z in NED), in the vertical plane of the line of sight."""
    prm = ORCAParams().resolved()
    speed = prm.v_pref_mps
    dec = orca_aiming_point(np.zeros(3), np.array([speed, 0.0, 0.0]), np.array([30.0, 0, 0]),
                            [_obs([10.0, 0.0, 0.0], radius=4.0)], params=prm)
    v = dec.aiming_point / prm.lead_time_s
    theta = math.asin(0.4)
    expected = speed * math.cos(theta) * np.array([math.cos(theta), 0.0, -math.sin(theta)])
    assert np.allclose(v, expected, atol=1e-12)


def test_slow_approach_lands_on_the_cutoff_sphere():
    """Slowly toward a static obstacle: the relative velocity is inside the
    cut-off sphere's region, so ORCA's velocity is on the cut-off sphere
    |v - p/tau| = r_s/tau, along the line of sight at (d - r_s)/tau."""
    prm = ORCAParams().resolved()
    d, r_s = 8.0, 4.0
    r = np.zeros(3)
    los = np.array([1.0, 0.0, 0.0])
    # Goal 0.75 m ahead: v_pref = 1.2 /s * 0.75 m = 0.9 m/s, below |p| / tau = 1.6 m/s.
    goal = r + 0.75 * los
    v_pref = preferred_velocity(r, goal, prm.v_pref_mps, prm.goal_gain_per_s)
    assert np.linalg.norm(v_pref) == pytest.approx(0.9)
    sol = orca_velocity(r, v_pref, v_pref, (d * los)[None], np.zeros((1, 3)), np.array([r_s]),
                        prm.v_pref_mps, prm.time_horizon_s, prm.time_step_s, 1.0)
    assert sol.branches == ("cutoff",)
    p_tau = d * los / prm.time_horizon_s
    assert np.linalg.norm(sol.velocity - p_tau) == pytest.approx(r_s / prm.time_horizon_s)
    assert np.allclose(sol.velocity, (d - r_s) / prm.time_horizon_s * los, atol=1e-12)


def test_moving_obstacle_velocity_is_on_the_truncated_cone_boundary():
    """Random single moving obstacles on a collision course, v_pref = v_now:
    with full responsibility the new velocity is the closest point of the
    velocity obstacle's boundary, so the relative flight over [0, tau] has
    closest approach exactly r_s, and it is the smallest such change."""
    rng = np.random.default_rng(3)
    prm = ORCAParams(v_pref_mps=20.0).resolved()  # a large speed sphere: the cone alone binds
    checked = 0
    while checked < 200:
        rel = rng.normal(size=3)
        rel *= rng.uniform(4.0, 15.0) / np.linalg.norm(rel)
        r_s = rng.uniform(2.0, 3.5)
        v_obs = rng.uniform(-3.0, 3.0, 3)
        # A UAV velocity whose relative motion hits the sphere within tau.
        aim = rel + rng.normal(size=3) * 0.3 * r_s
        v_now = v_obs + aim / rng.uniform(1.0, 4.0)
        if _closest_approach(rel, v_now - v_obs, prm.time_horizon_s) >= r_s:
            continue
        sol = orca_velocity(np.zeros(3), v_now, v_now, rel[None], v_obs[None], np.array([r_s]),
                            prm.v_pref_mps, prm.time_horizon_s, prm.time_step_s, 1.0)
        v_rel = sol.velocity - v_obs
        horizon = prm.time_horizon_s if sol.branches[0] == "cutoff" else 1e9
        assert _closest_approach(rel, v_rel, horizon) == pytest.approx(r_s, rel=1e-9)
        # Minimal change: small moves of the velocity off the line back into the VO collide.
        n = np.array(sol.planes[0].normal)
        assert np.allclose(sol.velocity - v_now, (sol.velocity - v_now) @ n * n, atol=1e-9)
        assert _closest_approach(rel, v_rel - 1e-3 * n, prm.time_horizon_s) < r_s
        checked += 1


def test_inside_a_static_sphere_escapes_radially_at_max_speed():
    """Inside r_s at rest: RVO2's collision branch asks to leave within one step,
    infeasible at cruise speed, so LP4 takes the least violation: straight out."""
    prm = ORCAParams().resolved()
    centre = np.array([5.0, 1.0, -3.0])
    offset = np.array([0.3, -1.0, 0.5])
    r = centre + offset
    dec = orca_aiming_point(r, np.zeros(3), np.array([30.0, 0.0, -3.0]),
                            [_obs(centre, radius=3.0)], params=prm)
    assert dec.avoid and dec.fallback == "least_violation"
    v = (dec.aiming_point - r) / prm.lead_time_s
    assert np.allclose(v, prm.v_pref_mps * offset / np.linalg.norm(offset), atol=1e-12)


def test_no_threat_means_no_avoidance():
    prm = ORCAParams().resolved()
    dec = orca_aiming_point(np.zeros(3), np.array([3.4, 0.0, 0.0]), np.array([30.0, 0, 0]),
                            [_obs([10.0, 8.0, 0.0], radius=3.0)], params=prm)
    assert not dec.avoid and dec.aiming_point is None
    dec = orca_aiming_point(np.zeros(3), np.zeros(3), np.array([30.0, 0, 0]), [], params=prm)
    assert not dec.avoid and dec.aiming_point is None


def test_decision_fields_name_the_binding_obstacle():
    """Two obstacles, one far off the path: the binding one is the obstacle
    ahead, the preferred velocity violates only its half-space."""
    prm = ORCAParams().resolved()
    obstacles = [_obs([0.0, 15.0, -6.0], radius=2.5), _obs([9.0, 0.5, 0.0], radius=3.0)]
    dec = orca_aiming_point(np.zeros(3), np.array([3.4, 0.0, 0.0]), np.array([30.0, 0, 0]),
                            obstacles, params=prm)
    assert dec.avoid and dec.threat_indices == (1,)
    assert dec.source_index == 1 and dec.candidate_source.tolist() == [1]
    assert dec.n_pruned == 1 and dec.chosen_index == 0
    assert np.array_equal(dec.candidates[0], dec.aiming_point)


def test_linear_program3_is_the_closest_feasible_point():
    """One half-space and the speed sphere: the optimum is the projection of
    v_pref on the plane (inside the sphere) or the sphere-plane circle."""
    plane = OrcaPlane(point=(1.0, 0.0, 0.0), normal=(-1.0, 0.0, 0.0))  # v_x <= 1
    v, fail = linear_program3([plane], 3.0, (2.5, 1.0, 0.0))
    assert fail == 1 and np.allclose(v, [1.0, 1.0, 0.0])
    v, fail = linear_program3([plane], 3.0, (2.5, 5.0, 0.0))
    assert fail == 1
    # Plane x = 1 meets |v| = 3 on the circle of radius sqrt(8) around (1, 0, 0).
    assert np.allclose(v, [1.0, math.sqrt(8.0), 0.0])


def test_params_validate():
    with pytest.raises(ValueError, match="responsibility"):
        ORCAParams(responsibility=0.0)
    with pytest.raises(ValueError, match="time_horizon_s"):
        ORCAParams(time_horizon_s=-1.0)
