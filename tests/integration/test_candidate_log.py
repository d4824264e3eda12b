"""Candidates and their verdicts logged per avoidance decision (for replays).

The log must not change the flight, must hold the chosen aiming point among
the kept candidates, and its verdicts must be the law's own pruning check,
recomputed here independently from the logged inputs.
"""

from __future__ import annotations

import numpy as np
import pytest

from tubeavoid.guidance.cone import COVER_TOLERANCE_M, short_term_clearance
from tubeavoid.guidance.selection import MaskVerdict, path_clearances
from tubeavoid.scenario import load_scenario
from tubeavoid.sim import simulate
from tubeavoid.sim.loop import CANDIDATES_PER_DECISION, candidate_rows
from tubeavoid.sim.result import RunResult


@pytest.fixture(scope="module")
def sim1():
    return load_scenario("sim1")


@pytest.fixture(scope="module")
def tube_run(sim1):
    return simulate(sim1, "tube")


def _block(r: RunResult, g: int):
    lo, hi = int(r.dec_cand_offsets[g]), int(r.dec_cand_offsets[g + 1])
    return r.dec_cand_index[lo:hi], r.dec_cand_points[lo:hi], r.dec_cand_kept[lo:hi]


def _estimates(r: RunResult, g: int):
    e = np.flatnonzero(r.est_dec == g)
    return r.est_position[e], r.est_velocity[e], r.est_acceleration[e], r.est_radius[e]


def test_candidate_rows_decimation():
    assert np.array_equal(candidate_rows(30, 7, 400), np.arange(30))
    rows = candidate_rows(9648, 5001, 400)
    assert rows.size <= 400 and 5001 in rows
    assert np.all(np.diff(rows) > 0) and rows[0] == 0
    # every ceil(9648 / 399) = 25th row, plus the chosen one
    assert np.array_equal(np.setdiff1d(rows, [5001]), np.arange(0, 9648, 25))
    assert candidate_rows(9648, None, 0).size == 0
    assert candidate_rows(0, None, 400).size == 0


def test_tube_sim1_logs_candidates_with_the_chosen_one_kept(tube_run):
    r = tube_run
    g_all = r.dec_t.size
    off = r.dec_cand_offsets
    assert off.shape == (g_all + 1,) and off[0] == 0 and np.all(np.diff(off) >= 0)
    n_rows = int(off[-1])
    assert r.dec_cand_points.shape == (n_rows, 3)
    assert r.dec_cand_kept.shape == r.dec_cand_index.shape == (n_rows,)
    sizes = np.diff(off)
    assert np.all(sizes[~r.dec_avoid] == 0)  # flying to the goal: no candidates
    nominal = np.flatnonzero(r.dec_avoid & (r.dec_fallback == ""))
    assert nominal.size >= 20  # Sim I avoids for about 1.5 s at 20 Hz
    for g in nominal:
        idx, pts, kept = _block(r, g)
        n = int(r.dec_n_candidates[g])
        assert n > CANDIDATES_PER_DECISION  # the tube: thousands per threat
        # counts: every k-th plus the chosen one, and no more than the cap
        assert idx.size <= CANDIDATES_PER_DECISION
        assert np.all((idx >= 0) & (idx < n)) and np.all(np.diff(idx) > 0)
        k = int(np.ceil(n / (CANDIDATES_PER_DECISION - 1)))
        every_k = np.arange(0, n, k)
        assert np.all(np.isin(every_k, idx)) and idx.size - every_k.size in (0, 1)
        # the aiming point is a logged candidate, and a kept one
        hit = np.flatnonzero(np.all(pts == r.dec_aiming[g], axis=1))
        assert hit.size >= 1 and kept[hit].all()
        # some pruned and some kept: the log shows both
        assert 0 < kept.sum() < kept.size


