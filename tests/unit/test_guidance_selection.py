"""Ranking, the vectorised pruning check and its screen, lazy selection, escape point."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tubeavoid.guidance.selection import (
    FlightChecker,
    escape_point,
    first_passing,
    iter_ranked_chunks,
    orthonormal_basis,
    path_clearances,
    ranking_keys,
)


def _brute(r, p, P, V, A, R, v_avg, step):
    lp = np.linalg.norm(p - r)
    t_go = lp / v_avg
    vp = v_avg * (p - r) / lp if lp > 0 else np.zeros(3)
    best = np.inf
    for t in list(np.arange(int(np.floor(t_go / step)) + 1) * step) + [t_go]:
        for j in range(P.shape[0]):
            c = P[j] + t * V[j] + 0.5 * t * t * A[j]
            best = min(best, np.linalg.norm(r + t * vp - c) - R[j])
    return best


def _scene(seed, n_obs=3, m=200):
    rng = np.random.default_rng(seed)
    r = rng.normal(0, 2, 3)
    P = rng.uniform(-15, 15, (n_obs, 3)) + np.array([12.0, 0.0, 0.0])
    V = rng.normal(0, 3, (n_obs, 3))
    A = rng.normal(0, 1, (n_obs, 3))
    R = rng.uniform(1.0, 4.0, n_obs)
    targets = rng.uniform(-25, 25, (m, 3)) + np.array([10.0, 0.0, 0.0])
    return r, targets, P, V, A, R


def test_orthonormal_basis_is_right_handed_and_orthonormal():
    rng = np.random.default_rng(0)
    n = rng.normal(size=(500, 3))
    n = np.vstack([n, np.eye(3), -np.eye(3), [[1e-9, 0.0, -1.0], [0.0, 1e-12, 1.0]]])
    n /= np.linalg.norm(n, axis=1)[:, None]
    d1, d2 = orthonormal_basis(n)
    assert np.allclose(np.linalg.norm(d1, axis=1), 1.0)
    assert np.allclose(np.linalg.norm(d2, axis=1), 1.0)
    assert np.allclose(np.sum(d1 * d2, axis=1), 0.0, atol=1e-12)
    assert np.allclose(np.sum(d1 * n, axis=1), 0.0, atol=1e-12)
    assert np.allclose(np.cross(d1, d2), n)


def test_ranking_keys_order_by_rounded_score_then_index():
    score = np.array([2.0, 1.0, 1.0 + 1e-9, 0.5, 1.0 - 2e-7])
    keys = ranking_keys(score, 1e-6)
    # 1.0, 1.0 + 1e-9 tie (same micrometre); 1.0 - 2e-7 rounds to the same value too.
    assert list(np.argsort(keys)) == [3, 1, 2, 4, 0]
    assert np.unique(keys).size == keys.size
    assert np.array_equal(keys % score.size, np.arange(score.size))


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 20000), st.integers(0, 2**31 - 1))
def test_ranked_chunks_reproduce_full_sorted_order(n, seed):
    rng = np.random.default_rng(seed)
    score = np.round(rng.uniform(0, 50, n), 3)  # plenty of exact ties
    keys = ranking_keys(score, 1e-6)
    got = np.concatenate([idx for _, idx in iter_ranked_chunks(keys, first=1000)])
    assert np.array_equal(got, np.lexsort((np.arange(n), score)))
    starts = [s for s, _ in iter_ranked_chunks(keys, first=1000)]
    assert starts[0] == 0 and (len(starts) == 1 or starts[1] == 1000)


@pytest.mark.parametrize("seed", range(4))
def test_vectorised_clearance_matches_brute_force(seed):
    r, targets, P, V, A, R = _scene(seed, m=40)
    got = path_clearances(r, targets, P, V, A, R, 3.4, 0.05)
    want = np.array([_brute(r, p, P, V, A, R, 3.4, 0.05) for p in targets])
    assert np.allclose(got, want, atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 4))
def test_screen_is_an_upper_bound_on_exact_clearance(seed, n_obs):
    r, targets, P, V, A, R = _scene(seed, n_obs=n_obs, m=300)
    rng = np.random.default_rng(seed + 1)
    source = rng.integers(0, n_obs, targets.shape[0])
    checker = FlightChecker(r, np.ascontiguousarray(targets.T), P, V, A, R, 3.4, 0.05, source)
    idx = np.arange(targets.shape[0])
    exact = checker.clearance(idx)
    bound = checker.screen(idx)
    # The screen evaluates a subset of the check's own samples: never below the exact minimum.
    assert np.all(bound >= exact - 1e-9)
    # ... and so never rejects a flight that passes.
    assert not np.any((bound <= 0.0) & (exact > 0.0))


@pytest.mark.parametrize("seed", range(5))
def test_first_passing_is_lowest_ranked_passing_candidate(seed):
    r, targets, P, V, A, R = _scene(seed, m=3000)
    rng = np.random.default_rng(seed)
    score = rng.uniform(0, 10, targets.shape[0])
    keys = ranking_keys(score, 1e-6)
    source = rng.integers(0, P.shape[0], targets.shape[0])
    checker = FlightChecker(r, np.ascontiguousarray(targets.T), P, V, A, R, 3.4, 0.05, source)
    res = first_passing(keys, checker)
    exact = checker.clearance(np.arange(targets.shape[0]))
    order = np.argsort(keys)
    ranked_pass = order[exact[order] > 0.0]
    if ranked_pass.size:
        assert res.passed and res.index == ranked_pass[0]
        assert res.n_rejected == int(np.flatnonzero(order == res.index)[0])
    else:
        assert not res.passed and exact[res.index] == exact.max()


def test_all_fail_returns_exact_maximum_clearance():
    # Every target lies inside a huge static sphere around the UAV's destination region.
    rng = np.random.default_rng(5)
    r = np.zeros(3)
    P, V, A, R = np.array([[20.0, 0.0, 0.0]]), np.zeros((1, 3)), np.zeros((1, 3)), np.array([15.0])
    targets = P[0] + rng.uniform(-8.0, 8.0, (5000, 3))  # all within 14 m of the centre
    keys = ranking_keys(rng.uniform(0, 1, 5000), 1e-6)
    checker = FlightChecker(r, np.ascontiguousarray(targets.T), P, V, A, R, 3.4, 0.05,
                            np.zeros(5000, dtype=int))
    res = first_passing(keys, checker)
    exact = checker.clearance(np.arange(5000))
    assert not res.passed and res.n_rejected == 5000
    assert res.clearance == pytest.approx(exact.max())
    best = np.flatnonzero(exact == exact.max())
    assert res.index == best[np.argmin(keys[best])]


def test_escape_point_is_radial_and_outside():
    r = np.array([0.5, 0.0, 0.0])
    P, V, R = np.array([[0.0, 0.0, 0.0]]), np.zeros((1, 3)), np.array([2.0])
    e = escape_point(r, P, V, R, margin=0.5)
    assert np.allclose(e, [2.5, 0.0, 0.0])
    # At the exact centre: perpendicular to the obstacle's velocity.
    e = escape_point(np.zeros(3), P, np.array([[1.0, 0.0, 0.0]]), R, margin=0.5)
    assert abs(e[0]) < 1e-12 and np.linalg.norm(e) == pytest.approx(2.5)
    # At the centre of a static sphere: straight up (-z in NED).
    e = escape_point(np.zeros(3), P, V, R, margin=0.5)
    assert np.allclose(e, [0.0, 0.0, -2.5])


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 6), st.booleans())
def test_first_passing_matches_the_exact_check_in_rank_order(seed, n_obs, with_source):
    """The compiled lazy search (vectorised own-obstacle screens, then the exact
    check) returns what a plain walk of the exact clearances in key order
    gives: the first passing candidate and its rank, or, when none passes, the
    largest clearance (lowest key among ties within CLEARANCE_TIE_M)."""
    from tubeavoid.guidance.selection import CLEARANCE_TIE_M

    r, targets, P, V, A, R = _scene(seed, n_obs=n_obs, m=700)
    rng = np.random.default_rng(seed)
    score = np.round(rng.uniform(0, 5, targets.shape[0]), 4)  # many ties in score
    keys = ranking_keys(score, 1e-6)
    source = rng.integers(0, n_obs, targets.shape[0]) if with_source else None
    checker = FlightChecker(r, np.ascontiguousarray(targets.T), P, V, A, R, 3.4, 0.05, source)
    exact = path_clearances(r, targets, P, V, A, R, 3.4, 0.05)
    order = np.argsort(keys)
    passing = order[exact[order] > 0.0]
    res = first_passing(keys, checker)
    if passing.size:
        assert res.passed and res.index == passing[0]
        assert res.n_rejected == int(np.flatnonzero(order == passing[0])[0])
        assert res.clearance == exact[res.index]
        assert first_passing(keys, checker, find_best=False).index == res.index
    else:
        ties = np.flatnonzero(exact >= exact.max() - CLEARANCE_TIE_M)
        assert not res.passed and res.index == ties[np.argmin(keys[ties])]
        assert res.clearance == exact[res.index] and res.n_rejected == keys.size
        none = first_passing(keys, checker, find_best=False)
        assert none.index is None and not none.passed


@pytest.mark.parametrize("n", [1, 7, 5000])
def test_ranking_keys_compiled_pass_equals_the_formula(n):
    rng = np.random.default_rng(n)
    score = rng.uniform(0.0, 60.0, n)
    score[::3] = np.round(score[::3], 5)
    want = np.rint(score / 1e-6).astype(np.int64) * n + np.arange(n)
    assert np.array_equal(ranking_keys(score, 1e-6), want)


def test_scratch_buffers_are_reused_grown_and_per_thread():
    import threading

    from tubeavoid.guidance.selection import scratch

    a = scratch("test_buf", 10)
    b = scratch("test_buf", 500)
    assert a.shape == (10,) and b.shape == (500,)
    assert np.shares_memory(a, b)  # the first buffer (1024 elements) serves both
    c = scratch("test_buf", 5000)
    assert c.shape == (5000,) and not np.shares_memory(b, c)  # grown
    assert scratch("test_buf", 8, np.int8).dtype == np.int8
    other = {}
    t = threading.Thread(target=lambda: other.setdefault("buf", scratch("test_buf", 10)))
    t.start()
    t.join()
    assert not np.shares_memory(other["buf"], scratch("test_buf", 10))


def test_a_decision_keeps_its_candidates_after_later_calls():
    from tubeavoid.guidance import ObstacleEstimate, tube_aiming_point
    from tubeavoid.guidance.tube_safe import tube_safe_aiming_point

    def obs(y):
        return [ObstacleEstimate(np.array([15.0, y, 0.0]), np.array([0.0, -2.0, 0.0]),
                                 np.zeros(3), 3.0)]  # fmt: skip

    for fn in (tube_aiming_point, tube_safe_aiming_point):
        first = fn(np.zeros(3), np.array([3.4, 0, 0]), np.array([30.0, 0, 0]), obs(6.0))
        kept = (first.candidates.copy(), first.candidate_source.copy(), first.aiming_point.copy())
        for y in (4.0, 7.0, 5.5):
            fn(np.zeros(3), np.array([3.4, 0, 0]), np.array([30.0, 0, 0]), obs(y))
        np.testing.assert_array_equal(first.candidates, kept[0])
        np.testing.assert_array_equal(first.candidate_source, kept[1])
        np.testing.assert_array_equal(first.aiming_point, kept[2])
