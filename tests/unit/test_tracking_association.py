"""Table 2 cases and the two-stage cluster-to-track association."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tubeavoid.tracking.association import associate, classify_cl, trajectory_samples

CUT, GATE = 0.4, 2.0


@pytest.mark.parametrize(
    ("n_prev", "n_now", "case"),
    [(0, 1, "CL1"), (0, 3, "CL1"), (1, 2, "CL2"), (2, 5, "CL2"), (2, 0, "CL3"), (1, 0, "CL3"),
     (3, 2, "CL4"), (5, 1, "CL4"), (2, 2, "CL5"), (1, 1, "CL5"), (0, 0, "CL6")],
)  # fmt: skip
def test_classify_cl_table2(n_prev, n_now, case):
    assert classify_cl(n_prev, n_now) == case


def _state(r, v, a=(0.0, 0.0, 0.0)):
    return np.concatenate([r, v, a]).astype(float)


def _shell(center, radius, n=300, seed=0, facing=(-1.0, 0.0, 0.0)):
    """Points on the hemisphere of a sphere facing ``facing``."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    u[u @ np.asarray(facing) < 0] *= -1.0
    return np.asarray(center, float) + radius * u


def _run(states, radii, converged, clusters, prev=None, dt=0.05):
    samples = np.array([trajectory_samples(x, dt, 6) for x in states])
    prev = np.array([x[:3] for x in states]) if prev is None else np.asarray(prev, float)
    centers = np.array([c.mean(axis=0) for c in clusters])
    extents = np.array(
        [np.linalg.norm(c - m, axis=1).max() for c, m in zip(clusters, centers, strict=True)]
    )
    return associate(samples, np.asarray(radii, float), prev, np.asarray(converged), clusters,
                     centers, extents, CUT, GATE)  # fmt: skip


def test_trajectory_samples_follow_eq2():
    x = _state([1.0, 2.0, 3.0], [2.0, 0.0, -1.0], [0.0, 4.0, 0.0])
    s = trajectory_samples(x, 0.05, 6)
    assert s.shape == (6, 3)
    assert np.allclose(s[0], [1.0, 2.0, 3.0])
    assert np.allclose(s[-1], [1.1, 2.0 + 0.5 * 4.0 * 0.05**2, 2.95])
    assert np.allclose(np.diff(s[:, 0]), 0.02)  # 2 m/s over 0.01 s steps


def test_merge_test_uses_the_predicted_sphere_surface():
    """A converged 1 m sphere: a cluster on its predicted surface merges; one whose
    nearest point is 0.45 m off that surface does not (d_ct = 0.4 m)."""
    x = _state([10.0, 0.0, 0.0], [0.0, 4.0, 0.0])  # moves 0.2 m per scan
    on = _shell([10.0, 0.2, 0.0], 1.0)
    off = _shell([10.0, 0.2 + 2.0 + 0.45, 0.0], 1.0, facing=(0.0, -1.0, 0.0))
    assoc = _run([x], [1.0], [True], [on, off])
    assert [j for j, _ in assoc.rows[0]] == [0]
    assert assoc.whole_cluster(0, [on, off]) == 0
    assert assoc.new_clusters.tolist() == [1]
    off_close = _shell([10.0, 0.2 + 2.0 + 0.35, 0.0], 1.0, facing=(0.0, -1.0, 0.0))
    assert [j for j, _ in _run([x], [1.0], [True], [off_close]).rows[0]] == [0]


def test_converged_track_takes_cluster_on_its_path_not_nearest_centre():
    """A fast converged track moves 0.5 m per scan; a transient track at rest sits
    nearer its new cluster. Eq. (15) alone would swap them."""
    fast = _state([0.0, 0.0, 0.0], [10.0, 0.0, 0.0])
    still = _state([0.6, 0.1, 0.0], [0.0, 0.0, 0.0])
    c_fast = _shell([0.5, 0.0, 0.0], 0.05, n=20, seed=1)
    c_still = _shell([0.6, 0.5, 0.0], 0.05, n=20, seed=2)
    assoc = _run([fast, still], [0.05, 0.05], [True, False], [c_fast, c_still])
    assert [[j for j, _ in r] for r in assoc.rows] == [[0], [1]]
    assoc15 = _run([fast, still], [0.05, 0.05], [False, False], [c_fast, c_still])
    assert [[j for j, _ in r] for r in assoc15.rows] == [[1], [0]]


