"""cluster_points equals scipy's single linkage cut at the cutoff (fcluster, distance)."""

from __future__ import annotations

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
    and dense blobs that take the cell-contraction path."""
    kind = draw(st.sampled_from(["grid", "line", "blob", "float"]))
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
    scale = 0.6 if kind == "blob" else 3.0
    pts = draw(
        st.lists(
            st.tuples(*[st.floats(0.0, scale, allow_nan=False, width=64)] * 3),
            min_size=n,
            max_size=n,
        )
    )
    return np.array(pts, dtype=float).reshape(-1, 3)


@settings(max_examples=150, deadline=None)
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


def test_fallback_paths_match_scipy(monkeypatch):
    """Exhaustive-pass nearest-neighbour branch, the scipy union-find hand-over,
    and the kd-tree path for coordinates too large for exact binning."""
    rng = np.random.default_rng(7)
    blobs = rng.uniform(0.0, 2.0, (6, 3))
    x = blobs[rng.integers(0, 6, 800)] + rng.normal(0.0, 0.08, (800, 3))
    ref = scipy_labels(x, CUT)
    monkeypatch.setattr(clustering, "_EXHAUSTIVE_CHUNK", 4)
    assert same_partition(cluster_points(x, CUT), ref)
    # Every point-by-point cell pair through the bounding-box narrowing, and
    # every narrowed remainder through the kd-tree test.
    monkeypatch.setattr(clustering, "_FILTERED_PAIR_MIN", 4)
    assert same_partition(cluster_points(x, CUT), ref)
    monkeypatch.setattr(clustering, "_FILTERED_PAIR_MIN", 0)
    assert same_partition(cluster_points(x, CUT), ref)
    monkeypatch.setattr(clustering, "_UNION_FIND_ROUNDS", 1)
    assert same_partition(cluster_points(x, CUT), ref)
    monkeypatch.undo()
    far = x + 1e9
    assert same_partition(cluster_points(far, CUT), scipy_labels(far, CUT))


def _cap(rng: np.random.Generator, n: int, radius: float) -> np.ndarray:
    """n points on the 20-degree cap about +x of a sphere of ``radius`` at 0."""
    cos_t = rng.uniform(np.cos(np.radians(20.0)), 1.0, n)
    phi = rng.uniform(0.0, 2.0 * np.pi, n)
    sin_t = np.sqrt(1.0 - cos_t**2)
    u = np.stack([cos_t, sin_t * np.cos(phi), sin_t * np.sin(phi)], axis=1)
    u[0] = [1.0, 0.0, 0.0]
    return radius * u


@pytest.mark.parametrize("gap", [0.399, 0.42])
def test_dense_concentric_caps_match_scipy(gap, monkeypatch):
    """Close-range density: cells of hundreds of points. Two concentric caps
    ``gap`` apart radially are linked exactly when gap <= cutoff. At 0.42 m the
    bounding boxes of facing cells are still closer than the cutoff, so their
    cell pairs go point by point through the bounding-box narrowing (at
    0.399 m cell representatives link the caps first)."""
    calls = []
    narrowed = clustering._boxed_sets_linked
    monkeypatch.setattr(
        clustering, "_boxed_sets_linked", lambda *a: calls.append(1) or narrowed(*a)
    )
    rng = np.random.default_rng(3)
    x = np.vstack([_cap(rng, 1500, 0.5), _cap(rng, 1500, 0.5 + gap)])
    labels = cluster_points(x, CUT)
    assert bool(calls) == (gap > CUT), "narrowing path use"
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