def test_tube_verdicts_are_the_flight_check(sim1, tube_run):
    """Recompute the check of eqs. (12)-(14) on the logged points from the logged
    estimates (no screen), and the ranking: no kept candidate is nearer the goal
    (eq. 11) than the chosen one, which is the first passing in d_s order."""
    r = tube_run
    prm = sim1.params
    v_avg, step = prm.guidance_speed_mps, prm.guidance.detect_step
    nominal = np.flatnonzero(r.dec_avoid & (r.dec_fallback == ""))
    for g in nominal[:: max(1, nominal.size // 6)]:
        _, pts, kept = _block(r, g)
        P, V, A, R = _estimates(r, g)
        clear = path_clearances(r.dec_uav_position[g], pts, P, V, A, R, v_avg, step)
        assert np.array_equal(clear > 0.0, kept)
        d_s = np.linalg.norm(pts - r.goal, axis=1)
        d_chosen = float(np.linalg.norm(r.dec_aiming[g] - r.goal))
        assert np.all(d_s[kept] >= d_chosen - 1e-6)
        assert int(r.dec_n_pruned[g]) >= int(np.sum(~kept & (d_s < d_chosen - 1e-6)))


def test_logging_does_not_change_the_flight(sim1, tube_run):
    quiet = simulate(sim1, "tube", log_candidates=0)
    for name in ("state", "desired", "dec_aiming", "dec_n_pruned", "dec_fallback", "separation"):
        a, b = getattr(quiet, name), getattr(tube_run, name)
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), name
    assert quiet.summary() == {**tube_run.summary(), "wall_time_s": quiet.summary()["wall_time_s"]}
    assert quiet.dec_cand_points.shape == (0, 3)
    assert np.all(quiet.dec_cand_offsets == 0)


def test_candidates_round_trip_npz(tube_run, tmp_path):
    back = RunResult.load(tube_run.save(tmp_path / "run.npz"))
    for name in ("dec_cand_offsets", "dec_cand_index", "dec_cand_points", "dec_cand_kept"):
        a, b = getattr(tube_run, name), getattr(back, name)
        assert a.dtype.kind == b.dtype.kind and np.array_equal(a, b), name


def test_cone_logs_all_its_candidates_with_its_pruning(sim1):
    r = simulate(sim1, "cone")
    prm = sim1.params.cone
    nominal = np.flatnonzero(r.dec_avoid & (r.dec_fallback == ""))
    assert nominal.size >= 10
    for g in nominal:
        idx, pts, kept = _block(r, g)
        n = int(r.dec_n_candidates[g])
        assert n == prm.n_phi * int(np.sum(r.dec_threat_ids[g] >= 0))
        assert np.array_equal(idx, np.arange(n))  # 36 per threat: nothing decimated
        hit = np.flatnonzero(np.all(pts == r.dec_aiming[g], axis=1))
        assert hit.size == 1 and kept[hit[0]]
    # one decision recomputed: the short-term clearance over (t1, t1 + prune_horizon]
    g = int(nominal[0])
    _, pts, kept = _block(r, g)
    P, V, A, R = _estimates(r, g)
    assert P.shape[0] == 1  # Sim I: one obstacle, so t1 is the decision's single t1
    from tubeavoid.guidance.cone import cone_spheres
    from tubeavoid.guidance.prediction import first_collision_times

    t1 = first_collision_times(r.dec_uav_position[g], r.dec_uav_velocity[g], P, V, A, R,
                               prm.detect_step, prm.detect_horizon)
    _, t_ref = cone_spheres(r.dec_uav_position[g], P, V, A, R, t1)
    clear = short_term_clearance(pts, P, V, A, R, prm.detect_step, prm.prune_horizon_s,
                                 t_start=t_ref[0])
    assert np.array_equal(clear >= -COVER_TOLERANCE_M, kept)


def test_mask_verdict_takes_rows():
    v = MaskVerdict(np.array([True, False, True, False]))
    assert v(np.array([3, 0, 2])).tolist() == [False, True, True]


def test_tube_safe_logs_the_points_it_checks_and_flies(sim1):
    """tube-safe's candidates are the look-ahead-pushed points its checks fly;
    the aiming point of each nominal decision is one of them, and kept."""
    r = simulate(sim1, "tube-safe")
    nominal = np.flatnonzero(r.dec_avoid & (r.dec_fallback == ""))
    assert nominal.size >= 10
    for g in nominal:
        _, pts, kept = _block(r, g)
        hit = np.flatnonzero(np.all(pts == r.dec_aiming[g], axis=1))
        assert hit.size >= 1 and kept[hit].all()
        assert 0 < kept.sum() < kept.size
