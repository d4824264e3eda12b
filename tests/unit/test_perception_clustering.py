"""cluster_points equals scipy's single linkage cut at the cutoff (fcluster, distance)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _synthetic_clouds import scan_spheres
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.cluster.hierarchy import fcluster, linkage
from scipy.spatial.distance import pdist

from tubeavoid.perception import clustering
from tubeavoid.perception.clustering import cluster_points

CUT = 0.4


def scipy_labels(x: np.ndarray, cutoff: float) -> np.ndarray:
    if x.shape[0] == 1:
        return np.zeros(1, dtype=int)
    # condensed distances: a raw (3, 3) cloud would look like a distance matrix to scipy
    return fcluster(linkage(pdist(x), "single"), t=cutoff, criterion="distance")


def same_partition(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal up to relabelling: the label pairs form a bijection."""
    pairs = set(zip(a.tolist(), b.tolist(), strict=True))
    return len(pairs) == len(set(a.tolist())) == len(set(b.tolist()))


def assert_first_row_order(labels: np.ndarray) -> None:
    valid = labels[labels >= 0]
    _, first = np.unique(valid, return_index=True)
    assert np.array_equal(valid[np.sort(first)], np.arange(first.size))


@st.composite
def clouds(draw):
    """Small clouds with ties: grid points (exact cutoff distances, duplicates),
    collinear chains with spacing at, just below and just above the cutoff,
    dense blobs (many points per cell), uniform floats, and clusters scattered
    over a huge extent (cell keys beyond int64: the rank-compressed grid)."""
    kind = draw(st.sampled_from(["grid", "line", "blob", "float", "huge"]))
    n = draw(st.integers(0, 60))
    if kind == "grid":
        step = draw(st.sampled_from([0.1, 0.2, 0.4]))
        ijk = draw(st.lists(st.tuples(*[st.integers(0, 6)] * 3), min_size=n, max_size=n))
        return np.array(ijk, dtype=float).reshape(-1, 3) * step
    if kind == "line":
        gaps = draw(
            st.lists(
                st.sampled_from([0.0, 0.2, 0.4, np.nextafter(0.4, 0), np.nextafter(0.4, 1), 0.7]),
                min_size=max(n - 1, 0),
                max_size=max(n - 1, 0),
            )
        )
        s = np.concatenate([[0.0], np.cumsum(gaps)]) if n else np.zeros(0)
        d = np.array(draw(st.sampled_from([(1.0, 0, 0), (0, 1.0, 0), (0.6, 0.8, 0), (0, 0, 1.0)])))
        return s[:, None] * d[None, :]
    if kind == "huge":
        # A few anchors anywhere in the accepted box, points within 1 m of them.
        k = draw(st.integers(1, 4))
        anchors = draw(
            st.lists(
                st.tuples(*[st.floats(-9.9e5, 9.9e5, allow_nan=False, width=64)] * 3),
                min_size=k,
                max_size=k,
            )
        )
        which = draw(st.lists(st.integers(0, k - 1), min_size=n, max_size=n))
        local = draw(
            st.lists(
                st.tuples(*[st.sampled_from([0.0, 0.2, 0.4, 0.45, np.nextafter(0.4, 1)])] * 3),
                min_size=n,
                max_size=n,
            )
        )
        return np.array(anchors)[np.array(which, dtype=int)] + np.array(local).reshape(-1, 3)
    scale = 0.6 if kind == "blob" else 3.0
    pts = draw(
        st.lists(
            st.tuples(*[st.floats(0.0, scale, allow_nan=False, width=64)] * 3),
            min_size=n,
            max_size=n,
        )
    )
    return np.array(pts, dtype=float).reshape(-1, 3)


@settings(max_examples=200, deadline=None)
@given(clouds())
def test_matches_scipy_single_linkage(x):
    labels = cluster_points(x, CUT)
    assert labels.shape == (x.shape[0],)
    assert labels.dtype.kind == "i"
    if x.shape[0] == 0:
        return
    assert labels.min() == 0
    assert same_partition(labels, scipy_labels(x, CUT))
    assert_first_row_order(labels)


def test_tie_at_cutoff_links_like_fcluster():
    x = np.array([[0.0, 0.0, 0.0], [0.4, 0.0, 0.0]])
    assert np.array_equal(cluster_points(x, 0.4), [0, 0])
    assert np.array_equal(cluster_points(x, np.nextafter(0.4, 0.0)), [0, 1])
    assert same_partition(cluster_points(x, 0.4), scipy_labels(x, 0.4))


def test_zero_one_two_points():
    assert cluster_points(np.zeros((0, 3))).shape == (0,)
    assert cluster_points(np.zeros(0)).shape == (0,)
    assert np.array_equal(cluster_points(np.array([[1.0, 2.0, 3.0]])), [0])
    assert np.array_equal(cluster_points(np.array([[0, 0, 0], [0, 0, 0.39]])), [0, 0])
    assert np.array_equal(cluster_points(np.array([[0, 0, 0], [0, 0, 0.41]])), [0, 1])