def test_merged_cluster_is_split_by_nearest_predicted_surface():
    """Two converged spheres whose clouds touch (0.2 m gap) form one cluster."""
    a = _state([10.0, -1.1, 0.0], [0.0, 0.0, 0.0])
    b = _state([10.0, 1.1, 0.0], [0.0, 0.0, 0.0])
    pa = _shell([10.0, -1.1, 0.0], 1.0, seed=3)
    pb = _shell([10.0, 1.1, 0.0], 1.0, seed=4)
    merged = np.concatenate([pa, pb])
    assoc = _run([a, b], [1.0, 1.0], [True, True], [merged])
    (ja, ra), (jb, rb) = assoc.rows[0][0], assoc.rows[1][0]
    assert ja == jb == 0
    assert np.array_equal(np.sort(ra), np.arange(300))
    assert np.array_equal(np.sort(rb), np.arange(300, 600))
    assert assoc.whole_cluster(0, [merged]) is None
    assert assoc.new_clusters.size == 0


def test_points_beyond_the_predicted_sphere_become_a_new_cluster():
    """A new 0.5 m sphere touches a tracked 1 m sphere (0.1 m gap): one cluster.
    The track takes the points within d_ct of its predicted surface (all its
    own and the new sphere's nearest few); the rest is a piece that a transient
    track or a new track can take."""
    x = _state([10.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    own = _shell([10.0, 0.0, 0.0], 1.0, seed=6)
    new = _shell([10.0, 1.6, 0.0], 0.5, n=100, seed=7)
    merged = np.concatenate([own, new])
    assoc = _run([x], [1.0], [True], [merged])
    ((j, r),) = assoc.rows[0]
    near = np.linalg.norm(new - [10.0, 0.0, 0.0], axis=1) <= 1.0 + CUT
    assert j == 0
    assert np.array_equal(r, np.concatenate([np.arange(300), 300 + np.flatnonzero(near)]))
    assert assoc.n_input == 1 and len(assoc.pieces) == 1
    assert assoc.new_clusters.tolist() == [1]
    assert np.array_equal(assoc.cluster(1, [merged]), new[~near])
    assert (~near).sum() > 50


def test_track_takes_all_pieces_of_its_cloud():
    """An occluder cuts a tracked sphere's cloud in two: both pieces are its."""
    x = _state([10.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    shell = _shell([10.0, 0.0, 0.0], 1.5, n=400, seed=5)
    top, bottom = shell[shell[:, 2] < -0.3], shell[shell[:, 2] > 0.3]
    assoc = _run([x], [1.5], [True], [top, bottom])
    assert sorted(j for j, _ in assoc.rows[0]) == [0, 1]
    assert assoc.points(0, [top, bottom]).shape[0] == top.shape[0] + bottom.shape[0]


def test_transient_tracks_one_cluster_each_within_gate():
    t1 = _state([0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    t2 = _state([0.2, 0.0, 0.0], [0.0, 0.0, 0.0])
    c = _shell([0.1, 0.0, 0.0], 0.05, n=10)
    assoc = _run([t1, t2], [0.05, 0.05], [False, False], [c])
    assert sorted(len(r) for r in assoc.rows) == [0, 1]  # the cluster goes to one track
    far = _shell([5.0, 0.0, 0.0], 0.05, n=10)
    assoc = _run([t1, t2], [0.05, 0.05], [True, False], [far])
    assert assoc.rows == ((), ())  # beyond the predicted sphere and the gate
    assert assoc.new_clusters.tolist() == [0]


def test_transient_conflict_resolved_by_distance():
    t1 = _state([0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    t2 = _state([0.3, 0.0, 0.0], [0.0, 0.0, 0.0])
    c0 = _shell([0.25, 0.0, 0.0], 0.01, n=10)
    c1 = _shell([0.05, 0.0, 0.0], 0.01, n=10)
    assoc = _run([t1, t2], [0.01, 0.01], [False, False], [c0, c1])
    assert [[j for j, _ in r] for r in assoc.rows] == [[1], [0]]


def test_empty_inputs():
    none = associate(np.zeros((0, 6, 3)), np.zeros(0), np.zeros((0, 3)), np.zeros(0, bool),
                     [np.zeros((3, 3))], np.zeros((1, 3)), np.zeros(1), CUT, GATE)  # fmt: skip
    assert none.rows == () and none.new_clusters.tolist() == [0]
    lost = associate(np.zeros((2, 6, 3)), np.ones(2), np.zeros((2, 3)), np.ones(2, bool), [],
                     np.zeros((0, 3)), np.zeros(0), CUT, GATE)  # fmt: skip
    assert lost.rows == ((), ()) and lost.new_clusters.size == 0


@pytest.mark.parametrize("seed", range(5))
def test_within_reach_matches_pairwise_decision(seed):
    """The expanded-distance reach test decides every point as the pairwise
    formula does, points placed on the reach sphere (rounding ties) included."""
    from tubeavoid.tracking.association import _within_reach

    rng = np.random.default_rng(seed)
    samples = rng.uniform(-40.0, 40.0, 3) + np.linspace(0.0, 1.0, 6)[:, None] * rng.normal(size=3)
    reach = float(rng.uniform(1.0, 5.0))
    u = rng.normal(size=(4000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    on = samples[rng.integers(0, 6, 4000)] + reach * u  # on a reach sphere, up to rounding
    off = samples[0] + rng.uniform(-2.0 * reach, 2.0 * reach, (4000, 3))
    pts = np.vstack([on, off])
    d = pts[:, None, :] - samples[None, :, :]
    ref = np.min(np.einsum("ijk,ijk->ij", d, d), axis=1) <= reach * reach
    got = _within_reach(pts, samples, reach)
    assert np.array_equal(got, ref)
    assert 0 < ref[:4000].sum() < 4000  # the ties fall on both sides


def test_within_reach_of_no_points_is_empty():
    from tubeavoid.tracking.association import _within_reach

    got = _within_reach(np.zeros((0, 3)), np.zeros((6, 3)), 1.0)
    assert got.shape == (0,) and got.dtype == bool


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 8))
def test_within_reach_is_the_pairwise_distance_test(seed, n_samples):
    """The compiled reach test gives min_s |p - s| <= reach pair by pair, also
    for points placed exactly at the reach of a sample."""
    from tubeavoid.tracking.association import _within_reach

    rng = np.random.default_rng(seed)
    samples = rng.uniform(-5.0, 5.0, (n_samples, 3))
    pts = rng.uniform(-8.0, 8.0, (500, 3))
    u = rng.normal(size=(50, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    pts[:50] = samples[rng.integers(0, n_samples, 50)] + 2.5 * u  # on the boundary
    d2 = ((pts[:, None, :] - samples[None, :, :]) ** 2).sum(axis=2)
    want = (d2 <= 2.5 * 2.5).any(axis=1)
    got = _within_reach(pts, samples, 2.5)
    # Exactly on the boundary the rounding of |p - s|^2 decides; elsewhere it must agree.
    clear = np.abs(np.sqrt(d2.min(axis=1)) - 2.5) > 1e-9
    assert np.array_equal(got[clear], want[clear])
    assert got.dtype == bool and got.shape == (500,)
    assert not _within_reach(np.zeros((0, 3)), samples, 1.0).size


def test_shared_cluster_points_go_to_the_nearest_predicted_surface():
    """Two tracks reaching one cluster: every point goes to the track whose
    predicted surface (radius rho about the centre now) is nearest; a point
    only one track reaches goes to that one."""
    from tubeavoid.tracking.association import _nearest_surface

    rng = np.random.default_rng(3)
    now = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0]])
    rho = np.array([1.0, 1.5])
    pts = rng.uniform(-2.0, 5.0, (400, 3))
    within = rng.random((400, 2)) < 0.8
    pick, reached = _nearest_surface(pts, now, rho, within)
    surf = np.abs(np.linalg.norm(pts[:, None, :] - now[None], axis=2) - rho)
    want = np.argmin(np.where(within, surf, np.inf), axis=1)
    assert np.array_equal(reached, within.any(axis=1))
    assert np.array_equal(pick[reached], want[reached])
    only_second = within[:, 1] & ~within[:, 0]
    assert np.all(pick[only_second] == 1)


def test_rows_by_owner_groups_the_rows_as_flatnonzero():
    from tubeavoid.tracking.association import _rows_by_owner

    rng = np.random.default_rng(3)
    pick = rng.integers(0, 3, 1000)
    reached = rng.random(1000) < 0.8
    order, bounds = _rows_by_owner(pick, reached, 3)
    for k in range(3):
        want = np.flatnonzero(reached & (pick == k))
        assert want.size > 200
        np.testing.assert_array_equal(order[bounds[k] : bounds[k + 1]], want)
    np.testing.assert_array_equal(order[bounds[3] :], np.flatnonzero(~reached))
    assert bounds[0] == 0 and bounds[-1] == 1000


def test_within_reach_skips_only_points_outside_the_samples_ball():
    """Points just outside the samples' bounding ball plus the reach are out of
    reach; points at the reach of the outermost samples, on the ball's side,
    are decided pair by pair exactly as the formula decides them."""
    from tubeavoid.tracking.association import _within_reach

    samples = np.array([[10.0, 0.0, 0.0], [11.0, 0.0, 0.0], [12.0, 0.0, 0.0]])
    reach = 2.0
    # Along +x beyond the last sample and along -x before the first one.
    run = np.linspace(1.999, 2.001, 201)
    x = np.concatenate([12.0 + run, 10.0 - run])
    pts = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
    d = pts[:, None, :] - samples[None, :, :]
    want = np.min(np.einsum("ijk,ijk->ij", d, d), axis=1) <= reach * reach
    got = _within_reach(pts, samples, reach)
    np.testing.assert_array_equal(got, want)
    assert 90 <= int(got.sum()) <= 220  # about half of each run is within reach