def test_nonfinite_rows_labelled_minus_one():
    x = np.array(
        [[0, 0, 0], [np.nan, 0, 0], [0.3, 0, 0], [np.inf, 1, 1], [5, 5, 5], [0, -np.inf, 0]]
    )
    labels = cluster_points(x, CUT)
    assert np.array_equal(labels, [0, -1, 0, -1, 1, -1])
    assert np.array_equal(cluster_points(np.full((3, 3), np.nan)), [-1, -1, -1])


@pytest.mark.parametrize(
    "bad", [np.zeros((4, 2)), np.zeros((2, 3, 1)), np.zeros(3), np.zeros((3, 4))]
)
def test_bad_shape_raises(bad):
    with pytest.raises(ValueError):
        cluster_points(bad)


@pytest.mark.parametrize("cutoff", [0.0, -1.0, np.nan, np.inf])
def test_bad_cutoff_raises(cutoff):
    with pytest.raises(ValueError):
        cluster_points(np.zeros((3, 3)), cutoff)


def _cap_cloud(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    centers = rng.uniform(-7.0, 7.0, (3, 3))
    centers[np.linalg.norm(centers, axis=1) < 3.0] += 4.0
    pts, _ = scan_spheres(np.zeros(3), centers, rng.uniform(0.5, 1.5, 3), res_deg=1.0)
    return pts


@pytest.mark.parametrize("seed", range(4))
def test_dense_lidar_caps_match_scipy(seed):
    x = _cap_cloud(seed)[:2500]
    assert x.shape[0] > 300
    assert same_partition(cluster_points(x, CUT), scipy_labels(x, CUT))


def _cap(rng: np.random.Generator, n: int, radius: float) -> np.ndarray:
    """n points on the 20-degree cap about +x of a sphere of ``radius`` at 0."""
    cos_t = rng.uniform(np.cos(np.radians(20.0)), 1.0, n)
    phi = rng.uniform(0.0, 2.0 * np.pi, n)
    sin_t = np.sqrt(1.0 - cos_t**2)
    u = np.stack([cos_t, sin_t * np.cos(phi), sin_t * np.sin(phi)], axis=1)
    u[0] = [1.0, 0.0, 0.0]
    return radius * u


@pytest.mark.parametrize("gap", [0.399, 0.42])
def test_dense_concentric_caps_match_scipy(gap):
    """Close-range density: fine cells of tens to hundreds of points. Two
    concentric caps ``gap`` apart radially are linked exactly when gap <=
    cutoff. At 0.42 m the bounding boxes of facing cells are still closer than
    the cutoff, so their cell pairs are decided point by point."""
    rng = np.random.default_rng(3)
    x = np.vstack([_cap(rng, 1500, 0.5), _cap(rng, 1500, 0.5 + gap)])
    labels = cluster_points(x, CUT)
    assert same_partition(labels, scipy_labels(x, CUT))
    assert labels.max() + 1 == (1 if gap <= CUT else 2)


def test_chain_links_distant_ends():
    """Single linkage is transitive: a 0.3 m-step chain 30 m long is one cluster."""
    s = np.arange(101) * 0.3
    x = np.stack([s, np.zeros_like(s), np.zeros_like(s)], axis=1)
    assert np.all(cluster_points(x, CUT) == 0)
    x[50:, 0] += 0.11  # one gap of 0.41 m splits it in two
    assert np.array_equal(np.unique(cluster_points(x, CUT)), [0, 1])


@pytest.mark.parametrize("seed", range(6))
def test_dense_blobs_two_cells_apart_match_scipy(seed):
    """Dense blobs whose surface gaps (0.30 to 0.50 m) span one to two cells:
    links between components two cells apart (found from outside the largest
    component, after the component-box filter) decide the partition."""
    rng = np.random.default_rng(seed)
    centres = [np.zeros(3)]
    while len(centres) < 5:
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        c = centres[rng.integers(len(centres))] + d * (0.6 + rng.uniform(0.30, 0.50))
        if all(np.linalg.norm(c - o) > 0.9 for o in centres):
            centres.append(c)
    u = rng.normal(size=(2500, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    x = np.array(centres)[rng.integers(0, 5, 2500)] + 0.3 * u * rng.uniform(0, 1, (2500, 1))
    labels = cluster_points(x, CUT)
    assert same_partition(labels, scipy_labels(x, CUT))


def _cloud(shape: str, rng: np.random.Generator, n: int) -> np.ndarray:
    """Random clouds of many shapes, around the cutoff's scale."""
    if shape == "uniform":
        return rng.uniform(0.0, 0.22 * n ** (1 / 3), (n, 3))
    if shape == "blobs":
        c = rng.uniform(0.0, 8.0, (6, 3))
        return c[rng.integers(0, 6, n)] + rng.normal(0.0, rng.uniform(0.05, 0.6), (n, 3))
    if shape == "plane":
        uv = rng.uniform(0.0, 0.1 * np.sqrt(n), (n, 2))
        basis = np.linalg.qr(rng.normal(size=(3, 3)))[0][:, :2]
        return uv @ basis.T + rng.normal(0.0, 0.01, (n, 3))
    if shape == "lines":
        t = rng.uniform(0.0, 0.35 * n / 4, n)
        d = rng.normal(size=(4, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        k = rng.integers(0, 4, n)
        return t[:, None] * d[k] + rng.uniform(-3.0, 3.0, (4, 3))[k]
    if shape == "shells":
        u = rng.normal(size=(n, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        r = rng.choice([1.0, 1.38, 1.43], n)
        return u * r[:, None]
    if shape == "duplicates":
        base = rng.uniform(0.0, 3.0, (n // 40, 3))
        return base[rng.integers(0, base.shape[0], n)]
    raise ValueError(shape)


SHAPES = ["uniform", "blobs", "plane", "lines", "shells", "duplicates"]


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("seed", range(3))
def test_random_shapes_match_scipy(shape, seed):
    rng = np.random.default_rng(100 + seed)
    x = _cloud(shape, rng, int(rng.integers(1500, 3000)))
    labels = cluster_points(x, CUT)
    assert same_partition(labels, scipy_labels(x, CUT))
    assert_first_row_order(labels)


@pytest.mark.parametrize("shape", SHAPES)
def test_cutoff_at_an_exact_pair_distance_matches_scipy(shape):
    """Ties: the cutoff set to computed pair distances of the cloud itself
    (a rounding difference from pdist, e.g. a fused multiply-add, would split
    or join differently), then to the next float below."""
    rng = np.random.default_rng(7)
    x = _cloud(shape, rng, 1200)
    d = pdist(x)
    z = linkage(d, "single")
    # Merge heights are pair distances at which the partition changes.
    for h in rng.choice(z[:, 2][(z[:, 2] > 0.05) & (z[:, 2] < 1.0)], 6, replace=False):
        for cut in (h, np.nextafter(h, 0.0)):
            ref = fcluster(z, t=cut, criterion="distance")
            assert same_partition(cluster_points(x, cut), ref), cut


def test_random_pairs_tie_exactly_at_their_distance():
    """Two-point clouds at random offsets, cutoff = their pdist distance:
    always linked; one float lower: never (2000 pairs, all cell offsets)."""
    rng = np.random.default_rng(11)
    for _ in range(2000):
        a = rng.uniform(-50.0, 50.0, 3)
        b = a + rng.normal(size=3) * rng.uniform(0.01, 1.0)
        x = np.array([a, b])
        cut = pdist(x)[0]
        assert np.array_equal(cluster_points(x, cut), [0, 0])
        assert np.array_equal(cluster_points(x, np.nextafter(cut, 0.0)), [0, 1])


def test_links_two_fine_cells_apart_on_every_axis():
    """Points within the cutoff can lie in cells two apart per axis (corner
    offsets included): a pair at exactly the cutoff along the body diagonal."""
    cut = 0.5
    d = np.full(3, cut / np.sqrt(3.0))
    for a in (np.zeros(3), np.full(3, 0.251), np.array([0.1, 0.26, 0.0])):
        x = np.array([a, a + d, a + 1.01 * d])
        assert same_partition(cluster_points(x, cut), scipy_labels(x, cut))


def test_dense_duplicate_stacks():
    """Thousands of exact duplicates in two stacks: one cell each, a single
    pair test decides them (exactly at, and just beyond, the cutoff)."""
    for sep, k in ((0.4, 1), (np.nextafter(0.4, 1.0), 2)):
        x = np.repeat([[0.0, 0.0, 0.0], [sep, 0.0, 0.0]], 2000, axis=0)
        labels = cluster_points(x, CUT)
        assert labels.max() + 1 == k
        assert np.array_equal(labels[:2000], np.zeros(2000))


def test_huge_sparse_cloud_uses_compressed_cells_and_matches_scipy():
    """Clusters scattered over +-1e6 m: the padded key space (> 2^62 cells)
    is rank-compressed per axis; partitions, ties included, are scipy's."""
    rng = np.random.default_rng(5)
    anchors = rng.uniform(-1e6, 1e6, (300, 3))
    local = rng.choice([0.0, 0.2, 0.4, 0.45], (300 * 8, 3))
    x = np.repeat(anchors, 8, axis=0) + local
    x = x[np.all(np.abs(x) <= clustering.COORD_MAX_M, axis=1)]
    side = 0.5 * CUT * (1.0 + clustering._CELL_SLACK)
    space = 8.0 * np.prod(np.floor(np.ptp(x, axis=0) / side) // 2 + 3)
    assert space > clustering._KEY_SPACE_MAX
    assert same_partition(cluster_points(x, CUT), scipy_labels(x, CUT))


def test_coordinate_bounds():
    """|x| <= 1e6 m and <= 1e12 cutoffs: beyond, a ValueError naming the bound;
    NaN and inf rows stay label -1 whatever their other coordinates."""
    big = clustering.COORD_MAX_M
    with pytest.raises(ValueError, match="COORD_MAX_M"):
        cluster_points(np.array([[1e300, 0.0, 0.0], [-1e300, 0.0, 0.0]]))
    with pytest.raises(ValueError, match="COORD_MAX_M = 1e\\+06 m"):
        cluster_points(np.array([[0.0, np.nextafter(big, np.inf), 0.0]]))
    with pytest.raises(ValueError, match="COORD_PER_CUTOFF_MAX"):
        cluster_points(np.array([[0.0, 0.0, 1.0]]), 1e-13)
    x = np.array([[np.nan, 1e300, 0.0], [np.inf, 0.0, 0.0], [0.0, 0.0, 0.0]])
    assert np.array_equal(cluster_points(x), [-1, -1, 0])
    # At the bounds (|x| = 1e6 m, cutoff 1e-6 m = 1e6 / 1e12) ties are still
    # exact: cutoffs at merge heights of the cloud and one float below.
    cut = 1e-6
    a = np.array([big, -big, big])
    rng = np.random.default_rng(2)
    ulp = big - np.nextafter(big, 0.0)  # about 1.2e-10 m
    x = a - np.sign(a) * rng.integers(0, 60000, (400, 3)) * ulp  # inwards
    heights = linkage(pdist(x), "single")[:, 2]
    for t in (cut, *rng.choice(heights[heights >= cut], 3, replace=False)):
        for t2 in (t, np.nextafter(t, 0.0)):
            if t2 >= cut:
                labels = cluster_points(x, t2)
                assert 1 < labels.max() + 1 < 400
                assert same_partition(labels, scipy_labels(x, t2))


def test_close_range_lidar_scan_matches_scipy():
    """A real close-range scan of the project's LiDAR (sphere surface 0.3 m
    away: hundreds of returns per cell), every return kept."""
    from tubeavoid.params import LidarParams
    from tubeavoid.world.lidar import lidar_scan

    lp = LidarParams(azimuth_resolution_deg=1.5, elevation_resolution_deg=1.5)
    pts = lidar_scan(np.zeros(3), np.array([[1.3, 0.2, -0.1]]), np.array([1.0]), lp).points
    assert 2000 < pts.shape[0] < 6000
    labels = cluster_points(pts, CUT)
    assert same_partition(labels, scipy_labels(pts, CUT))
    assert labels.max() == 0


def test_squared_limit_is_the_exact_sqrt_threshold():
    """s <= _squared_limit(c) exactly when sqrt(s) <= c: the largest such s."""
    rng = np.random.default_rng(4)
    cuts = [0.4, 1e-6, 1e-300, 1e200, 5e-324, *np.exp(rng.uniform(-30.0, 30.0, 500))]
    for c in cuts:
        s = clustering._squared_limit(float(c))
        assert math.sqrt(s) <= c < math.sqrt(math.nextafter(s, math.inf))


@pytest.mark.parametrize("beyond", [False, True])
def test_dense_cells_joined_by_their_last_pair(beyond):
    """Two dense cells (200 points each, more than one counted chunk) whose
    only pair within the cutoff is the last point of each: the cells are
    linked exactly when that pair is (a tie at the cutoff links; one step
    beyond does not)."""
    rng = np.random.default_rng(3)
    a = rng.uniform(0.0, 0.05, (200, 3))
    b = rng.uniform(0.0, 0.05, (200, 3)) + [0.6, 0.0, 0.0]
    a[-1] = [0.1, 0.025, 0.025]
    b[-1] = [0.5, 0.025, 0.025]  # pdist 0.4 exactly (0.5 - 0.1 rounds to 0.4)
    if beyond:
        b[-1, 0] = math.nextafter(0.5, 1.0)
    x = np.vstack([a, b])
    d_last = pdist(x[[199, 399]])[0]
    assert (d_last > CUT) if beyond else (d_last == CUT)
    others = np.linalg.norm(x[:200, None, :] - x[None, 200:, :], axis=2)
    others[199, 199] = np.inf
    assert others.min() > CUT + 0.04
    labels = cluster_points(x, CUT)
    assert labels.max() + 1 == (2 if beyond else 1)
    assert same_partition(labels, scipy_labels(x, CUT))
